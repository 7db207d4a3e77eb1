//! Guided targets from the ground station: SET_POSITION_TARGET_GLOBAL_INT and its origin;
//! velocity and yaw-rate targets.

use super::*;

#[test]
fn global_int_targets_need_an_origin() {
    let mut r = Rig::new();
    r.guided_armed();
    let target = |r: &mut Rig, frame, alt| {
        r.gcs(MavMessage::SET_POSITION_TARGET_GLOBAL_INT(
            SET_POSITION_TARGET_GLOBAL_INT_DATA {
                lat_int: ORIGIN.0 + 2 * ONE_M_NORTH,
                lon_int: ORIGIN.1,
                alt,
                type_mask: PositionTargetTypemask::from_bits_truncate(0x0DF8),
                coordinate_frame: frame,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            },
        ))
    };
    let out = target(&mut r, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1.0);
    assert!(
        texts(&out).contains("SET_GPS_GLOBAL_ORIGIN"),
        "{}",
        texts(&out)
    );
    r.origin();
    let out = target(&mut r, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1.5);
    assert!(
        !texts(&out).contains("Target"),
        "an accepted target is answered by its echo, not a text: {}",
        texts(&out)
    );
    let t = r.v.target().unwrap();
    assert!((t.position.x - 2.0).abs() < 0.02 && (t.position.z - 1.5).abs() < 1e-6);
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::POSITION_TARGET_GLOBAL_INT(_))));
    target(&mut r, MavFrame::MAV_FRAME_GLOBAL_INT, -0.5);
    assert!((r.v.target().unwrap().position.z - 0.5).abs() < 1e-6);
}

fn velocity(
    r: &mut Rig,
    frame: MavFrame,
    mask: u16,
    v: [f32; 3],
    yaw_rate: f32,
) -> Vec<MavMessage> {
    r.gcs(MavMessage::SET_POSITION_TARGET_LOCAL_NED(
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            vx: v[0],
            vy: v[1],
            vz: v[2],
            yaw_rate,
            type_mask: PositionTargetTypemask::from_bits_truncate(mask),
            coordinate_frame: frame,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        },
    ))
}

/// Issue 14: GUIDED velocity and yaw-rate targets were refused. Now the setpoint moves at the
/// commanded rate, a step per state sample, each through the acceptance point.
#[test]
fn a_velocity_and_yaw_rate_target_moves_the_setpoint_at_its_rate() {
    let mut r = Rig::new();
    r.guided_armed();
    let out = velocity(
        &mut r,
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x05C7,
        [0.5, 0.0, 0.1],
        0.2,
    );
    assert!(!texts(&out).contains("refused"), "{}", texts(&out));
    let before = r.v.counters().targets_accepted;
    for _ in 0..51 {
        let here = r.v.target().unwrap().position;
        r.state([here.x, here.y, here.z]);
    }
    // 50 steps of 20 ms after the first sample: 1 s of motion.
    let t = r.v.target().unwrap();
    assert!(
        (t.position - Vector3::new(0.5, 0.0, 0.1)).norm() < 1e-6,
        "{t:?}"
    );
    assert!((t.yaw - 0.2).abs() < 1e-6, "{t:?}");
    assert_eq!(
        r.v.counters().targets_accepted - before,
        50,
        "each step decided"
    );
}

#[test]
fn a_body_frame_velocity_turns_with_the_heading_and_a_position_target_ends_it() {
    let mut r = Rig::new();
    r.guided_armed();
    // Heading 0: body x is north. Velocity forward 1 m/s in BODY_NED, yaw kept.
    velocity(
        &mut r,
        MavFrame::MAV_FRAME_BODY_NED,
        0x0DC7,
        [1.0, 0.0, 0.0],
        0.0,
    );
    for _ in 0..11 {
        r.state([0.0, 0.0, 0.0]);
    }
    let x = r.v.target().unwrap().position.x;
    assert!((x - 0.2).abs() < 1e-9, "{x}");
    // A position target takes over: the velocity no longer moves the setpoint.
    r.gcs(MavMessage::SET_POSITION_TARGET_LOCAL_NED(
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: 1.0,
            y: 1.0,
            z: 0.5,
            type_mask: PositionTargetTypemask::from_bits_truncate(0x0DF8),
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        },
    ));
    for _ in 0..10 {
        r.state([0.0, 0.0, 0.0]);
    }
    assert_eq!(r.v.target().unwrap().position, Vector3::new(1.0, 1.0, 0.5));
}

#[test]
fn a_velocity_target_that_stops_arriving_stops_after_three_seconds() {
    let mut r = Rig::new();
    r.guided_armed();
    velocity(
        &mut r,
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x0DC7,
        [0.1, 0.0, 0.0],
        0.0,
    );
    let mut said = String::new();
    for _ in 0..200 {
        said += &texts(&r.state([0.0, 0.0, 0.0])); // 4 s
    }
    assert!(said.contains("Velocity target timed out"), "{said}");
    let x = r.v.target().unwrap().position.x;
    // Stopped after 3 s (150 samples) of 2 mm steps, give or take one sample.
    assert!((x - 0.3).abs() < 0.005, "{x}");
}

