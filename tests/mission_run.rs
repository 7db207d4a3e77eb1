//! `rovbridge sim --mission` (#16): a QGroundControl plan flown headless in lockstep, judged by
//! its exit code and report. Real processes: the `rovbridge` binary, the real simulated vehicle
//! and bridge inside it, the plan files of `tests/missions/`.

use rovbridge_testkit as common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

struct Run {
    code: i32,
    stdout: String,
    report: serde_json::Value,
    report_text: String,
    trajectory: String,
}

fn mission(name: &str) -> PathBuf {
    root().join("tests/missions").join(name)
}

/// Flies `plan` in lockstep with `extra` flags; returns exit code, report and trajectory.
fn fly(tag: &str, plan: &Path, extra: &[&str]) -> Run {
    let dir = scratch_dir(tag);
    let report = dir.join("r.json");
    let trajectory = dir.join("t.csv");
    let out = Command::new(rovbridge_bin())
        .args(["sim", "--lockstep", "--params"])
        .arg(default_params())
        .arg("--mission")
        .arg(plan)
        .arg("--report")
        .arg(&report)
        .arg("--trajectory")
        .arg(&trajectory)
        .args(extra)
        .output()
        .expect("rovbridge runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let report_text = std::fs::read_to_string(&report)
        .unwrap_or_else(|e| panic!("no report ({e}):\n{stdout}\n{stderr}"));
    Run {
        code: out.status.code().expect("exited"),
        report: serde_json::from_str(&report_text).expect("JSON report"),
        report_text,
        trajectory: std::fs::read_to_string(&trajectory).expect("trajectory"),
        stdout,
    }
}

#[test]
fn three_waypoint_plan_completes_in_lockstep() {
    let r = fly("mission-ok", &mission("three_waypoints.plan"), &[]);
    assert_eq!(r.code, 0, "{}\n{}", r.stdout, r.report_text);
    assert_eq!(r.report["passed"], true);
    let wps = r.report["waypoints"].as_array().unwrap();
    assert_eq!(wps.len(), 3);
    for w in wps {
        assert_eq!(w["reached"], true, "{w}");
        assert!(w["closest_approach_m"].as_f64().unwrap() <= 0.3, "{w}");
        assert!(w["decision"].as_str().unwrap().contains("ok"), "{w}");
    }
    // The trajectory ends near the last waypoint (0, 0, 1 m down) and plots.
    let last = r.trajectory.lines().last().unwrap();
    let f: Vec<f64> = last.split(',').map(|x| x.parse().unwrap()).collect();
    assert!(
        (f[1].powi(2) + f[2].powi(2) + (f[3] - 1.0).powi(2)).sqrt() < 0.3,
        "{last}"
    );
    assert!(rovbridge::trajectory::parse_trajectory(&r.trajectory).is_ok());
}

#[test]
fn the_same_plan_in_wpl_110_completes_too() {
    let r = fly("mission-wpl", &mission("three_waypoints.waypoints"), &[]);
    assert_eq!(r.code, 0, "{}\n{}", r.stdout, r.report_text);
}

#[test]
fn a_waypoint_above_the_surface_fails_as_refused() {
    let r = fly("mission-above", &mission("above_surface.plan"), &[]);
    assert_eq!(r.code, 11, "{}\n{}", r.stdout, r.report_text);
    let f = &r.report["failure"];
    assert_eq!(f["kind"], "refused");
    let reason = f["reason"].as_str().unwrap();
    assert!(
        reason.contains("item 2") && reason.contains("above the surface"),
        "{reason}"
    );
    let wps = r.report["waypoints"].as_array().unwrap();
    assert_eq!(wps[0]["reached"], true);
    assert_eq!(wps[1]["reached"], false);
}

#[test]
fn an_item_the_vehicle_refuses_at_upload_fails_as_refused() {
    // A command ArduPilot's mission library does not store (COMPONENT_ARM_DISARM, 400):
    // MISSION_ACK MAV_MISSION_UNSUPPORTED, as ArduSub answers it. (A negative hold time, the
    // refusal this test used before issue 14, ArduSub stores: so does the bridge now.)
    let text = std::fs::read_to_string(mission("three_waypoints.plan")).unwrap();
    let mut plan: serde_json::Value = serde_json::from_str(&text).unwrap();
    plan["mission"]["items"][1]["command"] = serde_json::json!(400);
    let path = scratch_dir("mission-upload").join("bad.plan");
    std::fs::write(&path, plan.to_string()).unwrap();
    let r = fly("mission-upload-run", &path, &[]);
    assert_eq!(r.code, 11, "{}\n{}", r.stdout, r.report_text);
    let reason = r.report["failure"]["reason"].as_str().unwrap();
    assert!(
        reason.contains("upload refused") && reason.contains("UNSUPPORTED"),
        "{reason}"
    );
}

#[test]
fn a_plan_far_from_the_start_is_refused_with_the_distance() {
    let r = fly(
        "mission-far",
        &mission("three_waypoints.plan"),
        &["--home", "47.5,8.5"],
    );
    assert_eq!(r.code, 11, "{}\n{}", r.stdout, r.report_text);
    let reason = r.report["failure"]["reason"].as_str().unwrap();
    assert!(
        reason.contains("too far") && reason.contains(" m away"),
        "{reason}"
    );
}

#[test]
fn a_waypoint_not_reached_in_time_fails_as_timeout() {
    let r = fly(
        "mission-slow",
        &mission("three_waypoints.plan"),
        &["--waypoint-timeout", "2"],
    );
    assert_eq!(r.code, 10, "{}\n{}", r.stdout, r.report_text);
    let reason = r.report["failure"]["reason"].as_str().unwrap();
    assert!(
        reason.contains("waypoint 1 not reached within 2 s"),
        "{reason}"
    );
}

#[test]
fn same_seed_same_bytes_different_seed_different_trajectory() {
    let link = [
        "--link-delay",
        "walk:20..60:0.05",
        "--link-loss",
        "0.05",
        "--seed",
    ];
    let with = |seed: &'static str| {
        let mut v = link.to_vec();
        v.push(seed);
        v
    };
    let plan = mission("three_waypoints.plan");
    let a = fly("mission-seed-a", &plan, &with("7"));
    let b = fly("mission-seed-b", &plan, &with("7"));
    let c = fly("mission-seed-c", &plan, &with("8"));
    assert_eq!(a.code, 0, "{}\n{}", a.stdout, a.report_text);
    assert_eq!(a.report_text, b.report_text, "same seed, different reports");
    assert!(
        a.trajectory == b.trajectory,
        "same seed, different trajectories"
    );
    assert!(
        a.trajectory != c.trajectory,
        "different seeds, same trajectory"
    );
    assert!(
        a.report["max_delay_ms"].as_f64().unwrap() > 20.0,
        "{}",
        a.report_text
    );
}

