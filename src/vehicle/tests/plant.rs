//! The plant side of the state machine: queued state samples answered by one command from the
//! newest, the maximum command age announced with every command, and a stall of the bridge's
//! own loop raising the delay failsafe before the next command is computed.

use super::*;

fn commands(v: &mut Vehicle) -> Vec<HIL_ACTUATOR_CONTROLS_DATA> {
    v.drain()
        .filter_map(|(d, m)| match (d, m) {
            (Dest::Plant, MavMessage::HIL_ACTUATOR_CONTROLS(c)) => Some(c),
            _ => None,
        })
        .collect()
}

fn sample(stamp: u64, x: f64) -> MavMessage {
    let mut eta = nalgebra::Vector6::zeros();
    eta[0] = x;
    contract::state_message(&StateSample {
        stamp: Stamp(stamp),
        eta,
        nu: nalgebra::Vector6::zeros(),
    })
}

#[test]
fn queued_samples_get_one_command_from_the_newest() {
    let mut r = Rig::new();
    r.out();
    let now = r.now + Duration::from_millis(100);
    for k in 1..=5u64 {
        let m = sample(r.stamp + 20_000 * k, 0.1 * k as f64);
        r.v.handle_plant(now, &MavHeader::default(), &m);
    }
    assert!(
        commands(&mut r.v).is_empty(),
        "a sample answered before the step"
    );
    r.v.step(now);
    let sent = commands(&mut r.v);
    assert_eq!(sent.len(), 1, "{sent:?}");
    assert_eq!(
        sent[0].time_usec,
        r.stamp + 100_000,
        "not the newest sample"
    );
    r.v.step(now);
    assert!(
        commands(&mut r.v).is_empty(),
        "no new sample, no new command"
    );
}

#[test]
fn every_command_announces_d2_as_its_maximum_age() {
    let mut r = Rig::new();
    r.out();
    r.stamp += 20_000;
    r.now += Duration::from_millis(20);
    r.v.handle_plant(r.now, &MavHeader::default(), &sample(r.stamp, 0.0));
    r.v.step(r.now);
    let model = r.v.params().model().unwrap();
    let cmd = contract::parse_command(&commands(&mut r.v)[0], &model);
    let d2_us = (r.v.params().delay.d2 * 1e6).round() as u64;
    assert_eq!(cmd.max_age_us, Some(d2_us));
}

#[test]
fn a_stall_of_the_bridge_raises_the_failsafe_before_the_next_command() {
    let mut r = Rig::new();
    r.guided_armed();
    r.state([0.0, 0.0, 0.0]);
    assert!(!r.v.in_failsafe());
    // The bridge does not run for 2 s; then the queued samples arrive together.
    r.now += Duration::from_secs(2);
    r.stamp += 2_000_000;
    r.v.handle_plant(r.now, &MavHeader::default(), &sample(r.stamp, 0.3));
    r.v.step(r.now);
    assert!(r.v.in_failsafe(), "no failsafe after a 2 s stall");
    assert!(texts(&r.out()).contains("bridge stalled"));
    assert_eq!(
        r.v.mode(),
        Mode::PosHold,
        "the delay action (hold) ran first"
    );
    let held = r.v.target().unwrap().position;
    assert!((held.x - 0.3).abs() < 1e-6, "holds where it is: {held:?}");
}
