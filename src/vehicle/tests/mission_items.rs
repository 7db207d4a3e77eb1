//! The mission items AUTO flies as ArduSub does (DO_CHANGE_SPEED legs, loiters, delays, jumps,
//! RTL, set-home, partial writes, set-current, stored-but-skipped commands); the upload and
//! download protocol itself is in `mission.rs`.

use super::mission::*;
use super::*;

/// One MISSION_ITEM_INT of any command (QGC's encoding: DO items in MAV_FRAME_MISSION).
fn cmd(
    seq: u16,
    command: MavCmd,
    frame: MavFrame,
    params: [f32; 4],
    xyz: (i32, i32, f32),
) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        x: xyz.0,
        y: xyz.1,
        z: xyz.2,
        seq,
        command,
        target_system: 1,
        target_component: 1,
        frame,
        autocontinue: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        ..Default::default()
    })
}

fn reached(out: &[MavMessage]) -> Vec<u16> {
    out.iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_ITEM_REACHED(x) => Some(x.seq),
            _ => None,
        })
        .collect()
}

fn auto(r: &mut Rig) -> Vec<MavMessage> {
    let (ack, out) = r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 3.0, 0., 0., 0., 0., 0.]);
    assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED), "{}", texts(&out));
    out
}

/// Issue 14: one DO_CHANGE_SPEED item (QGC's speed setting) made the whole upload fail with
/// MAV_MISSION_UNSUPPORTED. Now it is stored, downloaded as sent, and the legs after it move
/// their setpoint at that speed, each step through the acceptance point.
#[test]
fn a_qgc_plan_with_do_change_speed_uploads_downloads_and_flies_at_that_speed() {
    use MavCmd::*;
    let mut r = Rig::new();
    let l = MavFrame::MAV_FRAME_LOCAL_NED;
    let m = MavFrame::MAV_FRAME_MISSION;
    let items = vec![
        wp(0, l, 0, 0, 0.0, 0.0),
        cmd(
            1,
            MAV_CMD_DO_CHANGE_SPEED,
            m,
            [1.0, 0.5, -1.0, 0.0],
            (0, 0, 0.0),
        ),
        wp(2, l, 20_000, 0, 0.0, 0.0),
    ];
    assert_eq!(
        upload(&mut r, &items),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    let out = r.gcs(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq: 1,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    assert!(
        matches!(&out[0], MavMessage::MISSION_ITEM_INT(i)
            if i.command == MAV_CMD_DO_CHANGE_SPEED && i.param2 == 0.5 && i.frame == m),
        "{out:?}"
    );
    r.guided_armed();
    let mut seen = reached(&auto(&mut r));
    assert_eq!(r.v.mission().speed(), Some(0.5));
    // The setpoint moves 0.5 m/s * 20 ms = 1 cm per sample toward x = 2 m.
    let mut xs = Vec::new();
    for _ in 0..300 {
        let here = r.v.target().unwrap().position;
        seen.extend(reached(&r.state([here.x, here.y, here.z])));
        xs.push(r.v.target().unwrap().position.x);
    }
    let steps: Vec<f64> = xs
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    assert!(
        steps.iter().all(|d| (d - 0.01).abs() < 1e-9 || *d < 0.01),
        "steps of 1 cm: {steps:?}"
    );
    assert!(steps.len() >= 150, "{} steps", steps.len());
    assert_eq!(r.v.target().unwrap().position, Vector3::new(2.0, 0.0, 0.0));
    assert_eq!(seen, vec![1, 2]);
    assert_eq!(r.v.mission().progress(), Progress::Complete);
}

#[test]
fn a_leg_step_the_gate_refuses_pauses_the_mission_where_it_got_to() {
    use MavCmd::*;
    let mut r = Rig::new();
    let l = MavFrame::MAV_FRAME_LOCAL_NED;
    let items = vec![
        wp(0, l, 0, 0, 0.0, 0.0),
        cmd(
            1,
            MAV_CMD_DO_CHANGE_SPEED,
            MavFrame::MAV_FRAME_MISSION,
            [1.0, 2.0, -1.0, 0.0],
            (0, 0, 0.0),
        ),
        wp(2, l, 200_000, 0, 0.0, 0.0), // 20 m: the test gate takes errors under 5 m
    ];
    assert_eq!(
        upload(&mut r, &items),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    r.guided_armed();
    auto(&mut r);
    let mut all = String::new();
    for _ in 0..200 {
        all += &texts(&r.state([0.0, 0.0, 0.0])); // the vehicle does not follow
    }
    assert!(all.contains("Mission paused at item 2"), "{all}");
    assert_eq!(r.v.mission().progress(), Progress::Paused);
    let x = r.v.target().unwrap().position.x;
    assert!(x > 4.0 && x < 5.0, "held at the last accepted step: {x}");
}

#[test]
fn loiter_delay_jump_rtl_and_set_home_fly_as_ardusub_runs_them() {
    use MavCmd::*;
    let mut r = Rig::new();
    let l = MavFrame::MAV_FRAME_LOCAL_NED;
    let m = MavFrame::MAV_FRAME_MISSION;
    let items = vec![
        wp(0, l, 0, 0, 0.0, 0.0),
        wp(1, l, 10_000, 0, 0.5, 0.6),
        cmd(
            2,
            MAV_CMD_NAV_LOITER_TIME,
            l,
            [0.5, 0.0, 0.0, 0.0],
            (10_000, 10_000, 0.5),
        ),
        cmd(
            3,
            MAV_CMD_CONDITION_DELAY,
            m,
            [0.4, 0.0, 0.0, 0.0],
            (0, 0, 0.0),
        ),
        cmd(4, MAV_CMD_DO_JUMP, m, [1.0, 1.0, 0.0, 0.0], (0, 0, 0.0)),
        cmd(
            5,
            MAV_CMD_DO_SET_SERVO,
            m,
            [9.0, 1500.0, 0.0, 0.0],
            (0, 0, 0.0),
        ),
        cmd(
            6,
            MAV_CMD_NAV_SPLINE_WAYPOINT,
            l,
            [0.5, 0.0, 0.0, 0.0],
            (0, 10_000, 0.5),
        ),
        cmd(7, MAV_CMD_DO_SET_HOME, l, [0.0; 4], (0, 20_000, 0.5)),
        cmd(
            8,
            MAV_CMD_NAV_DELAY,
            m,
            [0.2, -1.0, -1.0, -1.0],
            (0, 0, 0.0),
        ),
        cmd(9, MAV_CMD_NAV_RETURN_TO_LAUNCH, m, [0.0; 4], (0, 0, 0.0)),
        cmd(
            10,
            MAV_CMD_NAV_LOITER_UNLIM,
            l,
            [0.0, 0.0, 0.0, 90.0],
            (0, 0, 0.3),
        ),
    ];
    assert_eq!(
        upload(&mut r, &items),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    r.guided_armed();
    let out = auto(&mut r);
    let mut seen = reached(&out);
    let mut said = texts(&out);
    let mut goals = Vec::new();
    for _ in 0..400 {
        let here = r.v.target().unwrap().position;
        if goals.last() != Some(&here) {
            goals.push(here);
        }
        let out = r.state([here.x, here.y, here.z]);
        said += &texts(&out);
        seen.extend(reached(&out));
    }
    // As AP_Mission runs it: item 1 (held 0.6 s), the loiter; then the jump back to 1 (once;
    // a jump is never an item reached) is flown at once with the CONDITION_DELAY (0.4 s)
    // beside it, and when the delay is over the do items after it run while 1 is held: the
    // jump, spent, passes to the servo (skipped). Again 1 and the loiter; the spline (a
    // waypoint held 0.5 s) with the delay beside it, the servo after it; home moved as the
    // NAV_DELAY starts, RTL to the new home, then the unlimited loiter holds.
    assert_eq!(seen, vec![1, 2, 3, 5, 1, 2, 3, 5, 6, 7, 8, 9], "{said}");
    assert!(said.contains("Skipping invalid cmd #183"), "{said}");
    let v = |x: f64, y: f64, z: f64| Vector3::new(x, y, z);
    assert_eq!(
        goals,
        vec![
            v(1.0, 0.0, 0.5),
            v(1.0, 1.0, 0.5),
            v(1.0, 0.0, 0.5),
            v(1.0, 1.0, 0.5),
            v(0.0, 1.0, 0.5),
            v(0.0, 2.0, 0.5),
            v(0.0, 0.0, f64::from(0.3f32)),
        ]
    );
    let t = r.v.target().unwrap();
    assert!((t.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    assert_eq!(r.v.mission().current(), 10);
    assert!(matches!(r.v.mission().progress(), Progress::Flying { .. }));
}

/// One sample of a vehicle that follows its target at 0.25 m/s (5 mm a sample), and what
/// the bridge said.
fn follow(r: &mut Rig, here: &mut Vector3<f64>) -> Vec<MavMessage> {
    let to = r.v.target().unwrap().position;
    let d = to - *here;
    *here += if d.norm() > 0.005 {
        d * (0.005 / d.norm())
    } else {
        d
    };
    r.state([here.x, here.y, here.z])
}

/// In AUTO on the plan WAYPOINT A (x 1 m), CONDITION_DELAY 5 s, DO_CHANGE_SPEED 0.1 m/s,
/// WAYPOINT B (x `b_x` m), the vehicle at the origin.
fn auto_on_a_delay_plan(b_x: f64) -> Rig {
    use MavCmd::*;
    let mut r = Rig::new();
    let (l, m) = (MavFrame::MAV_FRAME_LOCAL_NED, MavFrame::MAV_FRAME_MISSION);
    let items = vec![
        wp(0, l, 0, 0, 0.0, 0.0),
        wp(1, l, 10_000, 0, 0.0, 0.0),
        cmd(
            2,
            MAV_CMD_CONDITION_DELAY,
            m,
            [5.0, 0.0, 0.0, 0.0],
            (0, 0, 0.0),
        ),
        cmd(
            3,
            MAV_CMD_DO_CHANGE_SPEED,
            m,
            [1.0, 0.1, -1.0, 0.0],
            (0, 0, 0.0),
        ),
        wp(4, l, (b_x * 1e4) as i32, 0, 0.0, 0.0),
    ];
    assert_eq!(
        upload(&mut r, &items),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    r.guided_armed();
    auto(&mut r);
    r
}

/// A plan WAYPOINT A, CONDITION_DELAY 5 s, DO_CHANGE_SPEED, WAYPOINT B, as AP_Mission runs it:
/// when A is reached, B starts at once with the delay beside it, and the speed changes 5 s
/// later, on the way to B. Before, the condition blocked like a NAV_DELAY: the vehicle waited
/// 5 s at A, and B started only after the speed change.
#[test]
fn a_condition_delay_runs_beside_the_next_waypoint_and_delays_only_the_do_items() {
    let mut r = auto_on_a_delay_plan(4.0);
    let mut here = Vector3::zeros();
    let (mut a_reached, mut b_started, mut speed_changed) = (None, None, None);
    let mut seen = Vec::new();
    let mut xs = Vec::new();
    for i in 0..1000 {
        let out = follow(&mut r, &mut here);
        if reached(&out).contains(&1) {
            a_reached = Some(i);
        }
        if r.v.target().unwrap().position.x > 1.5 && b_started.is_none() {
            b_started = Some(i);
        }
        if texts(&out).contains("Mission speed 0.10") {
            speed_changed = Some(i);
            assert!(here.x < 3.0, "still on the way to B: {here}");
        }
        seen.extend(reached(&out));
        xs.push(r.v.target().unwrap().position.x);
    }
    let (a, b, v) = (
        a_reached.unwrap(),
        b_started.unwrap(),
        speed_changed.unwrap(),
    );
    assert_eq!(b, a, "B starts when A is reached");
    assert!(
        (v - a) as f64 * 0.02 >= 5.0 && (v - a) as f64 * 0.02 <= 5.05,
        "the speed changes 5 s after B started: {} s",
        (v - a) as f64 * 0.02
    );
    assert_eq!(r.v.mission().speed(), Some(f64::from(0.1f32)));
    // From the speed change on, the setpoint moves 0.1 m/s * 20 ms = 2 mm a sample along the
    // leg, from where the vehicle was.
    let after = &xs[v + 1..];
    assert!(
        after.windows(2).all(|w| w[1] - w[0] <= 0.002 + 1e-9),
        "{:?}",
        &after[..10]
    );
    assert_eq!(seen, vec![1, 2, 3], "B is not reached yet");
    assert_eq!(r.v.mission().current(), 4);
}

/// When the navigation item is done before the condition, the do items after it are dropped
/// (AP_Mission::advance_current_nav_cmd stops the running do command).
#[test]
fn do_items_still_waiting_on_a_condition_are_dropped_when_the_waypoint_is_reached() {
    let mut r = auto_on_a_delay_plan(2.0);
    let mut here = Vector3::zeros();
    let mut seen = Vec::new();
    for _ in 0..600 {
        seen.extend(reached(&follow(&mut r, &mut here)));
    }
    assert_eq!(seen, vec![1, 4], "the delay and the speed never ran");
    assert_eq!(r.v.mission().speed(), None);
    assert_eq!(r.v.mission().progress(), Progress::Complete);
    assert_eq!(r.v.mission().side(), Side::Done);
}

#[test]
fn a_partial_write_replaces_its_range_and_a_bad_range_is_answered() {
    use MavMissionResult::*;
    let mut r = Rig::new();
    assert_eq!(upload(&mut r, &square()), Some(MAV_MISSION_ACCEPTED));
    let partial = |r: &mut Rig, start: i16, end: i16| {
        r.gcs(MavMessage::MISSION_WRITE_PARTIAL_LIST(
            MISSION_WRITE_PARTIAL_LIST_DATA {
                start_index: start,
                end_index: end,
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            },
        ))
    };
    let out = partial(&mut r, 2, 1);
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_ERROR));
    assert!(texts(&out).contains("Flight plan update rejected"));
    let out = partial(&mut r, 2, 3);
    assert_eq!(requested(&out), Some(2));
    let l = MavFrame::MAV_FRAME_LOCAL_NED;
    let out = r.gcs(wp(2, l, 30_000, 0, 1.0, 0.0));
    assert_eq!(requested(&out), Some(3));
    let out = r.gcs(wp(3, l, 40_000, 0, 1.0, 0.0));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_ACCEPTED));
    let xs: Vec<i32> = r.v.mission().items().iter().map(|i| i.x).collect();
    assert_eq!(xs, vec![0, 10_000, 30_000, 40_000]);
    // end = the count appends one.
    partial(&mut r, 4, 4);
    let out = r.gcs(wp(4, l, 50_000, 0, 1.0, 0.0));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_ACCEPTED));
    assert_eq!(r.v.mission().items().len(), 5);
}

#[test]
fn set_current_moves_the_mission_and_an_unknown_item_is_refused() {
    let mut r = Rig::new();
    assert_eq!(
        upload(&mut r, &square()),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    r.guided_armed();
    auto(&mut r);
    assert_eq!(r.v.target().unwrap().position, Vector3::new(1.0, 0.0, 0.5));
    let out = r.gcs(MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
        seq: 3,
        target_system: 1,
        target_component: 1,
    }));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::MISSION_CURRENT(c) if c.seq == 3)));
    assert_eq!(r.v.target().unwrap().position, Vector3::new(0.0, 1.0, 0.5));
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
        [2.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(r.v.target().unwrap().position, Vector3::new(1.0, 1.0, 0.5));
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
        [9.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MavResult::MAV_RESULT_DENIED));
}

#[test]
fn a_command_arducopter_stores_but_ardusub_cannot_fly_is_stored_and_named_refusals_say_the_item() {
    let mut r = Rig::new();
    let l = MavFrame::MAV_FRAME_LOCAL_NED;
    let items = vec![
        wp(0, l, 0, 0, 0.0, 0.0),
        cmd(1, MavCmd::MAV_CMD_NAV_LAND, l, [0.0; 4], (0, 0, 0.0)),
    ];
    assert_eq!(
        upload(&mut r, &items),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    r.gcs(count(2, MavMissionType::MAV_MISSION_TYPE_MISSION));
    r.gcs(items[0].clone());
    let out = r.gcs(cmd(
        1,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        l,
        [0.0; 4],
        (0, 0, 0.0),
    ));
    assert_eq!(
        mission_ack(&out),
        Some(MavMissionResult::MAV_MISSION_UNSUPPORTED)
    );
    assert!(
        flat_texts(&out).contains("Mission item 1 (MAV_CMD_COMPONENT_ARM_DISARM) refused"),
        "{}",
        texts(&out)
    );
}
