//! `rovbridge sim --lockstep` on one clock (#16): the bridge's clock is the simulated vehicle's
//! (the newest state stamp), the demo ground station times itself by the vehicle's
//! time_boot_ms, and rov-sitl in lockstep is paced at most `--speedup` times the wall clock, so
//! the demo flies the same simulated time in every run and a ground station on the wall clock
//! can follow it. Real processes: the `rovbridge` binary and its `rov-sitl` child over loopback.
//!
//! Before, the demo's loop and the bridge's timers ran on wall time while rov-sitl ran unpaced:
//! the same 2,1,0.5,30 demo flew 33, 108, 115, 129 and 131 s of simulated time in five runs.

use rovbridge_testkit as common;

use common::*;
use std::process::Command;
use std::time::Instant;

/// One lockstep demo run: (simulated time rov-sitl flew, the demo's arrival on the vehicle's
/// clock, wall time).
fn demo(speedup: &str) -> (f64, f64, f64) {
    let started = Instant::now();
    let out = Command::new(rovbridge_bin())
        .current_dir(root())
        .args(["sim", "--lockstep", "--speedup", speedup, "--params"])
        .arg(default_params())
        .args(["--demo", "2,1,0.5,30"])
        .output()
        .expect("rovbridge runs");
    let wall = started.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let field = |prefix: &str, after: &str| -> f64 {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no {prefix:?} line:\n{stdout}"));
        let rest = &line[line.find(after).expect(after) + after.len()..];
        rest.split(|c: char| !(c.is_ascii_digit() || c == '.'))
            .next()
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no number after {after:?} in {line:?}"))
    };
    let flown = field("rov-sitl done", "t=");
    let arrived = field("demo: arrived", " at t=");
    (flown, arrived, wall)
}

#[test]
fn the_lockstep_demo_flies_the_same_simulated_time_every_run() {
    let runs: Vec<_> = (0..2).map(|_| demo("4")).collect();
    for &(flown, arrived, wall) in &runs {
        // The demo's clock is the simulator's: it arrives when rov-sitl says it stopped (the
        // few samples between the arrival and the simulator's exit aside).
        assert!(
            (flown - arrived).abs() <= 0.1,
            "rov-sitl flew {flown} s, the demo arrived at {arrived} s"
        );
        // A 2.3 m, 30 degree manoeuvre at the level-flight envelope's speeds: seconds, not
        // minutes of waiting on wall-clock timers.
        assert!(arrived < 30.0, "arrived at {arrived} s simulated");
        // Paced: never faster than 4x the wall clock.
        assert!(
            wall >= flown / 4.0,
            "{flown} s simulated in {wall} s of wall time"
        );
    }
    // The same simulated duration in both runs. The demo's commands ride a real UDP link, so
    // one may land a sample (20 ms) later than in the other run, and the demo sees its arrival
    // in LOCAL_POSITION_NED at 10 Hz, so that can move it by one report: 0.1 s and a sample
    // (0.1 s exactly failed as 10.8 - 10.7 > 0.1 in floating point), against a spread of 98 s
    // before.
    let (a, b) = (runs[0].1, runs[1].1);
    assert!(
        (a - b).abs() <= 0.1 + 0.02 + 1e-9,
        "the demo arrived at {a} s in one run and {b} s in the other"
    );
}