#[test]
fn a_sweep_reports_every_seed_and_the_worst() {
    let dir = scratch_dir("mission-sweep");
    let xml = dir.join("r.xml");
    let r = fly(
        "mission-sweep-run",
        &mission("three_waypoints.plan"),
        &[
            "--repeat",
            "3",
            "--seed",
            "11",
            "--link-delay",
            "walk:20..60:0.05",
            "--report",
            xml.to_str().unwrap(),
        ],
    );
    assert_eq!(r.code, 0, "{}\n{}", r.stdout, r.report_text);
    let runs = r.report["runs"].as_array().unwrap();
    let seeds: Vec<u64> = runs.iter().map(|x| x["seed"].as_u64().unwrap()).collect();
    assert_eq!(seeds, [11, 12, 13]);
    let worst = r.report["worst"]["max_delay_ms"].as_f64().unwrap();
    for run in runs {
        assert!(
            run["max_delay_ms"].as_f64().unwrap() <= worst,
            "{}",
            r.report_text
        );
    }
    let junit = std::fs::read_to_string(xml).unwrap();
    assert!(junit.contains("tests=\"3\" failures=\"0\""), "{junit}");
}

#[test]
fn a_sweep_over_plant_corners_names_the_worst_corner() {
    let r = fly(
        "mission-corners",
        &mission("three_waypoints.plan"),
        &["--repeat", "2", "--seed", "5", "--plant-corners"],
    );
    assert_eq!(r.code, 0, "{}\n{}", r.stdout, r.report_text);
    let runs = r.report["runs"].as_array().unwrap();
    // Two seeds at each of the four corners: inertia and damping at 0.9 and 1.1 (the
    // certificate's ranges with its 10 % plant margin).
    assert_eq!(runs.len(), 8, "{}", r.report_text);
    let corner = |v: &serde_json::Value| {
        let p = &v["plant"];
        (
            (p["inertia"].as_f64().unwrap() * 100.0).round() as i64,
            (p["damping"].as_f64().unwrap() * 100.0).round() as i64,
        )
    };
    let mut seen: Vec<_> = runs.iter().map(corner).collect();
    seen.sort();
    seen.dedup();
    assert_eq!(seen, [(90, 90), (90, 110), (110, 90), (110, 110)]);
    // The worst run is one of them and says which; all passed, so it is the one with the
    // largest delay, then tilt, then flight time (Report::badness).
    let worst = &r.report["worst"];
    let key = |v: &serde_json::Value| {
        (
            v["max_delay_ms"].as_f64().unwrap(),
            v["max_tilt_deg"].as_f64().unwrap(),
            v["sim_time_s"].as_f64().unwrap(),
        )
    };
    let top = runs
        .iter()
        .max_by(|a, b| key(a).partial_cmp(&key(b)).unwrap())
        .unwrap();
    assert_eq!(corner(worst), corner(top), "{}", r.report_text);
    assert_eq!(worst["seed"], top["seed"], "{}", r.report_text);
    assert!(r.stdout.contains("8/8 runs passed"), "{}", r.stdout);
    assert!(r.stdout.contains(", plant inertia x"), "{}", r.stdout);
    // The corners change the flight: not all eight runs take the same time.
    let mut times: Vec<_> = runs.iter().map(|v| v["sim_time_s"].to_string()).collect();
    times.dedup();
    assert!(times.len() > 1, "{}", r.report_text);
}

