//! Failsafes in in-process lockstep (issue 6): the ground station's heartbeat lost and back,
//! the plant link lost and back, and the vehicle side's own command timeout.

use rovbridge_testkit as common;

use common::lockstep::Loop;
use common::*;
use mavlink::dialects::common::*;
use mavlink::MavHeader;
use rovbridge::params::{FailsafeAction, Params};
use std::time::Duration;

fn heartbeat(l: &mut Loop, sysid: u32, mavtype: MavType) {
    let h = MavHeader {
        system_id: sysid,
        component_id: 190,
        sequence: 0,
    };
    let m = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    });
    let now = Duration::from_nanos(l.sim.now());
    l.bridge.handle_gcs(now, &h, &m);
}

fn target(x: f64) -> rovbridge::control::Target {
    rovbridge::control::Target {
        position: nalgebra::Vector3::new(x, 0.0, 0.5),
        yaw: 0.0,
    }
}

#[test]
fn gcs_heartbeat_lost_disarms_and_clears_when_it_returns() {
    let mut p = Params::load(default_params()).unwrap();
    p.failsafe.gcs_action = FailsafeAction::Disarm;
    p.failsafe.gcs_timeout = 2.0;
    let mut l = Loop::new(&p);
    heartbeat(&mut l, 255, MavType::MAV_TYPE_GCS);
    l.arm_guided();
    l.bridge.propose_target(target(1.0), "test").unwrap();
    // Heartbeats every second keep it quiet.
    for _ in 0..4 {
        let t = l.now() + 1.0;
        l.run_until(t, |_| false);
        heartbeat(&mut l, 255, MavType::MAV_TYPE_GCS);
    }
    assert!(l.bridge.is_armed() && !l.bridge.in_failsafe());
    // Silence for longer than FS_GCS_TIMEOUT.
    let t = l.now() + 2.5;
    l.run_until(t, |_| false);
    assert!(l.bridge.in_failsafe(), "GCS loss not detected");
    assert!(!l.bridge.is_armed(), "FS_GCS_ENABLE = 2 disarms");
    assert!(
        l.texts
            .iter()
            .any(|t| t.contains("GCS") && t.contains("lost")),
        "{:?}",
        l.texts
    );
    heartbeat(&mut l, 255, MavType::MAV_TYPE_GCS);
    let t = l.now() + 0.1;
    l.run_until(t, |_| false);
    assert!(!l.bridge.in_failsafe(), "failsafe did not clear");
    assert!(
        l.texts.iter().any(|t| t.contains("cleared")),
        "{:?}",
        l.texts
    );
}

#[test]
fn gcs_failsafe_is_off_until_a_gcs_was_seen() {
    let mut l = Loop::new(&Params::load(default_params()).unwrap());
    l.arm_guided();
    let t = l.now() + 10.0;
    l.run_until(t, |_| false);
    assert!(!l.bridge.in_failsafe());
    assert!(l.bridge.is_armed());
}

#[test]
fn plant_link_lost_refuses_targets_and_the_vehicle_zeroes_thrust() {
    let mut l = Loop::new(&Params::load(default_params()).unwrap());
    l.arm_guided();
    l.bridge.propose_target(target(1.0), "test").unwrap();
    let t = l.now() + 2.0;
    l.run_until(t, |_| false);
    // The vehicle goes silent: only the bridge's clock moves.
    let silent_from = l.sim.now();
    for k in 1..=20 {
        l.bridge
            .tick(Duration::from_nanos(silent_from) + Duration::from_millis(100 * k));
    }
    assert!(l.bridge.in_failsafe(), "plant link loss not detected");
    let refusal = l
        .bridge
        .propose_target(target(2.0), "test")
        .unwrap_err()
        .to_string();
    assert!(refusal.contains("plant link lost"), "{refusal}");
    l.bridge.drain().for_each(drop);
    // Samples again: the failsafes clear (the delay one after `delay_clear` inside its bounds,
    // counted on the bridge's clock, which ran 2 s ahead during the silence) and targets are
    // taken again.
    let t = l.now() + 5.0;
    l.run_until(t, |_| false);
    assert!(!l.bridge.in_failsafe(), "plant link failsafe did not clear");
    l.bridge.propose_target(target(2.0), "test").unwrap();
    // Meanwhile the vehicle, hearing no commands, zeroes its thrust after its own timeout.
    let mut sim_alone =
        rov_sitl::sim::VehicleSim::new(&Params::load(default_params()).unwrap()).unwrap();
    sim_alone.advance_to(1_000_000_000);
    assert!(
        sim_alone
            .drain_log()
            .iter()
            .any(|e| matches!(e, rov_sitl::sim::LogEvent::Timeout { .. })),
        "vehicle-side command timeout did not fire"
    );
}

