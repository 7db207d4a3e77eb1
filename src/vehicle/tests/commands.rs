//! Commands: misaddressed and unknown ones, home and origin, DO_REPOSITION.

use super::*;

#[test]
fn unknown_and_misaddressed_commands() {
    let mut r = Rig::new();
    let (ack, _) = r.long(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]);
    assert_eq!(ack, Some(MavResult::MAV_RESULT_UNSUPPORTED));
    let (ack, out) = r.long_to(
        5,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, None);
    assert!(out.is_empty());
    assert!(!r.v.is_armed());
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [0.5, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MavResult::MAV_RESULT_DENIED));
    let (ack, _) = r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 1.0, 0., 0., 0., 0., 0.]);
    assert_eq!(
        ack,
        Some(MavResult::MAV_RESULT_DENIED),
        "ACRO is not offered"
    );
}

#[test]
fn set_home_and_origin() {
    use MavResult::*;
    let mut r = Rig::new();
    r.state([1.0, 2.0, 3.0]);
    let (ack, out) = r.long(MavCmd::MAV_CMD_DO_SET_HOME, [1.0, 0., 0., 0., 0., 0., 0.]);
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert!(
        !out.iter()
            .any(|m| matches!(m, MavMessage::HOME_POSITION(_))),
        "no home on the globe before there is an origin"
    );
    let ack = r.int(
        MavCmd::MAV_CMD_DO_SET_HOME,
        MavFrame::MAV_FRAME_GLOBAL_INT,
        [0.0; 4],
        (ORIGIN.0, ORIGIN.1, 0.0),
    );
    assert_eq!(ack, MAV_RESULT_DENIED, "no origin yet");
    let out = r.gcs(MavMessage::SET_GPS_GLOBAL_ORIGIN(
        SET_GPS_GLOBAL_ORIGIN_DATA {
            latitude: ORIGIN.0,
            longitude: ORIGIN.1,
            altitude: 0,
            target_system: 1,
            time_usec: 0,
        },
    ));
    assert!(
        out.iter().any(
            |m| matches!(m, MavMessage::HOME_POSITION(h) if h.x == 1.0 && h.z == 3.0
                && h.latitude == ORIGIN.0 + ONE_M_NORTH)
        ),
        "home resent when the origin is set"
    );
    let ack = r.int(
        MavCmd::MAV_CMD_DO_SET_HOME,
        MavFrame::MAV_FRAME_GLOBAL_INT,
        [0.0; 4],
        (ORIGIN.0 + ONE_M_NORTH, ORIGIN.1, -2.0),
    );
    assert_eq!(ack, MAV_RESULT_ACCEPTED);
    let h = r.v.home.unwrap();
    assert!(
        (h.x - 1.0).abs() < 0.01 && h.y.abs() < 1e-6 && (h.z - 2.0).abs() < 1e-6,
        "{h}"
    );
    // A bad origin is refused with a reason and changes nothing.
    let out = r.gcs(MavMessage::SET_GPS_GLOBAL_ORIGIN(
        SET_GPS_GLOBAL_ORIGIN_DATA {
            latitude: 950_000_000,
            longitude: 0,
            altitude: 0,
            target_system: 1,
            time_usec: 0,
        },
    ));
    assert!(texts(&out).contains("Origin refused"));
    assert_eq!(r.v.origin().unwrap().lat, f64::from(ORIGIN.0) * 1e-7);
}

#[test]
fn do_reposition_acks() {
    use MavResult::*;
    let mut r = Rig::new();
    let go = |r: &mut Rig, flags: f32, north: i32, alt: f32| {
        r.int(
            MavCmd::MAV_CMD_DO_REPOSITION,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            [-1.0, flags, 0.0, f32::NAN],
            (ORIGIN.0 + north, ORIGIN.1, alt),
        )
    };
    assert_eq!(
        go(&mut r, 1.0, ONE_M_NORTH, -1.0),
        MAV_RESULT_DENIED,
        "no origin"
    );
    r.origin();
    assert_eq!(
        go(&mut r, 0.0, ONE_M_NORTH, -1.0),
        MAV_RESULT_DENIED,
        "MANUAL, no flag"
    );
    let (a, _) = r.long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(a, Some(MAV_RESULT_ACCEPTED));
    assert_eq!(go(&mut r, 1.0, ONE_M_NORTH, -1.0), MAV_RESULT_ACCEPTED);
    assert_eq!(r.v.mode(), Mode::Guided);
    let t = r.v.target().unwrap();
    assert!(
        (t.position.x - 1.0).abs() < 0.01 && (t.position.z - 1.0).abs() < 1e-6,
        "{t:?}"
    );
    // Outside the gate's region: DENIED, the target stays.
    assert_eq!(go(&mut r, 0.0, 100 * ONE_M_NORTH, -1.0), MAV_RESULT_DENIED);
    assert_eq!(r.v.target(), Some(t));
    // NaN altitude keeps the depth.
    assert_eq!(
        go(&mut r, 0.0, 2 * ONE_M_NORTH, f32::NAN),
        MAV_RESULT_ACCEPTED
    );
    assert!((r.v.target().unwrap().position.z - 1.0).abs() < 1e-6);
    // Unsupported frame.
    let ack = r.int(
        MavCmd::MAV_CMD_DO_REPOSITION,
        MavFrame::MAV_FRAME_LOCAL_NED,
        [-1.0, 0.0, 0.0, 0.0],
        (0, 0, 0.0),
    );
    assert_eq!(ack, MAV_RESULT_DENIED);
}