#[test]
fn a_broken_speed_envelope_fails_as_envelope() {
    let r = fly(
        "mission-envelope",
        &mission("three_waypoints.plan"),
        &["--max-speed", "0.1"],
    );
    assert_eq!(r.code, 13, "{}\n{}", r.stdout, r.report_text);
    let reason = r.report["failure"]["reason"].as_str().unwrap();
    assert!(
        reason.contains("speed") && reason.contains("> 0.10 m/s"),
        "{reason}"
    );
}

#[test]
fn a_delay_beyond_the_certificate_fails_as_failsafe() {
    // 150 ms each way: a 300 ms round trip, beyond d2 = 200 ms.
    let r = fly(
        "mission-failsafe",
        &mission("three_waypoints.plan"),
        &["--link-delay", "const:150"],
    );
    assert_eq!(r.code, 12, "{}\n{}", r.stdout, r.report_text);
    assert_eq!(r.report["failure"]["kind"], "failsafe");
    assert!(!r.report["failsafes"].as_array().unwrap().is_empty());
}

#[test]
fn without_lockstep_the_flight_is_paced_at_the_speedup() {
    let dir = scratch_dir("mission-paced");
    let report = dir.join("r.json");
    let started = std::time::Instant::now();
    let out = Command::new(rovbridge_bin())
        .args(["sim", "--speedup", "20", "--params"])
        .arg(default_params())
        .arg("--mission")
        .arg(mission("three_waypoints.plan"))
        .arg("--report")
        .arg(&report)
        .output()
        .expect("rovbridge runs");
    let wall = started.elapsed().as_secs_f64();
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let sim = r["sim_time_s"].as_f64().unwrap();
    // Paced: never faster than 20x (lockstep flies this in a fraction of a second).
    assert!(
        wall >= sim / 20.0,
        "{sim} s simulated in {wall} s of wall time"
    );
}
