//! Missions: upload, download, clear, refusals, flying AUTO, pausing, QGC's legacy go-to.

use super::*;

pub(super) fn wp(seq: u16, frame: MavFrame, x: i32, y: i32, z: f32, hold: f32) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        param1: hold,
        param2: 0.0,
        param4: f32::NAN,
        x,
        y,
        z,
        seq,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: 1,
        target_component: 1,
        frame,
        autocontinue: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        ..Default::default()
    })
}

pub(super) fn count(n: u16, t: MavMissionType) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: n,
        target_system: 1,
        target_component: 1,
        mission_type: t,
        opaque_id: 0,
    })
}

pub(super) fn mission_ack(out: &[MavMessage]) -> Option<MavMissionResult> {
    out.iter().find_map(|m| match m {
        MavMessage::MISSION_ACK(a) => Some(a.mavtype),
        _ => None,
    })
}

pub(super) fn requested(out: &[MavMessage]) -> Option<u16> {
    out.iter().find_map(|m| match m {
        MavMessage::MISSION_REQUEST_INT(q) => Some(q.seq),
        _ => None,
    })
}

/// Home plus three local waypoints (x, y in m * 1e4).
pub(super) fn square() -> Vec<MavMessage> {
    let l = MavFrame::MAV_FRAME_LOCAL_NED;
    vec![
        wp(0, l, 0, 0, 0.0, 0.0),
        wp(1, l, 10_000, 0, 0.5, 0.0),
        wp(2, l, 10_000, 10_000, 0.5, 1.0),
        wp(3, l, 0, 10_000, 0.5, 0.0),
    ]
}

pub(super) fn upload(r: &mut Rig, items: &[MavMessage]) -> Option<MavMissionResult> {
    let mut out = r.gcs(count(
        items.len() as u16,
        MavMissionType::MAV_MISSION_TYPE_MISSION,
    ));
    for item in items {
        let seq = requested(&out)?;
        let MavMessage::MISSION_ITEM_INT(i) = item else {
            panic!()
        };
        assert_eq!(seq, i.seq);
        out = r.gcs(item.clone());
    }
    mission_ack(&out)
}

#[test]
fn mission_upload_download_and_clear() {
    use MavMissionResult::*;
    let mut r = Rig::new();
    assert_eq!(upload(&mut r, &square()), Some(MAV_MISSION_ACCEPTED));
    assert_eq!(r.v.mission().items().len(), 4);
    let out = r.gcs(MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    ));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::MISSION_COUNT(c) if c.count == 4)));
    for (seq, sent) in square().iter().enumerate() {
        let out = r.gcs(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq: seq as u16,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }));
        let (MavMessage::MISSION_ITEM_INT(got), MavMessage::MISSION_ITEM_INT(sent)) =
            (&out[0], sent)
        else {
            panic!("{out:?}")
        };
        assert_eq!(
            (got.seq, got.x, got.y, got.z, got.param1),
            (sent.seq, sent.x, sent.y, sent.z, sent.param1)
        );
    }
    // Float download of a local item: metres.
    let out = r.gcs(MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
        seq: 2,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    assert!(matches!(&out[0], MavMessage::MISSION_ITEM(i) if i.x == 1.0 && i.y == 1.0));
    let out = r.gcs(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq: 9,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_INVALID_SEQUENCE));
    // Fence and rally: none, and uploads of them are unsupported.
    let out = r.gcs(MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        },
    ));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::MISSION_COUNT(c) if c.count == 0)));
    let out = r.gcs(count(3, MavMissionType::MAV_MISSION_TYPE_RALLY));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_UNSUPPORTED));
    let out = r.gcs(MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_ACCEPTED));
    assert!(r.v.mission().items().is_empty());
}

