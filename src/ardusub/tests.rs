//! Tests of the ArduSub adapter's translation, message by message.

use super::*;
use crate::params::Params;
use nalgebra::DVector;

fn params() -> Params {
    Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap()
}

fn adapter() -> ArduSubPlant {
    let p = params();
    ArduSubPlant::new(
        AdapterSetup {
            gcs_sysid: 255,
            control_hz: 50.0,
            gains: JoystickGains::default(),
            mu: (p.delay.mu1, p.delay.mu2),
        },
        p.model().unwrap(),
    )
}

fn on_vehicle(a: &mut ArduSubPlant, t_ms: u64, m: MavMessage) -> Vec<MavMessage> {
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    a.on_vehicle(Duration::from_millis(t_ms), &h, &m)
}

fn heartbeat(armed: bool, custom_mode: u32) -> MavMessage {
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype: MavType::MAV_TYPE_SUBMARINE,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: base,
        ..Default::default()
    })
}

fn command(origin_us: u64, thrusts: &[f64], armed: bool) -> MavMessage {
    let model = params().model().unwrap();
    contract::command_message(
        &contract::WireCommand {
            origin: Stamp(origin_us),
            thrusts: DVector::from_column_slice(thrusts),
            armed,
            max_age_us: Some(200_000),
        },
        &model,
    )
}

fn pilot(out: &[MavMessage]) -> MANUAL_CONTROL_DATA {
    out.iter()
        .find_map(|m| match m {
            MavMessage::MANUAL_CONTROL(c) => Some(c.clone()),
            _ => None,
        })
        .expect("a MANUAL_CONTROL")
}

fn commands(out: &[MavMessage]) -> Vec<(MavCmd, f32, f32)> {
    out.iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_LONG(c) => Some((c.command, c.param1, c.param2)),
            _ => None,
        })
        .collect()
}

fn ack_streams(a: &mut ArduSubPlant) {
    for _ in 0..3 {
        on_vehicle(
            a,
            0,
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                result: MavResult::MAV_RESULT_ACCEPTED,
                ..Default::default()
            }),
        );
    }
}

fn attitude(t_ms: u32) -> MavMessage {
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: t_ms,
        ..Default::default()
    })
}

fn position(t_ms: u32) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: t_ms,
        z: 1.0,
        ..Default::default()
    })
}

#[test]
fn streams_are_asked_at_the_control_rate_until_acknowledged() {
    let mut a = adapter();
    let out = a.tick(Duration::ZERO);
    assert!(matches!(out[0], MavMessage::HEARTBEAT(ref h) if h.mavtype == MavType::MAV_TYPE_GCS));
    let asked = commands(&out);
    assert_eq!(
        asked,
        STREAMS
            .iter()
            .map(|&id| (MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id as f32, 20_000.0))
            .collect::<Vec<_>>()
    );
    assert!(commands(&a.tick(Duration::from_millis(500))).is_empty());
    assert_eq!(
        commands(&a.tick(Duration::from_millis(1000))).len(),
        3,
        "asked again"
    );
    for _ in 0..3 {
        on_vehicle(
            &mut a,
            1100,
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                result: MavResult::MAV_RESULT_ACCEPTED,
                ..Default::default()
            }),
        );
    }
    assert!(commands(&a.tick(Duration::from_millis(3000))).is_empty());
}

#[test]
fn arming_sets_manual_then_arms_and_input_flows_once_ardusub_is_armed() {
    let mut a = adapter();
    on_vehicle(&mut a, 0, heartbeat(false, mode::STABILIZE));
    on_vehicle(&mut a, 0, position(0));
    on_vehicle(&mut a, 0, attitude(0));
    // Disarmed: neutral sticks, no command.
    let out = a.on_bridge(Duration::ZERO, &command(0, &[5.0; 6], false));
    let c = pilot(&out);
    assert_eq!((c.x, c.y, c.z, c.r, c.target), (0, 0, 500, 0, 1));
    assert!(commands(&out).is_empty());
    // Armed by the bridge: MANUAL and arm asked for, sticks neutral until ArduSub is armed.
    let surge = [-3.0, -3.0, 3.0, 3.0, 0.0, 0.0];
    let out = a.on_bridge(Duration::from_millis(20), &command(20_000, &surge, true));
    assert_eq!(
        commands(&out),
        vec![
            (MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 19.0),
            (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)
        ]
    );
    assert_eq!(pilot(&out).x, 0);
    on_vehicle(&mut a, 40, heartbeat(true, mode::MANUAL));
    let out = a.on_bridge(Duration::from_millis(40), &command(40_000, &surge, true));
    assert!(commands(&out).is_empty());
    // The thrusts' wrench, through the inverse chain.
    let model = params().model().unwrap();
    let want = BodyForce::of_wrench(&model.wrench(&DVector::from_column_slice(&surge)));
    assert!(want.x > 5.0);
    assert_eq!(
        pilot(&out).x,
        Chain::bluerov2(model).pilot_for(&want).input.x
    );
    assert!(pilot(&out).x > 0);
    // ArduSub disarming by itself disarms the bridge.
    a.take_events();
    on_vehicle(&mut a, 60, heartbeat(false, mode::MANUAL));
    assert!(a.take_events().contains(&PlantEvent::VehicleDisarmed));
}

