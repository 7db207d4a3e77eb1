//! Issues #6 and #13 as a benchmark: the control step's latency with a quiet ground-station link
//! and under three floods on it, printed as a table (a bench binary, not criterion):
//!
//! - `mixed`: 10,000 mixed valid and invalid messages a second (issue 6);
//! - `garbage`: 64 KiB datagrams of 0xFE, 30 a second, about 2 MB/s (issue 13);
//! - `valid`: 50,000 valid messages a second from 16 source ports (issue 13).
//!
//! Each phase is one flight of `rovbridge sim` (release build, real time, loopback UDP, the real
//! rov-sitl): a ground station (this program) sends its 1 Hz HEARTBEAT, arms, switches to
//! GUIDED and sends a target; from the target's acceptance, for `ROVBRIDGE_FLOOD_SECS` (default
//! 20) seconds, the phase is measured, in a flood phase with its flood of
//! `rovbridge_testkit::flood` on the ground-station link the whole time. Phases alternate quiet,
//! mixed, quiet, garbage, quiet, valid, quiet (`ROVBRIDGE_FLOOD_ROUNDS` times the three floods,
//! default 1), all in one run, so that whatever else the machine does falls on all alike and
//! shows as spread between the quiet phases. Each phase's p99 is set against the quiet phases'
//! pooled p99 of the same run; the goal (issue 13): every flood phase's p99 under 1 ms and
//! within 2x of quiet, vehicle heartbeat gaps under 1.2 s. "telemetry" is the rate of
//! LOCAL_POSITION_NED the station received (10 Hz configured).
//!
//! The control step's latency is the bridge's own record (`rovbridge --step-log`): from the
//! state sample's datagram arriving at the bridge's plant socket (the kernel's receive stamp,
//! so a sample that waits in the socket while the loop is busy with the flood counts that wait)
//! to its HIL_ACTUATOR_CONTROLS datagram handed to the kernel. "in loop" is the part from the
//! loop's taking the sample off the socket. Only steps inside the measured window count.
//! "bridge preempted" (its threads' involuntary context switches) and "load" (the 1-minute
//! load average) show how much else the machine was doing: on a shared machine the p99 is
//! mostly the kernel's scheduling of the bridge against other work, quiet or flooded.
//!
//! Run: `cargo build --release --workspace && cargo bench --bench flood`.

use rovbridge_testkit as common;

use common::flood::{
    flood, flood_from, garbage_flood, repertoire, valid_repertoire, FloodReport, GARBAGE_RATE,
    RATE, VALID_PORTS, VALID_RATE,
};
use common::*;
use mavlink::dialects::common::*;
use std::path::PathBuf;
use std::process::Stdio;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const GOAL: [f32; 3] = [2.0, 1.0, 0.5];
const YAW: f32 = 0.5;
/// "Reached": within this distance of the goal (m).
const REACHED: f32 = 0.05;
/// The claim under test: flood p99 within this factor of quiet p99...
const FACTOR: f64 = 2.0;
/// ... and under this (µs).
const P99_GOAL_US: f64 = 1000.0;
/// Vehicle heartbeat gaps under this (s).
const GAP_GOAL_S: f64 = 1.2;

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    Quiet,
    /// 10,000 mixed valid and invalid messages a second, one socket.
    Mixed,
    /// 64 KiB datagrams of 0xFE, 30 a second.
    Garbage,
    /// 50,000 valid messages a second from 16 sockets.
    Valid,
}

impl Kind {
    /// The flood's nominal rate (datagrams a second); 0 for quiet.
    fn rate(self) -> u64 {
        match self {
            Kind::Quiet => 0,
            Kind::Mixed => RATE,
            Kind::Garbage => GARBAGE_RATE,
            Kind::Valid => VALID_RATE,
        }
    }
}

struct Phase {
    name: String,
    kind: Kind,
    /// Arrival -> sent, ns.
    steps: Vec<u64>,
    /// Received -> sent, ns.
    in_loop: Vec<u64>,
    heartbeats: usize,
    longest_gap: f64,
    /// LOCAL_POSITION_NED received, a second.
    telemetry_hz: f64,
    reached_after: Option<f64>,
    final_distance: f64,
    flood: Option<FloodReport>,
    log_lines: usize,
    /// The bridge's involuntary context switches (all threads, whole run): how often the
    /// kernel took the CPU from it for someone else.
    preempted: u64,
    /// 1-minute load average at the end of the phase (the machine's other work shows here).
    load: String,
    /// CPU seconds the bridge's control thread (`rovbridge-control`) and its other threads
    /// used over the whole run: how busy the flood kept the control thread.
    cpu: (f64, f64),
}

