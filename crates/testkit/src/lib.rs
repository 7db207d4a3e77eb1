//! Fixtures shared by rovbridge's tests, benchmarks and fuzz targets (`publish = false`):
//! the real binaries, real loopback sockets, a test ground station speaking MAVLink through
//! the crate's own link layer, and the project's Python environment. Every wait has a timeout.
//!
//! - [`lockstep`]: the real simulator and the real vehicle endpoint in one process;
//! - [`flood`]: the ground-station flood of the flood test and benchmark;
//! - [`harness`]: the byte-level vehicle rig of the property tests and the fuzzer;
//! - [`python`]: the project-local Python environment made by `scripts/test`;
//! - [`signing`]: the key, key files and signing ground station of the signing tests.

pub mod ardusub_loop;
pub mod flood;
pub mod fuzz_inputs;
pub mod harness;
pub mod lockstep;
mod python;
pub mod signing;

pub use python::{python, python_with, run_scenario};

use mavlink::dialects::common::*;
use rovbridge::link::{Encoder, Inbound, Link};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::net::UdpSocket;
use tokio::process::{Child, Command};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A binary of the workspace, from the profile directory of the running test or bench
/// (`target/debug/deps/TEST` -> `target/debug/NAME`). `cargo test` does not build other
/// packages' binaries, hence `cargo build --workspace` first (`scripts/test` does).
fn workspace_bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test's own path");
    let mut dir = exe.parent().expect("the test's directory").to_path_buf();
    if dir.ends_with("deps") {
        dir.pop();
    }
    let bin = dir.join(name);
    assert!(
        bin.exists(),
        "{} missing: build the workspace first (`cargo build --workspace`, as scripts/test does)",
        bin.display()
    );
    bin
}

/// The rovbridge binary under test.
pub fn rovbridge_bin() -> PathBuf {
    workspace_bin("rovbridge")
}

/// The rov-sitl binary, beside rovbridge.
pub fn sitl_bin() -> PathBuf {
    workspace_bin("rov-sitl")
}

/// The default parameter file.
pub fn default_params() -> PathBuf {
    root().join("params/bluerov2.toml")
}

/// A process that is killed when the test ends, with the `ready` line it printed.
pub struct Proc {
    pub child: Child,
    pub ready: String,
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.start_kill();
    }
}

/// Starts `bin args...` and waits (10 s at most) for its `NAME ready ...` line on stdout.
pub async fn spawn_ready(bin: &Path, args: &[String]) -> Proc {
    spawn_ready_with(bin, args, Stdio::inherit()).await
}

/// [`spawn_ready`] with the child's stderr (its log) sent to `stderr`.
pub async fn spawn_ready_with(bin: &Path, args: &[String], stderr: Stdio) -> Proc {
    let mut command = Command::new(bin);
    command.args(args).stderr(stderr);
    spawn_ready_command(command).await
}