#[test]
fn a_restarted_vehicle_is_taken_back_without_stale_commands() {
    let p = Params::load(default_params()).unwrap();
    let mut l = Loop::new(&p);
    l.arm_guided();
    l.bridge.propose_target(target(1.0), "test").unwrap();
    let t = l.now() + 3.0;
    l.run_until(t, |_| false);
    // The vehicle process dies: silence on the bridge's clock, targets refused.
    let died = Duration::from_nanos(l.sim.now());
    for k in 1..=15 {
        l.bridge.tick(died + Duration::from_millis(100 * k));
    }
    assert!(l.bridge.propose_target(target(2.0), "test").is_err());
    // A new vehicle process: its clock starts again at 0 (only 3 s back, well under 5 s).
    let old = std::mem::replace(&mut l.sim, rov_sitl::sim::VehicleSim::new(&p).unwrap());
    drop(old);
    l.log.clear();
    // Run the new vehicle on the bridge's clock, which is ahead of the new vehicle's.
    let model = p.model().unwrap();
    let mut resumed = false;
    for _ in 0..400 {
        let next = l.sim.next_event();
        let datagrams = l.sim.advance_to(next);
        let now = died + Duration::from_millis(1500) + Duration::from_nanos(l.sim.now());
        for d in datagrams {
            for f in rovbridge::link::FrameDecoder::default().decode_all(&d.bytes) {
                l.bridge
                    .handle_plant(now, &f.inbound.header, &f.inbound.message);
            }
        }
        l.bridge.step(now);
        l.bridge.tick(now);
        let plant_msgs: Vec<_> = l
            .bridge
            .drain()
            .filter(|(d, _)| *d == rovbridge::vehicle::Dest::Plant)
            .collect();
        for (_, m) in plant_msgs {
            if let MavMessage::HIL_ACTUATOR_CONTROLS(c) = m {
                // Every command answers a sample of the new vehicle, never one of the old.
                assert!(c.time_usec <= l.sim.now() / 1000, "stale command replayed");
                resumed = true;
                l.sim
                    .on_command(rovbridge::contract::parse_command(&c, &model));
            }
        }
    }
    assert!(
        resumed,
        "the bridge never resumed commanding the new vehicle"
    );
    // Fresh state from the new vehicle: targets are decided again.
    l.bridge
        .propose_target(target(2.0), "test")
        .expect("target accepted after the vehicle came back");
}

#[test]
fn another_systems_heartbeat_does_not_keep_the_gcs_failsafe_quiet() {
    let mut p = Params::load(default_params()).unwrap();
    p.failsafe.gcs_timeout = 2.0;
    let mut l = Loop::new(&p);
    heartbeat(&mut l, 255, MavType::MAV_TYPE_GCS);
    l.arm_guided();
    // The ground station (255) goes quiet; a companion (sysid 2, GCS-typed) keeps beating.
    for _ in 0..4 {
        let t = l.now() + 1.0;
        l.run_until(t, |_| false);
        heartbeat(&mut l, 2, MavType::MAV_TYPE_GCS);
        heartbeat(&mut l, 3, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
    }
    assert!(
        l.bridge.in_failsafe(),
        "a companion's heartbeat kept the GCS failsafe quiet"
    );
    assert!(!l.bridge.is_armed());
}

#[test]
fn with_sysid_enforce_the_allowed_gcs_heartbeat_counts_not_the_first_seen() {
    let mut p = Params::load(default_params()).unwrap();
    p.failsafe.gcs_timeout = 2.0;
    p.security.my_gcs = 42;
    p.security.enforce = true;
    // A station outside the allow-list is seen first; the allowed one (42) keeps beating.
    let mut l = Loop::new(&p);
    heartbeat(&mut l, 255, MavType::MAV_TYPE_GCS);
    heartbeat(&mut l, 42, MavType::MAV_TYPE_GCS);
    l.arm_guided();
    for _ in 0..4 {
        let t = l.now() + 1.0;
        l.run_until(t, |_| false);
        heartbeat(&mut l, 42, MavType::MAV_TYPE_GCS);
    }
    assert!(
        l.bridge.is_armed() && !l.bridge.in_failsafe(),
        "{:?}",
        l.texts
    );
    // Now only 255 beats: it is not the allowed station, the failsafe fires.
    for _ in 0..3 {
        let t = l.now() + 1.0;
        l.run_until(t, |_| false);
        heartbeat(&mut l, 255, MavType::MAV_TYPE_GCS);
    }
    assert!(l.bridge.in_failsafe(), "{:?}", l.texts);
    assert!(
        l.texts.iter().any(|t| t.contains("GCS 42 heartbeat lost")),
        "{:?}",
        l.texts
    );
    assert!(!l.bridge.is_armed());
}

#[test]
fn enforcing_forgets_a_station_no_longer_allowed_until_the_allowed_one_beats() {
    let mut p = Params::load(default_params()).unwrap();
    p.failsafe.gcs_timeout = 2.0;
    let mut l = Loop::new(&p);
    // 255 is seen first, then SYSID_MYGCS = 42 and SYSID_ENFORCE = 1 (42 has not beaten yet).
    heartbeat(&mut l, 255, MavType::MAV_TYPE_GCS);
    l.arm_guided();
    let mut q = p.clone();
    q.security.my_gcs = 42;
    q.security.enforce = true;
    set_params(&mut l, &q);
    let t = l.now() + 5.0;
    l.run_until(t, |_| false);
    assert!(
        !l.bridge.in_failsafe() && l.bridge.is_armed(),
        "the silent, no longer allowed 255 fired the failsafe: {:?}",
        l.texts
    );
    // Once 42 was heard, its silence is a failsafe.
    heartbeat(&mut l, 42, MavType::MAV_TYPE_GCS);
    let t = l.now() + 2.5;
    l.run_until(t, |_| false);
    assert!(l.bridge.in_failsafe(), "{:?}", l.texts);
}

/// Sets every SYSID_* value of `q` by PARAM_SET from system 255, as a ground station does.
fn set_params(l: &mut Loop, q: &Params) {
    let h = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    for (name, value) in [
        ("SYSID_MYGCS", f32::from(q.security.my_gcs)),
        ("SYSID_ENFORCE", f32::from(u8::from(q.security.enforce))),
    ] {
        let m = MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        let now = Duration::from_nanos(l.sim.now());
        l.bridge.handle_gcs(now, &h, &m);
    }
    assert_eq!(l.bridge.params().security, q.security);
}