fn unix_ns(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH).unwrap().as_nanos() as u64
}

fn distance(p: &LOCAL_POSITION_NED_DATA) -> f32 {
    ((p.x - GOAL[0]).powi(2) + (p.y - GOAL[1]).powi(2) + (p.z - GOAL[2]).powi(2)).sqrt()
}

async fn phase(kind: Kind, secs: u64, name: String) -> Phase {
    let dir = std::env::temp_dir();
    let tag = format!("rovbridge-flood-bench-{}-{name}", std::process::id());
    let step_log = dir.join(format!("{tag}.steps"));
    let stderr_log = dir.join(format!("{tag}.log"));
    let mut gcs = Gcs::bind().await;
    let args: Vec<String> = vec![
        "sim".into(),
        "--params".into(),
        default_params().display().to_string(),
        "--gcs".into(),
        gcs.addr(),
        "--sitl".into(),
        sitl_bin().display().to_string(),
        "--step-log".into(),
        step_log.display().to_string(),
    ];
    let log_file = std::fs::File::create(&stderr_log).expect("bridge log file");
    let mut sim = spawn_ready_with(&bridge_bin(), &args, Stdio::from(log_file)).await;
    let bridge: std::net::SocketAddr = ready_field(&sim.ready, "gcs").parse().unwrap();

    gcs.send(&gcs_heartbeat());
    gcs.wait_heartbeat().await;
    gcs.arm_guided().await;
    gcs.target_until_accepted(GOAL, YAW).await;

    let stop = Arc::new(AtomicBool::new(false));
    let t0 = SystemTime::now();
    let start = Instant::now();
    let flooder = match kind {
        Kind::Quiet => None,
        Kind::Mixed => Some(flood(bridge, repertoire(GOAL, YAW), secs, stop.clone())),
        Kind::Garbage => Some(garbage_flood(bridge, secs, stop.clone())),
        Kind::Valid => Some(flood_from(
            bridge,
            valid_repertoire(GOAL, YAW),
            VALID_RATE,
            VALID_PORTS,
            secs,
            stop.clone(),
        )),
    };
    let window = Duration::from_secs(secs);
    let mut beats = vec![];
    let mut positions = 0u64;
    let mut reached_after = None;
    let mut final_distance = f32::NAN;
    let mut next_gcs_beat = start + Duration::from_secs(1);
    while start.elapsed() < window {
        if Instant::now() >= next_gcs_beat {
            gcs.send(&gcs_heartbeat());
            next_gcs_beat += Duration::from_secs(1);
        }
        let Some(m) = gcs.recv(Duration::from_millis(100)).await else {
            continue;
        };
        if m.header.system_id != 1 {
            continue;
        }
        match &m.message {
            MavMessage::HEARTBEAT(_) => beats.push(start.elapsed().as_secs_f64()),
            MavMessage::LOCAL_POSITION_NED(p) => {
                positions += 1;
                final_distance = distance(p);
                if final_distance < REACHED && reached_after.is_none() {
                    reached_after = Some(start.elapsed().as_secs_f64());
                }
            }
            _ => {}
        }
    }
    let t1 = SystemTime::now();
    let end = start.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let flood = match flooder {
        Some(f) => Some(
            tokio::task::spawn_blocking(move || f.join().unwrap())
                .await
                .unwrap(),
        ),
        None => None,
    };

    let preempted = sim.child.id().map(involuntary_switches).unwrap_or(0);
    let cpu = sim.child.id().map(thread_cpu).unwrap_or((0.0, 0.0));
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().map(String::from))
        .unwrap_or_else(|| "?".into());
    // SIGTERM: the bridge writes its step log on the way out.
    if let Some(pid) = sim.child.id() {
        // SAFETY: kill(2) on our own child's pid has no memory-safety preconditions.
        unsafe { libc::kill(pid as i32, libc::SIGTERM) };
    }
    let status = tokio::time::timeout(Duration::from_secs(10), sim.child.wait())
        .await
        .expect("bridge stops within 10 s of SIGTERM")
        .unwrap();
    assert!(status.success(), "bridge exited with {status}");

    let text = std::fs::read_to_string(&step_log).expect("step log written");
    let (from, to) = (unix_ns(t0), unix_ns(t1));
    let (mut steps, mut in_loop) = (vec![], vec![]);
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let mut f = line.split_whitespace();
        let sent: u64 = f.next().unwrap().parse().unwrap();
        let arrival = f.next().unwrap();
        let received: u64 = f.next().unwrap().parse().unwrap();
        if sent < from || sent > to {
            continue;
        }
        if let Ok(a) = arrival.parse::<u64>() {
            steps.push(a);
        }
        in_loop.push(received);
    }
    let log_lines = std::fs::read_to_string(&stderr_log)
        .map(|s| s.lines().count())
        .unwrap_or(0);
    // ROVBRIDGE_FLOOD_KEEP_LOGS=1 keeps the step log and the bridge's log (in $TMPDIR).
    if std::env::var_os("ROVBRIDGE_FLOOD_KEEP_LOGS").is_none() {
        let _ = std::fs::remove_file(&step_log);
        let _ = std::fs::remove_file(&stderr_log);
    }

    let mut edges = vec![0.0];
    edges.extend(&beats);
    edges.push(end);
    let longest_gap = edges.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    steps.sort_unstable();
    in_loop.sort_unstable();
    Phase {
        name,
        kind,
        steps,
        in_loop,
        heartbeats: beats.len(),
        longest_gap,
        telemetry_hz: positions as f64 / end,
        reached_after,
        final_distance: final_distance as f64,
        flood,
        log_lines,
        preempted,
        load,
        cpu,
    }
}

