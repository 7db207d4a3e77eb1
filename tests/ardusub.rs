//! Flying a stock ArduSub vehicle (issue 15): the ArduSub adapter against rov-sitl's ArduSub
//! emulation, in process on a simulated clock: closed loop under delay profiles, no position
//! source, both sides' failsafes. The real processes over loopback are in
//! tests/ardusub_processes.rs (kept apart: these tests load both cores, and the demo runs in
//! real time).

use rovbridge_testkit as common;

use common::ardusub_loop::ArduSubLoop;
use common::default_params;
use rov_sitl::sim::LogEvent;
use rovbridge::control::Target;
use rovbridge::params::{DelaySpec, Params};

fn params_with(delay: &str) -> Params {
    params_from(&default_params(), delay)
}

/// params/bluerov2-ardusub.toml (certified for d2 = 0.285 s, what a 0.2 s link needs through
/// the adapter's estimate) with the link's delay profile `delay`.
fn ardusub_params_with(delay: &str) -> Params {
    params_from(&common::root().join("params/bluerov2-ardusub.toml"), delay)
}

fn params_from(path: &std::path::Path, delay: &str) -> Params {
    let mut p = Params::load(path).unwrap();
    p.link.delay = delay.parse::<DelaySpec>().unwrap();
    p.validate().unwrap();
    p
}

fn target(x: f64, y: f64, z: f64, yaw_deg: f64) -> Target {
    Target {
        position: nalgebra::Vector3::new(x, y, z),
        yaw: yaw_deg.to_radians(),
    }
}

/// Each command ArduSub applied against the bridge's delay (the estimate's upper end, what the
/// checks see) at the next sample: (true round trip, bridge's delay), both in ms.
fn truth_and_estimate(l: &ArduSubLoop) -> Vec<(f64, f64)> {
    l.pilot()
        .into_iter()
        .filter_map(|(origin, applied, _, _)| {
            let &(_, measured) = l.measured.iter().find(|(s, _)| *s > origin)?;
            Some(((applied - origin) as f64 * 1e-3, measured))
        })
        .collect()
}

/// Flies to a target under a delay profile: arrives, and the bridge's delay (its estimate's
/// upper end) covers every command's true round trip and exceeds it by at most twice the
/// documented error bound (src/ardusub/delay.rs: e = mu / (1 - mu) (d + 2 T) + 3.5 ms).
fn fly_with(p: Params, delay: &str) {
    let mut l = ArduSubLoop::new(&p, true);
    l.arm_guided();
    assert!(l.bridge.is_armed(), "{delay}: {:?}", l.texts);
    l.bridge
        .propose_target(target(1.5, -1.0, 0.8, 20.0), "test")
        .unwrap_or_else(|e| panic!("{delay}: {e} {:?}", l.texts));
    l.run_until(l.now() + 90.0, |l| l.distance([1.5, -1.0, 0.8]) < 0.05);
    assert!(
        l.distance([1.5, -1.0, 0.8]) < 0.05,
        "{delay}: not arrived, {:.3} m off; {:?}",
        l.distance([1.5, -1.0, 0.8]),
        l.texts
    );
    assert!(!l.bridge.in_failsafe(), "{delay}: failsafe {:?}", l.texts);
    let (mu1, mu2, period_ms) = (p.delay.mu1, p.delay.mu2, 20.0);
    let mut checked = 0;
    let (mut worst_over, mut largest) = (0.0f64, 0.0f64);
    for (truth, measured) in truth_and_estimate(&l) {
        let e = 1e3 * rovbridge::ardusub::delay::error_bound(truth * 1e-3, mu1, mu2, 0.02);
        assert!(
            measured + 0.01 >= truth,
            "{delay}: estimate {measured:.2} ms below the true {truth:.2} ms"
        );
        assert!(
            measured - truth <= 2.0 * e + 1.0,
            "{delay}: estimate {measured:.2} ms more than 2e = {:.2} ms above the true {truth:.2} ms",
            2.0 * e
        );
        // What the checks passed is within the certificate, and so is the truth below it.
        assert!(
            measured + period_ms <= p.delay.d2 * 1e3 + 1.0,
            "{delay}: {measured:.2} ms"
        );
        worst_over = worst_over.max(measured - truth);
        largest = largest.max(truth);
        checked += 1;
    }
    assert!(checked > 200, "{delay}: only {checked} commands compared");
    eprintln!(
        "{delay}: {checked} commands, true round trip up to {largest:.1} ms, estimate at most {worst_over:.2} ms above the truth"
    );
}

#[test]
fn flies_under_a_constant_delay_at_the_links_d2() {
    // Round trip 2 x 100 ms = 0.2 s, the link's d2: the checks see 200 ms plus the error
    // (0.1 / 0.9 x 0.24 s + 3.5 ms = 30 ms) and the held force 20 ms older, 250 ms of the
    // 285 ms the ArduSub file certifies.
    fly_with(ardusub_params_with("const:100"), "const:100");
}

#[test]
fn flies_under_a_random_walk_delay_up_to_the_links_d2() {
    // One way 60..100 ms at up to 0.04 s/s: round trips 120..200 ms changing at up to 0.08.
    fly_with(
        ardusub_params_with("walk:60..100:0.04"),
        "walk:60..100:0.04",
    );
}

#[test]
fn flies_under_a_sine_delay_up_to_the_links_d2() {
    // One way 80 +- 20 ms over 4 s: round trips 120..200 ms, rate up to 0.063.
    fly_with(ardusub_params_with("sine:80:20:4"), "sine:80:20:4");
}

