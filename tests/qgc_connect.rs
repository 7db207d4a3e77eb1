//! QGroundControl's connect-and-fly sequence (issue 14), replayed from its sources by
//! tests/python/qgc_connect.py with pymavlink against `rovbridge sim` (in real time): parameters
//! loaded (with every ArduSub parameter of QGC's Sub setup and joystick pages that the bridge
//! provides, docs/qgc-parameters.md, and none of those it leaves absent), the mission downloaded (fence and rally as its capability checks decide), the map
//! position and depth before any origin is sent, Go to location (DO_REPOSITION as
//! APMFirmwarePlugin sends it) and Change Depth, and a plan with DO_CHANGE_SPEED uploaded,
//! flown in AUTO at that speed and downloaded back. Also GUIDED velocity and yaw-rate targets
//! as an offboard script sends them, and MAVSDK-Python's mission_raw upload/download (both
//! against `rovbridge sim --lockstep`).
//!
//! Each test runs on a scratch copy of params/bluerov2.toml (its `[origin]` is the default).

use rovbridge_testkit as common;

use common::*;
use std::time::Duration;

async fn run(scenario: &str, tag: &str, extra: &[&str]) {
    let params = scratch_params(tag);
    let dir = params.parent().unwrap().to_path_buf();
    let args = sim_args(&params, "udpin:127.0.0.1:0", extra);
    let sim = spawn_ready(&rovbridge_bin(), &args).await;
    let gcs = ready_field(&sim.ready, "gcs");
    run_scenario("qgc_connect.py", scenario, &gcs, Duration::from_secs(400)).await;
    sim.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 14: one DO_CHANGE_SPEED item (QGC's mission speed) made the whole upload fail with
/// MAV_MISSION_UNSUPPORTED; here the plan is stored, flown at that speed and downloaded back.
#[tokio::test]
async fn qgc_connects_loads_params_and_plan_goes_to_changes_depth_and_flies_a_plan_with_speed() {
    // In real time: the plan's legs are watched through the 4 Hz target stream, which a
    // lockstep run (its simulated clock far ahead of the wall's) outruns.
    run("qgc", "qgc-connect", &[]).await;
}

/// Issue 14: GUIDED velocity and yaw-rate targets were refused.
#[tokio::test]
async fn guided_velocity_and_yaw_rate_targets_move_the_vehicle_and_stop_when_they_stop() {
    run("velocity", "qgc-velocity", &["--lockstep"]).await;
}

#[tokio::test]
async fn mavsdk_mission_raw_uploads_and_downloads_a_plan_with_speed_and_jump() {
    run("mavsdk", "qgc-mavsdk", &["--lockstep"]).await;
}