#[test]
fn mission_upload_refusals() {
    use MavMissionResult::*;
    let mut r = Rig::new();
    let out = r.gcs(count(5000, MavMissionType::MAV_MISSION_TYPE_MISSION));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_NO_SPACE));
    // Out of sequence: said, and the upload keeps waiting for the right item.
    let items = square();
    r.gcs(count(4, MavMissionType::MAV_MISSION_TYPE_MISSION));
    let out = r.gcs(items[2].clone());
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_INVALID_SEQUENCE));
    let out = r.gcs(items[0].clone());
    assert_eq!(requested(&out), Some(1));
    // A command ArduPilot's mission library does not store ends the upload.
    let MavMessage::MISSION_ITEM_INT(mut bad) = items[1].clone() else {
        panic!()
    };
    bad.command = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
    let out = r.gcs(MavMessage::MISSION_ITEM_INT(bad.clone()));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_UNSUPPORTED));
    // An item with no upload in progress.
    let out = r.gcs(items[1].clone());
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_ERROR));
    // Bad frame, bad altitude (what ArduPilot refuses; a negative hold it stores).
    for (edit, want) in [
        (
            (|i: &mut MISSION_ITEM_INT_DATA| i.frame = MavFrame::MAV_FRAME_BODY_FRD) as fn(&mut _),
            MAV_MISSION_UNSUPPORTED_FRAME,
        ),
        (
            |i: &mut MISSION_ITEM_INT_DATA| i.z = f32::NAN,
            MAV_MISSION_INVALID_PARAM7,
        ),
    ] {
        r.gcs(count(2, MavMissionType::MAV_MISSION_TYPE_MISSION));
        r.gcs(items[0].clone());
        let MavMessage::MISSION_ITEM_INT(mut i) = items[1].clone() else {
            panic!()
        };
        edit(&mut i);
        assert_eq!(
            mission_ack(&r.gcs(MavMessage::MISSION_ITEM_INT(i))),
            Some(want)
        );
    }
    assert!(r.v.mission().items().is_empty(), "nothing stored");
    // A stalled upload re-requests, then gives up.
    r.gcs(count(2, MavMissionType::MAV_MISSION_TYPE_MISSION));
    let mut acks = Vec::new();
    let mut rerequests = 0;
    for _ in 0..8 {
        r.now += Duration::from_millis(1100);
        r.v.tick(r.now);
        let out = r.out();
        rerequests += usize::from(requested(&out).is_some());
        acks.extend(mission_ack(&out));
    }
    assert_eq!(rerequests, 5);
    assert_eq!(acks, vec![MAV_MISSION_OPERATION_CANCELLED]);
}

#[test]
fn float_items_are_accepted() {
    let mut r = Rig::new();
    r.origin();
    let mut out = r.gcs(count(2, MavMissionType::MAV_MISSION_TYPE_MISSION));
    for seq in 0..2u16 {
        assert_eq!(requested(&out), Some(seq));
        out = r.gcs(MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
            x: 47.397_75,
            y: 8.545_594,
            z: -1.0,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            autocontinue: 1,
            ..Default::default()
        }));
    }
    assert_eq!(
        mission_ack(&out),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    let p = r.v.mission().items()[1]
        .position(r.v.origin().as_ref())
        .unwrap();
    assert!((p.z - 1.0).abs() < 1e-6 && p.x.abs() < 2.0, "{p}");
}

