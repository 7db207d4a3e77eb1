//! Telemetry: message requests and intervals, REQUEST_DATA_STREAM groups, what the streams carry.

use super::*;

#[test]
fn message_requests_and_intervals() {
    use MavResult::*;
    let mut r = Rig::new();
    let (ack, out) = r.long(
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        [30.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert!(out.iter().any(|m| matches!(m,
        MavMessage::MESSAGE_INTERVAL(i) if i.message_id == 30 && i.interval_us == 100_000)));
    let (_, out) = r.long(
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        [9999.0, 0., 0., 0., 0., 0., 0.],
    );
    assert!(out.iter().any(|m| matches!(m,
        MavMessage::MESSAGE_INTERVAL(i) if i.message_id == 9999 && i.interval_us == 0)));
    let (_, out) = r.long(
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        [148.0, 0., 0., 0., 0., 0., 0.],
    );
    assert!(out.iter().any(|m| matches!(m,
        MavMessage::MESSAGE_INTERVAL(i) if i.interval_us == -1)));
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        [-1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_DENIED));

    let (ack, _) = r.long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [245.0, 500_000.0, 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert_eq!(
        r.v.scheduler.interval(245),
        Some(Duration::from_millis(500))
    );
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [9999.0, 1000.0, 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_DENIED));

    let (ack, out) = r.long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [148.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    let caps = out
        .iter()
        .find_map(|m| match m {
            MavMessage::AUTOPILOT_VERSION(a) => Some(a.capabilities),
            _ => None,
        })
        .unwrap();
    assert!(caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT));
    assert!(!caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP));
    for (id, result) in [
        (242.0, MAV_RESULT_FAILED), // home: set from the first state, but no origin yet
        (300.0, MAV_RESULT_ACCEPTED),
        (2.0, MAV_RESULT_ACCEPTED),
        (49.0, MAV_RESULT_FAILED),       // no origin yet
        (33.0, MAV_RESULT_FAILED),       // GLOBAL_POSITION_INT needs the origin
        (435.0, MAV_RESULT_UNSUPPORTED), // AVAILABLE_MODES
        (397.0, MAV_RESULT_UNSUPPORTED), // COMPONENT_METADATA
        (-3.0, MAV_RESULT_DENIED),
    ] {
        let (ack, _) = r.long(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [id, 0., 0., 0., 0., 0., 0.],
        );
        assert_eq!(ack, Some(result), "REQUEST_MESSAGE {id}");
    }
    let (ack, out) = r.long(
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::AUTOPILOT_VERSION(_))));
    let (ack, out) = r.long(
        MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::PROTOCOL_VERSION(_))));
    r.origin();
    let (ack, out) = r.long(MavCmd::MAV_CMD_GET_HOME_POSITION, [0.0; 7]);
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::HOME_POSITION(_))));
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [49.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
}

#[test]
fn data_stream_groups_set_and_stop_rates() {
    let mut r = Rig::new();
    let req = |r: &mut Rig, stream, rate, on| {
        r.gcs(MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: rate,
            target_system: 1,
            target_component: 1,
            req_stream_id: stream,
            start_stop: on,
        }))
    };
    req(&mut r, MavDataStream::MAV_DATA_STREAM_POSITION, 2, 1);
    for id in [ids::LOCAL_POSITION_NED, ids::GLOBAL_POSITION_INT] {
        assert_eq!(r.v.scheduler.interval(id), Some(Duration::from_millis(500)));
    }
    req(&mut r, MavDataStream::MAV_DATA_STREAM_ALL, 0, 0);
    assert_eq!(r.v.scheduler.interval(ids::ATTITUDE), None);
    assert_eq!(r.v.scheduler.interval(ids::SYS_STATUS), None);
    assert!(r.v.scheduler.interval(ids::HEARTBEAT).is_some());
    req(&mut r, MavDataStream::MAV_DATA_STREAM_EXTRA1, 5, 1);
    assert_eq!(
        r.v.scheduler.interval(ids::ATTITUDE),
        Some(Duration::from_millis(200))
    );
}

#[test]
fn streams_carry_depth_and_the_global_position() {
    let mut r = Rig::new();
    r.state([1.0, 0.0, 2.0]);
    let p = r.v.build(ids::SCALED_PRESSURE).unwrap();
    let MavMessage::SCALED_PRESSURE(s) = &p[0] else {
        panic!()
    };
    assert!(
        (s.press_abs - (1013.25 + 2.0 * 100.52)).abs() < 0.1,
        "{}",
        s.press_abs
    );
    assert!(r.v.build(ids::GLOBAL_POSITION_INT).unwrap().is_empty());
    r.origin();
    let g = r.v.build(ids::GLOBAL_POSITION_INT).unwrap();
    let MavMessage::GLOBAL_POSITION_INT(g) = &g[0] else {
        panic!()
    };
    assert_eq!(g.relative_alt, -2000);
    assert!((g.lat - ORIGIN.0 - ONE_M_NORTH).abs() <= 1, "{}", g.lat);
    for id in [
        ids::SYSTEM_TIME,
        ids::SERVO_OUTPUT_RAW,
        ids::VFR_HUD,
        ids::EXTENDED_SYS_STATE,
        ids::MISSION_CURRENT,
    ] {
        assert_eq!(r.v.build(id).unwrap().len(), 1, "{id}");
    }
    let MavMessage::SERVO_OUTPUT_RAW(s) = &r.v.build(ids::SERVO_OUTPUT_RAW).unwrap()[0] else {
        panic!()
    };
    assert_eq!((s.servo1_raw, s.servo6_raw, s.servo7_raw), (1500, 1500, 0));
    assert!(
        r.v.build(ids::NAV_CONTROLLER_OUTPUT).unwrap().is_empty(),
        "no target yet"
    );
    r.guided_armed();
    assert_eq!(r.v.build(ids::NAV_CONTROLLER_OUTPUT).unwrap().len(), 1);
}

/// A TIMESYNC request answered at the clock's zero (lockstep before the first sample) still
/// reads as an answer: tc1 = 0 would make the asker take it for a request of ours.
#[test]
fn a_timesync_answer_at_time_zero_is_not_a_request() {
    let mut v = Vehicle::new(params(), Box::new(NearGate)).unwrap();
    let request = MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1: 4242,
        ..Default::default()
    });
    v.handle_gcs(Duration::ZERO, &MavHeader::default(), &request);
    let reply = v
        .drain()
        .find_map(|(_, m)| match m {
            MavMessage::TIMESYNC(t) if t.ts1 == 4242 => Some(t.tc1),
            _ => None,
        })
        .expect("an answer");
    assert_ne!(reply, 0);
}
