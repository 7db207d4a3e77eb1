//! Tests of the emulated ArduSub: pilot input filtering, failsafe, commands, STABILIZE, streams.

use super::*;
use nalgebra::Vector6;
use rovbridge_core::control::Stamp;
use rovbridge_core::params::Params;

fn sub(setup: ArduSubSetup) -> ArduSub {
    let p = Params::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../params/bluerov2.toml"
    ))
    .unwrap();
    ArduSub::new(setup, Chain::bluerov2(p.model().unwrap()))
}

fn level() -> StateSample {
    StateSample {
        stamp: Stamp(0),
        eta: Vector6::zeros(),
        nu: Vector6::zeros(),
    }
}

fn stick(x: i16) -> MavMessage {
    MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        target: 1,
        x,
        y: 0,
        z: 500,
        r: 0,
        ..Default::default()
    })
}

fn command(cmd: MavCmd, p1: f32, p2: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: 1,
        target_component: 1,
        command: cmd,
        param1: p1,
        param2: p2,
        ..Default::default()
    })
}

fn acks(s: &mut ArduSub) -> Vec<(MavCmd, MavResult)> {
    s.take_outbox()
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
            _ => None,
        })
        .collect()
}

const MS: Nanos = 1_000_000;

#[test]
fn pilot_input_counts_only_from_sysid_mygcs_and_only_when_armed() {
    let mut s = sub(ArduSubSetup::default());
    s.handle(0, 255, &stick(500));
    assert_eq!(
        s.run(MS, &level()).norm(),
        0.0,
        "disarmed: motors at 1500 µs"
    );
    s.handle(
        2 * MS,
        255,
        &command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
    );
    assert!(s.armed());
    let f = s.run(3 * MS, &level());
    assert!(f[2] > 1.0 && f[0] < -1.0, "half forward stick: {f}");
    // Another station's stick is ignored, and said so.
    s.handle(4 * MS, 254, &stick(-1000));
    assert_eq!(s.pilot().x, 500);
    assert_eq!(
        s.take_happenings(),
        vec![Happening::IgnoredPilot { sysid: 254 }]
    );
}

#[test]
fn silence_for_fs_pilot_timeout_neutralises_the_input() {
    let mut s = sub(ArduSubSetup::default());
    s.handle(
        0,
        255,
        &command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
    );
    s.handle(0, 255, &stick(800));
    assert!(s.run(2_900 * MS, &level()).norm() > 1.0, "still within 3 s");
    assert!(s.take_happenings().is_empty());
    let f = s.run(3_001 * MS, &level());
    assert_eq!(f.norm(), 0.0, "neutral after FS_PILOT_TIMEOUT");
    assert_eq!(s.take_happenings(), vec![Happening::LostManualControl]);
    assert!(s.take_outbox().iter().any(|m| matches!(m,
        MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").starts_with("Lost manual control"))));
    // FS_PILOT_INPUT's default 2: disarmed as well (ArduSub/Parameters.cpp, failsafe.cpp).
    assert!(!s.armed(), "disarmed by FS_PILOT_INPUT = 2");
    // Once only; a new stick clears the failsafe, but the motors stay off until re-armed.
    s.run(4_000 * MS, &level());
    assert!(s.take_happenings().is_empty());
    s.handle(4_001 * MS, 255, &stick(800));
    assert_eq!(s.run(4_002 * MS, &level()).norm(), 0.0, "still disarmed");
    s.handle(
        4_003 * MS,
        255,
        &command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
    );
    assert!(s.run(4_004 * MS, &level()).norm() > 1.0);
}

#[test]
fn commands_are_acknowledged_as_ardupilot_does() {
    let mut s = sub(ArduSubSetup {
        my_gcs: 255,
        dvl: false,
    });
    s.handle(0, 255, &command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 0.0));
    s.handle(0, 255, &command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 4.0));
    s.handle(0, 255, &command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 5.0));
    s.handle(
        0,
        255,
        &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 20_000.0),
    );
    s.handle(
        0,
        255,
        &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 999.0, 20_000.0),
    );
    use MavResult::*;
    assert_eq!(
        acks(&mut s),
        vec![
            (MavCmd::MAV_CMD_DO_SET_MODE, MAV_RESULT_ACCEPTED),
            (MavCmd::MAV_CMD_DO_SET_MODE, MAV_RESULT_FAILED),
            (MavCmd::MAV_CMD_DO_SET_MODE, MAV_RESULT_UNSUPPORTED),
            (MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, MAV_RESULT_ACCEPTED),
            (MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, MAV_RESULT_FAILED),
        ]
    );
    assert_eq!(
        s.mode(),
        mode::STABILIZE,
        "GUIDED needs a position: refused"
    );
    s.handle(
        7 * MS,
        255,
        &MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: 42,
            ..Default::default()
        }),
    );
    let reply = s.take_outbox();
    assert!(
        matches!(
            reply[..],
            [MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 7_000_000,
                ts1: 42,
                ..
            })]
        ),
        "{reply:?}"
    );
}

#[test]
fn streams_follow_message_interval_and_need_a_dvl_for_position() {
    for dvl in [true, false] {
        let mut s = sub(ArduSubSetup { my_gcs: 255, dvl });
        s.handle(
            0,
            255,
            &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 20_000.0),
        );
        s.handle(
            0,
            255,
            &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 32.0, 20_000.0),
        );
        s.take_outbox();
        let (mut att, mut pos) = (0, 0);
        let mut t = 0;
        while t < 1_000 * MS {
            s.run(t, &level());
            for m in s.take_outbox() {
                match m {
                    MavMessage::ATTITUDE(_) => att += 1,
                    MavMessage::LOCAL_POSITION_NED(_) => pos += 1,
                    _ => {}
                }
            }
            t += LOOP_NS;
        }
        assert_eq!(att, 50, "50 Hz asked");
        assert_eq!(pos, if dvl { 50 } else { 0 });
    }
}

#[test]
fn stabilize_levels_roll_and_holds_the_heading() {
    let mut s = sub(ArduSubSetup::default());
    s.handle(0, 255, &command(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 0.0));
    s.handle(
        0,
        255,
        &command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
    );
    s.handle(0, 255, &stick(0));
    let mut state = level();
    state.eta[5] = 1.0;
    s.run(300 * MS, &state); // heading 1.0 rad held from here
    state.eta[3] = 0.2; // rolled right
    state.eta[5] = 1.1; // turned right past the held heading
    let f = s.run(310 * MS, &state);
    // Roll back left: the right vertical thruster (5, roll factor +1) pushes up (negative).
    assert!(f[4] < f[5], "roll correction: {f}");
    // Yaw back left: motors with yaw factor -1 (2 and 3) push forward.
    assert!(
        f[1] > 0.0 && f[2] > 0.0 && f[0] < 0.0 && f[3] < 0.0,
        "yaw correction: {f}"
    );
}