#[test]
fn auto_flies_the_waypoints_in_order_with_hold_times() {
    let mut r = Rig::new();
    let (ack, out) = r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 3.0, 0., 0., 0., 0., 0.]);
    assert_eq!(ack, Some(MavResult::MAV_RESULT_DENIED), "no mission");
    assert!(texts(&out).contains("no mission"));
    assert_eq!(
        upload(&mut r, &square()),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    r.guided_armed();
    let (ack, _) = r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 3.0, 0., 0., 0., 0., 0.]);
    assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED));
    let reached = |out: &[MavMessage]| {
        out.iter()
            .filter_map(|m| match m {
                MavMessage::MISSION_ITEM_REACHED(x) => Some(x.seq),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    let mut seen = Vec::new();
    assert_eq!(r.v.target().unwrap().position, Vector3::new(1.0, 0.0, 0.5));
    seen.extend(reached(&r.state([0.5, 0.0, 0.2])));
    assert!(seen.is_empty());
    seen.extend(reached(&r.state([1.0, 0.05, 0.5])));
    assert_eq!(seen, vec![1]);
    assert_eq!(r.v.target().unwrap().position, Vector3::new(1.0, 1.0, 0.5));
    // Item 2 holds 1 s (vehicle clock: 50 samples of 20 ms).
    for _ in 0..49 {
        seen.extend(reached(&r.state([1.0, 1.0, 0.5])));
    }
    assert_eq!(seen, vec![1]);
    for _ in 0..3 {
        seen.extend(reached(&r.state([1.0, 1.0, 0.5])));
    }
    assert_eq!(seen, vec![1, 2]);
    let out = r.state([0.0, 1.0, 0.5]);
    seen.extend(reached(&out));
    assert_eq!(seen, vec![1, 2, 3]);
    assert!(texts(&out).contains("Mission complete"));
    assert_eq!(r.v.mission().progress(), Progress::Complete);
    assert_eq!(
        r.v.target().unwrap().position,
        Vector3::new(0.0, 1.0, 0.5),
        "holds at the last"
    );
    // Missions survive mode changes.
    r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0., 0., 0., 0., 0.]);
    assert_eq!(r.v.mission().items().len(), 4);
}

#[test]
fn a_refused_item_pauses_the_mission_in_place() {
    let mut r = Rig::new();
    let l = MavFrame::MAV_FRAME_LOCAL_NED;
    let items = vec![
        wp(0, l, 0, 0, 0.0, 0.0),
        wp(1, l, 10_000, 0, 0.0, 0.0),
        wp(2, l, 900_000, 0, 0.0, 0.0), // 90 m: outside the gate's region
    ];
    assert_eq!(
        upload(&mut r, &items),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    r.guided_armed();
    r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 3.0, 0., 0., 0., 0., 0.]);
    let out = r.state([1.0, 0.0, 0.0]);
    assert!(
        texts(&out).contains("Mission paused at item 2"),
        "{}",
        texts(&out)
    );
    assert_eq!(r.v.mission().progress(), Progress::Paused);
    assert_eq!(r.v.target().unwrap().position, Vector3::new(1.0, 0.0, 0.0));
    assert_eq!(r.v.mode(), Mode::Auto);
    let MavMessage::MISSION_CURRENT(c) = r.v.mission_current() else {
        panic!()
    };
    assert_eq!(
        (c.seq, c.mission_state),
        (2, MissionState::MISSION_STATE_PAUSED)
    );
}

#[test]
fn qgc_legacy_goto_is_a_guided_target() {
    let mut r = Rig::new();
    r.origin();
    let goto = |r: &mut Rig| {
        r.gcs(MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
            x: (f64::from(ORIGIN.0 + ONE_M_NORTH) * 1e-7) as f32,
            y: (f64::from(ORIGIN.1) * 1e-7) as f32,
            z: -1.0,
            seq: 0,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            current: 2,
            autocontinue: 1,
            ..Default::default()
        }))
    };
    assert_eq!(
        mission_ack(&goto(&mut r)),
        Some(MavMissionResult::MAV_MISSION_ERROR)
    );
    r.guided_armed();
    assert_eq!(
        mission_ack(&goto(&mut r)),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    let t = r.v.target().unwrap();
    // f32 latitude: a few decimetres of rounding.
    assert!(
        (t.position.x - 1.0).abs() < 0.5 && (t.position.z - 1.0).abs() < 1e-6,
        "{t:?}"
    );
    assert!(r.v.mission().items().is_empty(), "not stored as a mission");
}