/// CPU seconds (user + system) of process `pid`'s control thread and of its other threads
/// (Linux `/proc/PID/task/TID/stat`, in clock ticks of 1/100 s).
fn thread_cpu(pid: u32) -> (f64, f64) {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return (0.0, 0.0);
    };
    let (mut control, mut other) = (0.0, 0.0);
    for t in tasks.flatten() {
        let Ok(stat) = std::fs::read_to_string(t.path().join("stat")) else {
            continue;
        };
        // "tid (comm) state ...": fields after the comm's closing parenthesis.
        let Some((head, rest)) = stat.rsplit_once(')') else {
            continue;
        };
        let f: Vec<&str> = rest.split_whitespace().collect();
        let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
        // utime and stime are fields 14 and 15 of stat, 12 and 13 after the comm.
        let secs = (ticks(11) + ticks(12)) / 100.0;
        if head.contains("rovbridge-contr") {
            control += secs;
        } else {
            other += secs;
        }
    }
    (control, other)
}

/// The sum of `nonvoluntary_ctxt_switches` over the threads of process `pid` (Linux).
fn involuntary_switches(pid: u32) -> u64 {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return 0;
    };
    tasks
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("status")).ok())
        .filter_map(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("nonvoluntary_ctxt_switches:"))
                .and_then(|v| v.trim().parse::<u64>().ok())
        })
        .sum()
}

/// The bridge under test: this profile's `rovbridge`, or `ROVBRIDGE_FLOOD_BRIDGE` (another
/// build, to compare two versions on the same machine state; rov-sitl stays this profile's).
fn bridge_bin() -> PathBuf {
    std::env::var_os("ROVBRIDGE_FLOOD_BRIDGE")
        .map(PathBuf::from)
        .unwrap_or_else(rovbridge_bin)
}

fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    })
}

/// Nearest-rank percentile of sorted `v` (ns), in µs.
fn pct(v: &[u64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let rank = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1] as f64 / 1e3
}

fn row(name: &str, steps: &[u64], in_loop: &[u64], quiet_p99: f64, rest: &str) {
    println!(
        "| {name} | {} | {} | {:.1} | {:.1} | {:.2}x | {:.1} | {:.1} | {:.1} / {:.1} | {rest} |",
        steps.len(),
        steps.iter().filter(|&&ns| ns > 1_000_000).count(),
        pct(steps, 0.5),
        pct(steps, 0.99),
        pct(steps, 0.99) / quiet_p99,
        pct(steps, 0.999),
        pct(steps, 1.0),
        pct(in_loop, 0.5),
        pct(in_loop, 0.99),
    );
}

fn pooled(phases: &[Phase], kind: Kind) -> (Vec<u64>, Vec<u64>) {
    let mut s: Vec<u64> = vec![];
    let mut l: Vec<u64> = vec![];
    for p in phases.iter().filter(|p| p.kind == kind) {
        s.extend(&p.steps);
        l.extend(&p.in_loop);
    }
    s.sort_unstable();
    l.sort_unstable();
    (s, l)
}

