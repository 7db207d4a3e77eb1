//! Mission runner throughput (#16), printed as a table (a bench binary, not criterion):
//! 1. a 10-minute mission (16 waypoints on a 4 m square, 21 s hold each, ~600 s simulated)
//!    flown by `rovbridge sim --lockstep --mission` in process: simulated seconds per wall second
//!    and per CPU second (the machine may be shared);
//! 2. a 20-run sweep of the same mission (`--repeat 20`, a 20..60 ms delay walk) on every core;
//! 3. a 20-run sweep over link seeds and plant corners (`--repeat 5 --plant-corners`).
//!
//! Run: `cargo bench --bench mission` (goal: at least 500x for the single mission).

use rovbridge::mission_run::{run, MissionArgs, SimSetup};
use std::path::PathBuf;
use std::time::Instant;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Process CPU time (user + system, s).
fn cpu_s() -> f64 {
    // SAFETY: getrusage fills the struct we pass; no other preconditions.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(u.ru_utime) + tv(u.ru_stime)
}

fn long_plan() -> String {
    let (lat0, lon0) = (47.397_741_9_f64, 8.545_593_8_f64);
    let dlat = 1.0 / 111_319.49;
    let dlon = dlat / lat0.to_radians().cos();
    let corners = [
        (4.0, 0.0, 1.0),
        (4.0, 4.0, 1.5),
        (0.0, 4.0, 2.0),
        (0.0, 0.0, 1.0),
    ];
    let items: Vec<_> = (0..16)
        .map(|i| {
            let (n, e, d) = corners[i % 4];
            serde_json::json!({"type": "SimpleItem", "autoContinue": true, "command": 16,
                "frame": 3, "params": [21, 0.3, 0, null, lat0 + n * dlat, lon0 + e * dlon, -d]})
        })
        .collect();
    serde_json::json!({"fileType": "Plan", "version": 1,
        "mission": {"version": 2, "plannedHomePosition": [lat0, lon0, 0], "items": items}})
    .to_string()
}

fn fly(name: &str, repeat: u32, corners: bool, delay: &[&str]) -> (f64, f64, f64, i32) {
    let dir = std::env::temp_dir().join(format!("rovbridge-bench-mission-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plan = dir.join("long.plan");
    std::fs::write(&plan, long_plan()).unwrap();
    let report = dir.join(format!("{name}.json"));
    let args = MissionArgs {
        mission: Some(plan),
        home: None,
        max_plan_distance: 1000.0,
        time_limit: 1200.0,
        waypoint_timeout: None,
        max_tilt_deg: 30.0,
        max_speed: 1.5,
        report: vec![report.clone()],
        trajectory: None,
        repeat,
        plant_corners: corners,
    };
    let setup = SimSetup {
        params: root().join("params/bluerov2.toml"),
        lockstep: true,
        speedup: 1.0,
        link_delay: delay.iter().map(|s| s.to_string()).collect(),
        link_loss: Vec::new(),
        link_seed: Some(1),
    };
    let (w0, c0) = (Instant::now(), cpu_s());
    let code = run(&args, &setup).expect("the mission runs");
    let (wall, cpu) = (w0.elapsed().as_secs_f64(), cpu_s() - c0);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let sim = match r.get("runs") {
        Some(runs) => runs
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x["sim_time_s"].as_f64().unwrap())
            .sum(),
        None => r["sim_time_s"].as_f64().unwrap(),
    };
    let _ = std::fs::remove_dir_all(&dir);
    (sim, wall, cpu, code)
}

fn main() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("| run | simulated s | wall s | sim s / wall s | sim s / CPU s | exit |");
    println!("|---|---|---|---|---|---|");
    let (sim, wall, cpu, code) = fly("one", 1, false, &[]);
    println!(
        "| 10-minute mission, lockstep | {sim:.1} | {wall:.2} | {:.0}x | {:.0}x | {code} |",
        sim / wall,
        sim / cpu
    );
    let (sim, wall, cpu, code) = fly("sweep", 20, false, &["walk:20..60:0.05"]);
    println!(
        "| 20-run sweep on {cores} cores | {sim:.1} | {wall:.2} | {:.0}x | {:.0}x | {code} |",
        sim / wall,
        sim / cpu
    );
    let (sim, wall, cpu, code) = fly("corners", 5, true, &["walk:20..60:0.05"]);
    println!(
        "| 5 seeds x 4 plant corners on {cores} cores | {sim:.1} | {wall:.2} | {:.0}x | {:.0}x | {code} |",
        sim / wall,
        sim / cpu
    );
}