#[test]
fn without_position_x_and_y_stay_neutral_and_the_bridge_is_told() {
    let mut a = adapter();
    on_vehicle(&mut a, 0, heartbeat(true, mode::MANUAL));
    on_vehicle(
        &mut a,
        0,
        MavMessage::SCALED_PRESSURE2(SCALED_PRESSURE2_DATA {
            time_boot_ms: 0,
            press_abs: 1013.25 + 49.0,
            ..Default::default()
        }),
    );
    let out = on_vehicle(&mut a, 0, attitude(0));
    assert!(matches!(out[..], [MavMessage::ODOMETRY(ref o)] if (o.z - 0.4997).abs() < 1e-3));
    let events = a.take_events();
    assert!(
        events.contains(&PlantEvent::HorizontalObserved(false)),
        "{events:?}"
    );
    // Surge and heave asked: heave flown, surge not.
    let thrusts = [-3.0, -3.0, 3.0, 3.0, 4.0, 4.0];
    a.on_bridge(Duration::ZERO, &command(0, &thrusts, true));
    let out = a.on_bridge(Duration::from_millis(20), &command(0, &thrusts, true));
    let c = pilot(&out);
    assert_eq!((c.x, c.y), (0, 0));
    assert!(c.z < 500, "down: {}", c.z);
}

#[test]
fn each_command_gets_an_echo_from_the_timesync_round_trip() {
    let mut a = adapter();
    on_vehicle(&mut a, 0, position(1000));
    on_vehicle(&mut a, 0, attitude(1000));
    // The command from the 1.000 s sample goes with a TIMESYNC request...
    let out = a.on_bridge(
        Duration::from_millis(5),
        &command(1_000_000, &[0.0; 6], false),
    );
    let ts1 = out
        .iter()
        .find_map(|m| match m {
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => Some(t.ts1),
            _ => None,
        })
        .expect("a TIMESYNC request");
    // The request goes first: its arrival is no later than the pilot input's.
    let order: Vec<bool> = out
        .iter()
        .filter_map(|m| match m {
            MavMessage::TIMESYNC(_) => Some(true),
            MavMessage::MANUAL_CONTROL(_) => Some(false),
            _ => None,
        })
        .collect();
    assert_eq!(order, vec![true, false]);
    // ... which reached ArduSub at 1.090 s.
    on_vehicle(
        &mut a,
        95,
        MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 1_090_000_000,
            ts1,
            ..Default::default()
        }),
    );
    on_vehicle(&mut a, 100, position(1100));
    on_vehicle(&mut a, 100, attitude(1100));
    // No echo while ArduSub still streams at its default rate (streams not acknowledged).
    a.on_bridge(
        Duration::from_millis(105),
        &command(1_100_000, &[0.0; 6], false),
    );
    let out = on_vehicle(&mut a, 110, attitude(1110));
    assert!(matches!(out[..], [MavMessage::ODOMETRY(_)]), "{out:?}");
    ack_streams(&mut a);
    a.on_bridge(
        Duration::from_millis(105),
        &command(1_100_000, &[0.0; 6], false),
    );
    let out = on_vehicle(&mut a, 120, attitude(1120));
    let MavMessage::TIMESYNC(echo) = &out[0] else {
        panic!("{out:?}")
    };
    let echo = contract::parse_echo(echo).unwrap();
    assert_eq!(echo.origin, Stamp(1_100_000));
    // 90 ms measured, plus 0.1 / 0.9 x max(0.1 s, 0.09 + 2 x 0.02 s) + 3.5 ms.
    let want = 0.09 + 0.13 / 9.0 + 0.0035;
    assert!((echo.delay() - want).abs() < 1e-6, "{}", echo.delay());
    assert!(matches!(out[1], MavMessage::ODOMETRY(_)));
}

#[test]
fn other_systems_are_not_the_vehicle() {
    let mut a = adapter();
    let h = MavHeader {
        system_id: 2,
        component_id: 1,
        sequence: 0,
    };
    a.on_vehicle(Duration::ZERO, &h, &position(0));
    assert!(a.on_vehicle(Duration::ZERO, &h, &attitude(0)).is_empty());
}
