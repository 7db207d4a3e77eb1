//! Pilot input: MANUAL_CONTROL from the allowed station only, MANUAL's thrust, the modes that
//! were refused before (STABILIZE, ALT_HOLD), the pilot-input failsafe, and MANUAL_CONTROL as
//! a ground-station heartbeat.

use super::*;

fn sticks(x: i16, z: i16) -> MavMessage {
    manual_control(x, z, 0)
}

/// A MANUAL_CONTROL to the vehicle: surge stick `x`, throttle `z`, the `buttons` bitmask.
pub(super) fn manual_control(x: i16, z: i16, buttons: u16) -> MavMessage {
    MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        target: 1,
        x,
        y: 0,
        z,
        r: 0,
        buttons,
        ..Default::default()
    })
}

/// One state sample at rest and the body wrench of the command the step sends for it.
pub(super) fn wrench(r: &mut Rig) -> nalgebra::Vector6<f64> {
    r.now += Duration::from_millis(20);
    r.stamp += 20_000;
    let s = StateSample {
        stamp: Stamp(r.stamp),
        eta: nalgebra::Vector6::new(0.0, 0.0, 2.0, 0.0, 0.0, 0.0),
        nu: nalgebra::Vector6::zeros(),
    };
    r.v.handle_plant(r.now, &MavHeader::default(), &contract::state_message(&s));
    r.v.step(r.now);
    let model = r.v.params().model().unwrap();
    let cmd =
        r.v.drain()
            .find_map(|(d, m)| match (d, m) {
                (Dest::Plant, MavMessage::HIL_ACTUATOR_CONTROLS(c)) => Some(c),
                _ => None,
            })
            .expect("a command");
    model.wrench(&contract::parse_command(&cmd, &model).thrusts)
}

#[test]
fn manual_control_drives_manual_from_sysid_mygcs_only() {
    let mut r = Rig::new();
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED));
    let stranger = MavHeader {
        system_id: 7,
        ..GCS
    };
    r.v.handle_gcs(r.now, &stranger, &sticks(1000, 500));
    assert!(wrench(&mut r).norm() < 1e-9, "not SYSID_MYGCS: ignored");
    r.gcs(sticks(1000, 500));
    let w = wrench(&mut r);
    assert!(w[0] > 1.0 && w[2].abs() < 1e-6, "forward only: {w}");
    r.gcs(sticks(0, 1000));
    let w = wrench(&mut r);
    assert!(w[2] < -1.0 && w[0].abs() < 1e-6, "throttle up is -z: {w}");
}

#[test]
fn stabilize_and_alt_hold_are_offered_and_the_input_timeout_disarms() {
    let mut r = Rig::new();
    for mode in [0.0, 2.0] {
        let (ack, _) = r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, mode, 0., 0., 0., 0., 0.]);
        assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED), "mode {mode}");
    }
    assert_eq!(r.v.mode(), Mode::AltHold);
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(r.v.target().map(|t| t.position.z), Some(0.0));
    r.gcs(sticks(0, 500));
    let mut said = Vec::new();
    for _ in 0..200 {
        said.extend(r.state([0.0, 0.0, 0.0]).iter().filter_map(text));
        r.v.tick(r.now);
        said.extend(r.out().iter().filter_map(text));
    }
    assert!(said.iter().any(|t| t == "Lost manual control"), "{said:?}");
    assert!(!r.v.is_armed(), "FS_PILOT_INPUT 2 disarms");
}

/// The station's HEARTBEAT, as QGroundControl sends it.
fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    })
}

#[test]
fn manual_control_alone_keeps_the_gcs_failsafe_quiet_as_a_heartbeat() {
    // ArduSub/GCS_MAVLink_Sub.cpp: MANUAL_CONTROL from the GCS is "considered to be a
    // 'heartbeat' from the ground station for failsafe purposes". Before, the heartbeat alone
    // counted: 5 s (FS_GCS_TIMEOUT) of joystick input without one disarmed (FS_GCS_ENABLE 2).
    let mut r = Rig::new();
    assert_eq!(
        r.v.params().failsafe.gcs_action,
        crate::params::FailsafeAction::Disarm
    );
    r.gcs(gcs_heartbeat());
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED));
    let mut said = Vec::new();
    // 8 s of sticks at 10 Hz, no heartbeat: beyond the 5 s timeout.
    for i in 0..400 {
        if i % 5 == 0 {
            said.extend(r.gcs(sticks(0, 500)).iter().filter_map(text));
        }
        said.extend(r.state([0.0, 0.0, 0.0]).iter().filter_map(text));
        r.v.tick(r.now);
        said.extend(r.out().iter().filter_map(text));
    }
    assert!(
        !said.iter().any(|t| t.contains("GCS")),
        "no GCS failsafe: {said:?}"
    );
    assert!(r.v.is_armed());
    // A stranger's MANUAL_CONTROL is no heartbeat: with the sticks gone, the failsafe fires.
    let stranger = MavHeader {
        system_id: 7,
        ..GCS
    };
    for i in 0..400 {
        if i % 5 == 0 {
            r.v.handle_gcs(r.now, &stranger, &sticks(0, 500));
        }
        said.extend(r.state([0.0, 0.0, 0.0]).iter().filter_map(text));
        r.v.tick(r.now);
        said.extend(r.out().iter().filter_map(text));
    }
    assert!(
        said.iter().any(|t| t.contains("GCS 255 heartbeat lost")),
        "{said:?}"
    );
}