#[test]
fn a_velocity_target_renewed_changes_its_rate_and_a_refused_step_holds() {
    let mut r = Rig::new();
    r.guided_armed();
    velocity(
        &mut r,
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x0DC7,
        [1.0, 0.0, 0.0],
        0.0,
    );
    for _ in 0..11 {
        r.state([0.0, 0.0, 0.0]);
    }
    velocity(
        &mut r,
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x0DC7,
        [0.0, 2.0, 0.0],
        0.0,
    );
    for _ in 0..10 {
        r.state([0.0, 0.0, 0.0]);
    }
    let p = r.v.target().unwrap().position;
    assert!((p - Vector3::new(0.2, 0.4, 0.0)).norm() < 1e-9, "{p}");
    // The test gate refuses an error of 5 m: the setpoint stops short of it and holds.
    let mut said = String::new();
    for _ in 0..200 {
        said += &texts(&r.state([0.0, 0.0, 0.0]));
    }
    assert!(said.contains("Velocity target stopped"), "{said}");
    let y = r.v.target().unwrap().position.y;
    assert!(y > 4.9 && y < 5.0, "{y}");
}

struct SpeedBoundGate;

impl TargetGate for SpeedBoundGate {
    fn decide(&self, _: &GateQuery) -> GateDecision {
        Ok("any".into())
    }

    fn assumptions(&self) -> Vec<crate::certificate::Assumption> {
        use crate::axis::Axis;
        use crate::certificate::Assumption;
        vec![
            Assumption::Speed {
                axis: Axis::X,
                bound: 0.5,
            },
            Assumption::Speed {
                axis: Axis::Yaw,
                bound: 0.3,
            },
        ]
    }
}

#[test]
fn a_velocity_above_the_certified_speed_is_refused_with_the_figures() {
    let mut r = Rig::with_gate(params(), Box::new(SpeedBoundGate));
    r.guided_armed();
    let out = velocity(
        &mut r,
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x0DC7,
        [0.8, 0.0, 0.0],
        0.0,
    );
    assert!(
        flat_texts(&out).contains("x speed 0.80 m/s above the certified 0.50"),
        "{}",
        texts(&out)
    );
    let out = velocity(
        &mut r,
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x05C7,
        [0.4, 0.0, 0.0],
        0.5,
    );
    assert!(
        texts(&out).contains("yaw speed 0.50 rad/s"),
        "{}",
        texts(&out)
    );
    let held = r.v.target().unwrap();
    for _ in 0..10 {
        r.state([0.0, 0.0, 0.0]);
    }
    assert_eq!(r.v.target().unwrap(), held, "nothing flown");
    velocity(
        &mut r,
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x05C7,
        [0.4, 0.0, 0.0],
        0.2,
    );
    for _ in 0..11 {
        r.state([0.0, 0.0, 0.0]);
    }
    assert!((r.v.target().unwrap().position.x - 0.08).abs() < 1e-6);
}

#[test]
fn a_mission_leg_flies_within_the_certified_speed_bounds() {
    let mut r = Rig::with_gate(params(), Box::new(SpeedBoundGate));
    let l = MavFrame::MAV_FRAME_LOCAL_NED;
    let item = |seq: u16, command: MavCmd, p2: f32, x: i32| {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: 0.0,
            param2: p2,
            x,
            seq,
            command,
            target_system: 1,
            target_component: 1,
            frame: l,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..Default::default()
        })
    };
    r.gcs(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 3,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }));
    r.gcs(item(0, MavCmd::MAV_CMD_NAV_WAYPOINT, 0.0, 0));
    r.gcs(item(1, MavCmd::MAV_CMD_DO_CHANGE_SPEED, 2.0, 0));
    r.gcs(item(2, MavCmd::MAV_CMD_NAV_WAYPOINT, 0.0, 10_000));
    assert_eq!(r.v.mission().items().len(), 3);
    r.guided_armed();
    let (_, out) = r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 3.0, 0., 0., 0., 0., 0.]);
    assert!(
        flat_texts(&out)
            .contains("Mission item 2: leg at 0.40 m/s, not 2.00 (x speed certified to 0.50)"),
        "{}",
        texts(&out)
    );
    assert_eq!(r.v.mission().speed(), Some(2.0));
    // 0.8 of the x bound: 8 mm per 20 ms sample.
    for _ in 0..11 {
        r.state([0.0, 0.0, 0.0]);
    }
    assert!((r.v.target().unwrap().position.x - 0.08).abs() < 1e-9);
}