#[test]
fn the_default_file_flies_what_its_d2_covers() {
    // params/bluerov2.toml's d2 of 0.2 s covers a 134 ms link through the estimate
    // (delay::flyable_round_trip): 2 x 65 ms.
    let p = params_with("const:65");
    let covered = rovbridge::ardusub::delay::flyable_round_trip(0.2, -0.1, 0.1, 0.02);
    assert!(0.130 < covered && covered < 0.135, "{covered}");
    fly_with(p, "const:65");
}

#[test]
fn a_round_trip_beyond_the_certificates_d2_is_never_flown_unseen() {
    // Round trip 2 x 150 ms = 0.3 s, above the ArduSub file's d2 of 0.285 s: whenever the true
    // round trip of a command exceeded d2, the bridge's delay said so.
    let p = ardusub_params_with("const:150");
    let mut l = ArduSubLoop::new(&p, true);
    l.run_until(2.0, |_| false);
    l.bridge.set_mode_number(4).expect("GUIDED");
    // Refused, or armed and then failed safe: either way not flown.
    let _ = l.bridge.set_armed(true);
    let _ = l.bridge.propose_target(target(1.0, 0.0, 0.5, 0.0), "test");
    l.run_until(l.now() + 10.0, |_| false);
    let pairs = truth_and_estimate(&l);
    assert!(!pairs.is_empty(), "the delay was measured: {:?}", l.texts);
    for (truth, measured) in pairs {
        assert!(truth > p.delay.d2 * 1e3, "the link is beyond d2: {truth}");
        assert!(
            measured > p.delay.d2 * 1e3,
            "true {truth:.1} ms passed as {measured:.1} ms"
        );
    }
    assert!(
        !l.bridge.is_armed() || l.bridge.in_failsafe(),
        "the bridge did not fly it: {:?}",
        l.texts
    );
}

#[test]
fn without_a_position_source_x_and_y_are_refused_and_depth_and_heading_flown() {
    let mut l = ArduSubLoop::new(&params_with("const:10"), false);
    l.arm_guided();
    assert!(l.bridge.is_armed(), "{:?}", l.texts);
    assert!(
        l.texts.iter().any(|t| t.contains("x and y not flown")),
        "the bridge says so: {:?}",
        l.texts
    );
    let refused = l.bridge.propose_target(target(2.0, 1.0, 0.5, 30.0), "test");
    assert!(
        matches!(
            refused,
            Err(rovbridge::vehicle::TargetRefusal::HorizontalUnobserved)
        ),
        "{refused:?}"
    );
    l.bridge
        .propose_target(target(0.0, 0.0, 0.8, 30.0), "test")
        .unwrap();
    l.run_until(l.now() + 60.0, |_| false);
    let s = l.sim.plant().sample();
    assert!((s.eta[2] - 0.8).abs() < 0.05, "depth {:.3}", s.eta[2]);
    let yaw_err = rovbridge::model::wrap_angle(s.eta[5] - 30f64.to_radians());
    assert!(
        yaw_err.abs() < 3f64.to_radians(),
        "yaw off by {yaw_err:.3} rad"
    );
    // x and y were never flown: every stick stayed neutral on them.
    let pilot = l.pilot();
    assert!(pilot.len() > 1000);
    assert!(pilot.iter().all(|(_, _, _, i)| i[0] == 0 && i[1] == 0));
}

#[test]
fn the_vehicle_goes_neutral_when_the_bridge_falls_silent() {
    let mut l = ArduSubLoop::new(&params_with("const:10"), true);
    l.arm_guided();
    l.bridge
        .propose_target(target(0.0, 0.0, 1.0, 0.0), "test")
        .unwrap();
    l.run_until(l.now() + 5.0, |_| false);
    assert!(l.sim.plant().thrusts().norm() > 0.5, "flying");
    l.bridge_to_vehicle = false;
    let silent_at = l.now();
    l.run_until(silent_at + 2.5, |_| false);
    assert!(
        !l.log
            .iter()
            .any(|e| matches!(e, LogEvent::LostManualControl { .. })),
        "not before FS_PILOT_TIMEOUT"
    );
    l.run_until(silent_at + 4.0, |_| false);
    let lost = l.log.iter().find_map(|e| match e {
        LogEvent::LostManualControl { at_us } => Some(*at_us as f64 * 1e-6),
        _ => None,
    });
    let lost = lost.expect("ArduSub's pilot-input failsafe");
    assert!(
        (lost - silent_at - 3.0).abs() < 0.1,
        "after 3 s: {lost} vs {silent_at}"
    );
    assert_eq!(l.sim.plant().thrusts().norm(), 0.0, "neutral: no thrust");
    // FS_PILOT_INPUT's default 2 disarms ArduSub too; its heartbeat tells the bridge, which
    // disarms (the adapter's VehicleDisarmed).
    assert!(
        !l.sim.ardusub().expect("ardusub").armed(),
        "ArduSub disarmed"
    );
    l.run_until(silent_at + 5.5, |_| false);
    assert!(!l.bridge.is_armed(), "the bridge follows: {:?}", l.texts);
    assert!(
        l.texts.iter().any(|t| t.contains("disarmed itself")),
        "{:?}",
        l.texts
    );
}

#[test]
fn the_plant_link_failsafe_fires_when_ardusub_telemetry_stops() {
    let mut l = ArduSubLoop::new(&params_with("const:10"), true);
    l.arm_guided();
    l.run_until(l.now() + 1.0, |_| false);
    assert!(!l.bridge.in_failsafe());
    l.vehicle_to_bridge = false;
    // The bridge's own clock runs on (in lockstep it moves with the simulated one).
    l.run_until(l.now() + 2.0, |_| false);
    assert!(l.bridge.in_failsafe(), "{:?}", l.texts);
    assert!(
        l.texts.iter().any(|t| t.to_lowercase().contains("plant")),
        "{:?}",
        l.texts
    );
}
