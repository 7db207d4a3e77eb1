//! Joystick piloting with real pymavlink MANUAL_CONTROL (tests/python/pilot_input.py) against
//! `rovbridge sim` and the real rov-sitl: MANUAL, STABILIZE, ALT_HOLD (depth within 0.1 m while
//! the sticks push x and yaw), POSHOLD, the pilot-input failsafe (FS_PILOT_INPUT,
//! FS_PILOT_TIMEOUT), ArduSub's joystick parameters read and set through pymavlink, and the
//! joystick buttons (BTNn_FUNCTION: arm, depth hold, gain, a remapped arm_toggle).
//!
//! The flights run in real time, not in lockstep: a pilot's sticks and the pilot-input timeout
//! live on the wall clock (in lockstep the vehicle's clock runs hundreds of times faster than
//! the 20 Hz of MANUAL_CONTROL). On a loaded machine a scheduling hiccup breaks the certified
//! force-age bound, so the certificate failsafe is set to warn (FS_DLY_ENABLE 1), as in
//! tests/level_flight.rs: these tests are about the pilot's modes, not that failsafe.
//!
//! Before pilot input existed, every scenario failed: MANUAL_CONTROL was ignored (the vehicle
//! never moved in MANUAL), STABILIZE and ALT_HOLD were DENIED, and no JS_* / PILOT_* / FS_PILOT_*
//! parameter was listed. Each test runs on a scratch copy of params/bluerov2.toml.

use rovbridge_testkit as common;

use common::*;
use std::time::Duration;

/// Runs `scenario` against a fresh `rovbridge sim` in real time; panics with the script's output
/// on failure.
async fn fly(scenario: &str) {
    let params = scratch_params(&format!("pilot-{scenario}"));
    let text = std::fs::read_to_string(&params).unwrap();
    let warn = text.replacen("delay_action = \"hold\"", "delay_action = \"warn\"", 1);
    assert_ne!(text, warn, "the delay failsafe is set in the file");
    std::fs::write(&params, warn).unwrap();
    let args = sim_args(&params, "udpin:127.0.0.1:0", &[]);
    let sim = spawn_ready(&rovbridge_bin(), &args).await;
    let gcs = ready_field(&sim.ready, "gcs");
    let connect = format!("udpout:{gcs}");
    run_scenario(
        "pilot_input.py",
        scenario,
        &connect,
        Duration::from_secs(240),
    )
    .await;
    sim.stop().await;
}

#[tokio::test]
async fn manual_sticks_drive_the_thrusters() {
    fly("manual").await;
}

#[tokio::test]
async fn stabilize_turns_with_the_yaw_stick_and_holds_the_heading() {
    fly("stabilize").await;
}

#[tokio::test]
async fn alt_hold_keeps_the_depth_within_a_decimetre_while_the_sticks_push_x_and_yaw() {
    fly("althold").await;
}

#[tokio::test]
async fn poshold_sticks_move_the_held_position() {
    fly("poshold").await;
}

#[tokio::test]
async fn pilot_input_timeout_warns_or_disarms() {
    fly("timeout").await;
}

/// Before MANUAL_CONTROL counted as a heartbeat, a joystick-only station was disarmed by the
/// GCS failsafe FS_GCS_TIMEOUT after its last HEARTBEAT.
#[tokio::test]
async fn manual_control_alone_keeps_the_gcs_failsafe_quiet() {
    fly("joystick_heartbeat").await;
}

#[tokio::test]
async fn ardusub_pilot_parameters_are_listed_read_and_set() {
    fly("params").await;
}

/// Issue 14 item 7: MANUAL_CONTROL's buttons were ignored and no BTNn_FUNCTION was listed.
#[tokio::test]
async fn joystick_buttons_arm_switch_to_depth_hold_and_follow_btn_function() {
    fly("buttons").await;
}
