//! The QGroundControl / MAVSDK ArduSub workflow from the start (issue 14), with real clients
//! from the project's `.venv` (tests/python/qgc_workflow.py) against `rovbridge sim --lockstep`:
//! MAVSDK-Python's health all OK, position, home and battery with no origin ever sent, and
//! arming; pymavlink's checks of GPS_RAW_INT, GPS_GLOBAL_ORIGIN / HOME_POSITION (at start and
//! on change), BATTERY_STATUS and SYS_STATUS from the simulated 4S battery, base_mode,
//! SCALED_PRESSURE2, AUTOPILOT_VERSION's uid and the SET_MODE ack; quiet texts (a 20 Hz setpoint
//! stream, throttled refusals, a long refusal in whole chunks split between words).
//!
//! Each test runs on a scratch copy of params/bluerov2.toml (its `[origin]` is the default).

use rovbridge_testkit as common;

use common::*;
use std::time::Duration;

async fn run(scenario: &str, tag: &str) {
    let params = scratch_params(tag);
    let dir = params.parent().unwrap().to_path_buf();
    let args = sim_args(&params, "udpin:127.0.0.1:0", &["--lockstep"]);
    let sim = spawn_ready(&rovbridge_bin(), &args).await;
    let gcs = ready_field(&sim.ready, "gcs");
    run_scenario("qgc_workflow.py", scenario, &gcs, Duration::from_secs(300)).await;
    sim.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn mavsdk_health_all_ok_position_home_battery_and_arm_with_no_origin_sent() {
    run("health", "qgc-health").await;
}

#[tokio::test]
async fn pymavlink_sees_position_battery_and_ardusub_fields_from_the_start() {
    run("fields", "qgc-fields").await;
}

/// Issue 14: a 20 Hz setpoint stream brought 40 STATUSTEXT a second (two chunks per accepted
/// target, cut mid-number) and refusals at the setpoint rate.
#[tokio::test]
async fn a_20_hz_setpoint_stream_is_quiet_and_a_long_refusal_arrives_whole() {
    run("quiet", "qgc-quiet").await;
}