/// Starts `command` (in the repository root, stdout piped, killed on drop) and waits (10 s at
/// most) for its own `NAME ready ...` line on stdout.
pub async fn spawn_ready_command(mut command: Command) -> Proc {
    let program = Path::new(command.as_std().get_program()).to_path_buf();
    let what = format!("{program:?}");
    let mut child = command
        .current_dir(root())
        .stdout(Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .unwrap_or_else(|e| panic!("spawn {what}: {e}"));
    let stdout = child.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    // Its own ready line: `rovbridge sim`'s child rov-sitl shares the pipe and says it too.
    let own = format!(
        "{} ready ",
        program.file_name().unwrap_or_default().to_string_lossy()
    );
    let ready = tokio::time::timeout(Duration::from_secs(10), async {
        while let Some(line) = lines.next_line().await.unwrap() {
            if line.starts_with(&own) {
                return line;
            }
        }
        panic!("{what} exited before it was ready");
    })
    .await
    .expect("process ready within 10 s");
    // Keep draining stdout so the child never blocks on a full pipe.
    tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
    Proc { child, ready }
}

impl Proc {
    /// Kills the process with SIGKILL (no clean-up of any kind) and waits for it.
    pub async fn kill_hard(mut self) {
        self.child.start_kill().unwrap();
        tokio::time::timeout(Duration::from_secs(10), self.child.wait())
            .await
            .expect("process gone after SIGKILL")
            .unwrap();
    }

    /// Stops the process with SIGTERM (so it closes its files) and waits for it.
    pub async fn stop(mut self) {
        if let Some(pid) = self.child.id() {
            // SAFETY: kill(2) on our own child's pid has no memory-safety preconditions.
            unsafe { libc::kill(pid as i32, libc::SIGTERM) };
        }
        tokio::time::timeout(Duration::from_secs(10), self.child.wait())
            .await
            .expect("process stops on SIGTERM")
            .unwrap();
    }
}

/// A fresh scratch directory for this test process.
pub fn scratch_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rovbridge-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A fresh scratch directory holding a copy of params/bluerov2.toml and the cached
/// certificates; returns the copy's path. Saving, re-certifying and signing key files then
/// never touch the repository.
pub fn scratch_params(tag: &str) -> PathBuf {
    let dir = scratch_dir(tag);
    for entry in std::fs::read_dir(root().join("params")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if name == "bluerov2.toml" || (name.starts_with("certificate-") && name.ends_with(".json"))
        {
            std::fs::copy(&path, dir.join(&name)).unwrap();
        }
    }
    dir.join("bluerov2.toml")
}

/// The value of `key=` in a ready line.
pub fn ready_field(ready: &str, key: &str) -> String {
    ready
        .split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{key}=")))
        .unwrap_or_else(|| panic!("no {key}= in {ready}"))
        .to_string()
}

/// A ground station on a real UDP socket at 127.0.0.1 (system 255, component 190).
pub struct Gcs {
    pub link: Link,
    pub enc: Encoder,
    pub port: u16,
}

impl Gcs {
    /// Binds 127.0.0.1:0; the bridge is pointed at `udpout:127.0.0.1:<port>`.
    pub async fn bind() -> Self {
        let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let port = sock.local_addr().unwrap().port();
        Self {
            link: Link::from_udp_socket(sock, None),
            enc: Encoder::new(255, 190),
            port,
        }
    }

    /// Binds 127.0.0.1:0 as system `sysid` (component 190).
    pub async fn bind_as(sysid: u8) -> Self {
        let mut gcs = Self::bind().await;
        gcs.enc = Encoder::new(sysid, 190);
        gcs
    }

    /// A second station, system `sysid`, on a socket of its own that speaks to the bridge's
    /// ground-station socket at `bridge` (HOST:PORT) and hears what the bridge sends it.
    pub async fn connect(bridge: &str, sysid: u8) -> Self {
        let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let port = sock.local_addr().unwrap().port();
        sock.connect(bridge).await.unwrap();
        Self {
            link: Link::from_udp_socket(sock, Some(bridge.parse().unwrap())),
            enc: Encoder::new(sysid, 190),
            port,
        }
    }

    /// Wraps a link that is already open (e.g. one end of a pseudo-terminal pair).
    pub fn over(link: Link) -> Self {
        Self {
            link,
            enc: Encoder::new(255, 190),
            port: 0,
        }
    }

    /// The address to give the bridge as `--gcs`.
    pub fn addr(&self) -> String {
        format!("udpout:127.0.0.1:{}", self.port)
    }

    /// Sends one message.
    pub fn send(&mut self, m: &MavMessage) {
        let bytes = self.enc.encode(m);
        self.link.tx.send_frame(&bytes);
    }

    /// Sends raw bytes (garbage, broken frames).
    pub fn send_raw(&self, bytes: &[u8]) {
        self.link.tx.send_frame(bytes);
    }

    /// The next message from the bridge, within `within`.
    pub async fn recv(&mut self, within: Duration) -> Option<Inbound> {
        tokio::time::timeout(within, self.link.rx.recv())
            .await
            .ok()
            .and_then(|r| r.ok())
    }

    /// Waits for a message `pick` returns `Some` for; panics after `within`.
    pub async fn wait_for<T>(
        &mut self,
        within: Duration,
        what: &str,
        mut pick: impl FnMut(&MavMessage) -> Option<T>,
    ) -> T {
        let deadline = tokio::time::Instant::now() + within;
        loop {
            let left = deadline.saturating_duration_since(tokio::time::Instant::now());
            let m = self
                .recv(left)
                .await
                .unwrap_or_else(|| panic!("timed out after {within:?} waiting for {what}"));
            if m.header.system_id == 1 {
                if let Some(t) = pick(&m.message) {
                    return t;
                }
            }
        }
    }

    /// Discards what arrives until nothing has for `quiet` (10 s at most).
    pub async fn drain(&mut self, quiet: Duration) {
        let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
        while self.recv(quiet).await.is_some() {
            assert!(tokio::time::Instant::now() < deadline, "never quiet");
        }
    }

    /// Sends a PARAM_SET and returns the value the vehicle echoes (the old one if refused).
    pub async fn param_set(&mut self, name: &str, value: f32) -> f32 {
        self.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
        self.param_value(name).await
    }

    /// Reads one parameter by name (PARAM_REQUEST_READ).
    pub async fn param_read(&mut self, name: &str) -> f32 {
        self.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
        }));
        self.param_value(name).await
    }

    async fn param_value(&mut self, name: &str) -> f32 {
        self.wait_for(
            Duration::from_secs(5),
            &format!("PARAM_VALUE {name}"),
            |m| match m {
                MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok(name) => {
                    Some(p.param_value)
                }
                _ => None,
            },
        )
        .await
    }

    /// Waits for the first HEARTBEAT (readiness).
    pub async fn wait_heartbeat(&mut self) -> HEARTBEAT_DATA {
        self.wait_for(Duration::from_secs(10), "HEARTBEAT", |m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .await
    }

    /// Sends a COMMAND_LONG and waits for its COMMAND_ACK.
    pub async fn command(&mut self, command: MavCmd, params: [f32; 7]) -> MavResult {
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        }));
        self.wait_for(Duration::from_secs(5), "COMMAND_ACK", |m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
            _ => None,
        })
        .await
    }

    /// Waits until the bridge streams DELAY_RATE: the certificate decides targets only once the
    /// link's delay and its rate are measured.
    pub async fn wait_delay_measured(&mut self) {
        self.wait_for(Duration::from_secs(10), "DELAY_RATE", |m| match m {
            MavMessage::NAMED_VALUE_FLOAT(n) => {
                (n.name.to_str().ok() == Some("DELAY_RATE")).then_some(())
            }
            _ => None,
        })
        .await;
    }

    /// Arms and switches to GUIDED, asserting both are accepted.
    pub async fn arm_guided(&mut self) {
        // The vehicle needs fresh state before it arms: wait for a position report first.
        self.wait_for(Duration::from_secs(10), "LOCAL_POSITION_NED", |m| {
            matches!(m, MavMessage::LOCAL_POSITION_NED(_)).then_some(())
        })
        .await;
        let r = self
            .command(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
            .await;
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "GUIDED");
        let r = self
            .command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            )
            .await;
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "arm");
    }

    /// Sends a LOCAL_NED position + yaw target.
    pub fn target(&mut self, frame: MavFrame, mask: u16, xyz: [f32; 3], yaw: f32) {
        self.send(&harness::local_target(frame, mask, xyz, yaw));
    }

    /// Sends a LOCAL_NED position + yaw target until it is accepted (the gate refuses while the
    /// delay or its rate is not yet measured); panics on any other refusal or after 20 s.
    pub async fn target_until_accepted(&mut self, xyz: [f32; 3], yaw: f32) {
        self.wait_delay_measured().await;
        let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
        loop {
            assert!(
                tokio::time::Instant::now() < deadline,
                "target never accepted"
            );
            self.target(MavFrame::MAV_FRAME_LOCAL_NED, 0x09F8, xyz, yaw);
            // Accepted: the target's echo. Refused: a text (at most one a second per reason,
            // repeats counted in the next one).
            let p = xyz.map(f64::from);
            let text = self
                .wait_for(Duration::from_secs(5), "target verdict", |m| match m {
                    MavMessage::POSITION_TARGET_LOCAL_NED(t)
                        if (f64::from(t.x) - p[0]).abs() < 1e-3
                            && (f64::from(t.y) - p[1]).abs() < 1e-3
                            && (f64::from(t.z) - p[2]).abs() < 1e-3 =>
                    {
                        Some("accepted".to_string())
                    }
                    MavMessage::STATUSTEXT(s) => {
                        let t = String::from_utf8_lossy(&s.text[..]).to_string();
                        t.contains("Target refused").then_some(t)
                    }
                    _ => None,
                })
                .await;
            if text.contains("accepted") {
                return;
            }
            // The first chunk of "...: delay (rate) not measured yet" (split between words).
            assert!(text.contains("delay"), "{text}");
            tokio::time::sleep(Duration::from_millis(300)).await;
        }
    }

    /// Waits for a STATUSTEXT containing `needle`; returns its text.
    pub async fn wait_text(&mut self, needle: &str, within: Duration) -> String {
        // MAVLink 2 chunks (same id, chunk_seq 0, 1, ...; a full chunk means more follows) are
        // joined into the whole text first.
        let mut partial: std::collections::HashMap<u16, String> = Default::default();
        self.wait_for(
            within,
            &format!("STATUSTEXT containing {needle:?}"),
            |m| match m {
                MavMessage::STATUSTEXT(s) => {
                    let t = String::from_utf8_lossy(&s.text[..])
                        .trim_end_matches('\0')
                        .to_string();
                    let whole = if s.id == 0 {
                        t
                    } else {
                        let mut joined = partial.remove(&s.id).unwrap_or_default();
                        joined.push_str(&t);
                        if t.len() >= 50 {
                            partial.insert(s.id, joined);
                            return None;
                        }
                        // Chunks are padded with spaces to be full: one space between words.
                        joined
                            .split(' ')
                            .filter(|w| !w.is_empty())
                            .collect::<Vec<_>>()
                            .join(" ")
                    };
                    whole.contains(needle).then_some(whole)
                }
                _ => None,
            },
        )
        .await
    }

    /// The POSITION_TARGET_LOCAL_NED echo of an accepted target at `p` (within 1 mm): the
    /// vehicle answers an accepted setpoint with its echo, not a text.
    pub async fn wait_accepted(&mut self, p: [f64; 3]) -> POSITION_TARGET_LOCAL_NED_DATA {
        self.wait_for(
            Duration::from_secs(5),
            &format!("POSITION_TARGET_LOCAL_NED at {p:?}"),
            |m| match m {
                MavMessage::POSITION_TARGET_LOCAL_NED(t)
                    if (f64::from(t.x) - p[0]).abs() < 1e-3
                        && (f64::from(t.y) - p[1]).abs() < 1e-3
                        && (f64::from(t.z) - p[2]).abs() < 1e-3 =>
                {
                    Some(t.clone())
                }
                _ => None,
            },
        )
        .await
    }

    /// The next POSITION_TARGET_LOCAL_NED echo.
    pub async fn echoed_target(&mut self) -> POSITION_TARGET_LOCAL_NED_DATA {
        self.wait_for(
            Duration::from_secs(5),
            "POSITION_TARGET_LOCAL_NED",
            |m| match m {
                MavMessage::POSITION_TARGET_LOCAL_NED(t) => Some(t.clone()),
                _ => None,
            },
        )
        .await
    }

    /// Waits until LOCAL_POSITION_NED is within `tol` of `xyz`; returns the last report.
    pub async fn wait_position(
        &mut self,
        xyz: [f32; 3],
        tol: f32,
        within: Duration,
    ) -> LOCAL_POSITION_NED_DATA {
        self.wait_for(within, "position converged", |m| match m {
            MavMessage::LOCAL_POSITION_NED(p) => {
                let d = ((p.x - xyz[0]).powi(2) + (p.y - xyz[1]).powi(2) + (p.z - xyz[2]).powi(2))
                    .sqrt();
                (d < tol).then(|| p.clone())
            }
            _ => None,
        })
        .await
    }
}