fn pass(ok: bool) -> &'static str {
    if ok {
        "PASS"
    } else {
        "FAIL"
    }
}

fn main() {
    let secs = env_u64("ROVBRIDGE_FLOOD_SECS", 20);
    let rounds = env_u64("ROVBRIDGE_FLOOD_ROUNDS", 1).max(1);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let mut plan = vec![(Kind::Quiet, "quiet-1".to_string())];
    let mut quiet = 1;
    for i in 1..=rounds {
        for (kind, name) in [
            (Kind::Mixed, "mixed"),
            (Kind::Garbage, "garbage"),
            (Kind::Valid, "valid"),
        ] {
            plan.push((kind, format!("{name}-{i}")));
            quiet += 1;
            plan.push((Kind::Quiet, format!("quiet-{quiet}")));
        }
    }
    eprintln!(
        "flood bench: {} phases of {secs} s ({})",
        plan.len(),
        bridge_bin().display()
    );
    let phases: Vec<Phase> = plan
        .into_iter()
        .map(|(kind, name)| {
            eprintln!("  {name} ...");
            rt.block_on(phase(kind, secs, name))
        })
        .collect();
    let (qs, ql) = pooled(&phases, Kind::Quiet);
    let quiet_p99 = pct(&qs, 0.99);

    println!(
        "control step = state datagram's kernel arrival at the bridge's plant socket -> its \
         command datagram sent (µs); {secs} s windows, all phases in one run; release build, \
         loopback UDP, rov-sitl in real time; x quiet = the phase's p99 / all quiet phases' p99"
    );
    println!();
    println!(
        "| phase | steps | > 1 ms | p50 | p99 | x quiet | p99.9 | max | in-loop p50 / p99 | \
         heartbeats (longest gap) | telemetry | target | flood sent (rate) | bridge log lines | \
         bridge preempted | load | CPU s: control thread / other threads |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for p in &phases {
        let target = match p.reached_after {
            Some(t) => format!("reached at {t:.1} s, final {:.3} m", p.final_distance),
            None => format!("not reached, final {:.3} m", p.final_distance),
        };
        let flood = match &p.flood {
            Some(f) => format!("{} ({:.0}/s)", f.sent, f.rate()),
            None => "-".into(),
        };
        row(
            &p.name,
            &p.steps,
            &p.in_loop,
            quiet_p99,
            &format!(
                "{} ({:.3} s) | {:.1} Hz | {target} | {flood} | {} | {} | {} | {:.1} / {:.1}",
                p.heartbeats,
                p.longest_gap,
                p.telemetry_hz,
                p.log_lines,
                p.preempted,
                p.load,
                p.cpu.0,
                p.cpu.1
            ),
        );
    }
    row("all quiet", &qs, &ql, quiet_p99, " | | | | | | | ");
    for kind in [Kind::Mixed, Kind::Garbage, Kind::Valid] {
        let (fs, fl) = pooled(&phases, kind);
        row(
            &format!("all {kind:?}"),
            &fs,
            &fl,
            quiet_p99,
            " | | | | | | | ",
        );
    }
    println!();
    for p in phases.iter().filter(|p| p.kind != Kind::Quiet) {
        let p99 = pct(&p.steps, 0.99);
        let ratio = p99 / quiet_p99;
        println!(
            "{}: {} p99 {p99:.1} µs = {ratio:.2}x quiet {quiet_p99:.1} µs (goal <= {FACTOR}x); \
             {}: under {P99_GOAL_US} µs; {}: heartbeat gaps {:.2} s < {GAP_GOAL_S} s; {}: \
             flood rate >= 95% of {}/s",
            pass(ratio <= FACTOR),
            p.name,
            pass(p99 < P99_GOAL_US),
            pass(p.longest_gap < GAP_GOAL_S),
            p.longest_gap,
            pass(
                p.flood
                    .is_some_and(|f| f.rate() >= 0.95 * p.kind.rate() as f64)
            ),
            p.kind.rate(),
        );
    }
    let reached = phases.iter().all(|p| p.reached_after.is_some());
    let beats = phases.iter().all(|p| p.longest_gap < GAP_GOAL_S);
    println!(
        "{}: target reached in every phase; {}: heartbeat gaps < {GAP_GOAL_S} s in every phase",
        pass(reached),
        pass(beats)
    );
}
