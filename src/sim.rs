//! I/O: `rovbridge sim` — the bridge and a `rov-sitl` child process wired together on loopback,
//! so that a ground station sees a submarine it can fly.

use crate::link::{Link, LinkAddr, OnlyFrom};
use anyhow::Context;
use std::path::{Path, PathBuf};
use tokio::process::{Child, Command};

/// Where the `rov-sitl` binary is: beside this executable (cargo puts both in `target/<profile>`).
pub fn default_sitl_binary() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("rovbridge"));
    exe.with_file_name("rov-sitl")
}

/// Binds the bridge's plant link on loopback and starts `rov-sitl` against it. The plant link
/// then takes datagrams only from the simulator's socket, whose address its ready line gives
/// (the line is passed on to our stdout, as is the rest of its output).
///
/// `extra` are passed to rov-sitl unchanged (lockstep, speed-up, link model flags).
pub async fn start_sitl(
    sitl: &Path,
    params: &Path,
    extra: &[String],
) -> anyhow::Result<(Link, Child)> {
    let mut plant = Link::open(&"udpin:127.0.0.1:0".parse::<LinkAddr>()?).await?;
    if !sitl.exists() {
        anyhow::bail!(
            "{} not found: build the workspace first (cargo build --workspace)",
            sitl.display()
        );
    }
    let mut command = Command::new(sitl);
    // SAFETY: prctl and setpgid in the forked child before exec only set kernel attributes;
    // they touch no memory of ours.
    // - PR_SET_PDEATHSIG: the simulator dies with the bridge, even if the bridge is killed.
    // - setpgid(0, 0): the simulator gets a process group of its own, so a terminal's Ctrl-C
    //   (SIGINT to the foreground group) reaches only the bridge, which then stops the
    //   simulator itself. Otherwise both get the signal and the simulator's clean exit can win
    //   the race against the bridge's own shutdown and be reported as a crash.
    unsafe {
        command.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 || libc::setpgid(0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let child = command
        .arg("--params")
        .arg(params)
        .arg("--link")
        .arg(format!("udpout:{}", plant.local))
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("starting {}", sitl.display()))?;
    let mut child = child;
    let vehicle = sitl_address(&mut child).await?;
    plant.only_from(OnlyFrom::Addr(vehicle));
    Ok((plant, child))
}

/// Reads the simulator's ready line (10 s at most) for the address of its socket, passing its
/// stdout on to ours.
async fn sitl_address(child: &mut Child) -> anyhow::Result<std::net::SocketAddr> {
    use tokio::io::{AsyncBufReadExt, BufReader};
    let stdout = child.stdout.take().context("rov-sitl's stdout")?;
    let mut lines = BufReader::new(stdout).lines();
    let ready = tokio::time::timeout(std::time::Duration::from_secs(10), async {
        while let Some(line) = lines.next_line().await? {
            println!("{line}");
            if line.starts_with("rov-sitl ready ") {
                return Ok(line);
            }
        }
        anyhow::bail!("rov-sitl exited before it was ready")
    })
    .await
    .context("rov-sitl not ready within 10 s")??;
    tokio::spawn(async move {
        while let Ok(Some(line)) = lines.next_line().await {
            println!("{line}");
        }
    });
    ready
        .split_whitespace()
        .find_map(|w| w.strip_prefix("local="))
        .and_then(|a| a.parse().ok())
        .with_context(|| format!("no local address in {ready:?}"))
}