/// The arguments of `rovbridge sim` on `params` with its ground station at `gcs` (a link
/// address) and the simulator under test, then `extra`.
pub fn sim_args(params: &Path, gcs: &str, extra: &[&str]) -> Vec<String> {
    let mut args = vec![
        "sim".to_string(),
        "--params".into(),
        params.display().to_string(),
        "--gcs".into(),
        gcs.to_string(),
        "--sitl".into(),
        sitl_bin().display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// A UDP port on 127.0.0.1 for a process to bind: picked here and released (the kernel does
/// not hand a just-released ephemeral port out again at once).
pub fn released_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The arguments of `rov-sitl` on `params`, sending to a bridge's plant link at `plant_port`,
/// then `extra`.
pub fn sitl_args(params: &Path, plant_port: u16, extra: &[&str]) -> Vec<String> {
    let mut args = vec![
        "--params".to_string(),
        params.display().to_string(),
        "--link".into(),
        format!("udpout:127.0.0.1:{plant_port}"),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// `rovbridge run` on `params`, towards `gcs`, with its plant link bound at `plant_port` (the
/// vehicle, a process of its own, is pointed at it).
pub async fn start_bridge(params: &Path, gcs: &Gcs, plant_port: u16) -> Proc {
    start_bridge_with(params, gcs, plant_port, &[]).await
}

/// [`start_bridge`] with further `rovbridge run` arguments.
pub async fn start_bridge_with(params: &Path, gcs: &Gcs, plant_port: u16, extra: &[&str]) -> Proc {
    let mut args: Vec<String> = [
        "run",
        "--params",
        &params.display().to_string(),
        "--gcs",
        &gcs.addr(),
        "--plant",
        &format!("udpin:127.0.0.1:{plant_port}"),
    ]
    .map(String::from)
    .into();
    args.extend(extra.iter().map(|s| s.to_string()));
    spawn_ready(&rovbridge_bin(), &args).await
}

/// Starts `rov-sitl` on `params`, sending to the bridge's plant link at `plant_port`.
pub async fn start_vehicle(params: &Path, plant_port: u16) -> Proc {
    spawn_ready(&sitl_bin(), &sitl_args(params, plant_port, &[])).await
}

/// Starts `rovbridge sim` on the default parameters (in real time unless `extra` says
/// `--lockstep`) towards `gcs`.
pub async fn start_sim(gcs: &Gcs, extra: &[&str]) -> Proc {
    let args = sim_args(&default_params(), &gcs.addr(), extra);
    spawn_ready(&rovbridge_bin(), &args).await
}

/// Runs a pymavlink script as the ground station of `rovbridge sim` (extra sim flags in
/// `sim_extra`): the script listens (`--connect udpin:127.0.0.1:PORT` is appended to
/// `script_args`) and the bridge sends to it, as with QGroundControl. Returns the script's
/// output once it exits (at most `within`).
pub async fn run_script_against_sim(
    script_args: &[String],
    sim_extra: &[&str],
    within: Duration,
) -> std::process::Output {
    // pymavlink binds the port itself.
    let port = released_port();
    let script = tokio::spawn(
        Command::new(python())
            .args(script_args)
            .args(["--connect", &format!("udpin:127.0.0.1:{port}")])
            .kill_on_drop(true)
            .output(),
    );
    let args = sim_args(
        &default_params(),
        &format!("udpout:127.0.0.1:{port}"),
        sim_extra,
    );
    let _sim = spawn_ready(&rovbridge_bin(), &args).await;
    tokio::time::timeout(within, script)
        .await
        .expect("script finishes in time")
        .unwrap()
        .expect("python runs")
}

/// A MAVLink fixed-size text (STATUSTEXT, NAMED_VALUE_FLOAT's name) without its NUL padding.
pub(crate) fn text_of(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes)
        .trim_end_matches('\0')
        .to_string()
}

/// Distance of the simulated vehicle from `xyz` (m).
pub(crate) fn distance_of(sim: &rov_sitl::sim::VehicleSim, xyz: [f64; 3]) -> f64 {
    let s = sim.plant().sample();
    ((s.eta[0] - xyz[0]).powi(2) + (s.eta[1] - xyz[1]).powi(2) + (s.eta[2] - xyz[2]).powi(2)).sqrt()
}
