//! Tests of the ArduSub chain against hand-computed values and of its inverse's round trip.

use super::*;
use crate::params::Params;

fn chain() -> Chain {
    let p = Params::load(crate::params::repo_file("bluerov2.toml")).unwrap();
    Chain::bluerov2(p.model().unwrap())
}

#[test]
fn motor_order_and_directions_match_the_frame_factors() {
    let c = chain();
    let b = &c.model().allocation;
    for (i, fac) in motors::VECTORED.iter().enumerate() {
        // A positive output pushes forward / right / down (throttle factor -1 = down) / yaws
        // as the factors say.
        let sign = |v: f64| if v.abs() < 1e-9 { 0.0 } else { v.signum() };
        assert_eq!(sign(b[(0, i)]), fac.forward, "motor {} forward", i + 1);
        assert_eq!(sign(b[(1, i)]), fac.lateral, "motor {} lateral", i + 1);
        assert_eq!(sign(b[(2, i)]), -fac.throttle, "motor {} heave", i + 1);
        assert_eq!(sign(b[(5, i)]), fac.yaw, "motor {} yaw", i + 1);
        assert_eq!(sign(b[(3, i)]), fac.roll, "motor {} roll", i + 1);
    }
}

#[test]
fn half_forward_stick_by_hand() {
    let c = chain();
    // x = 500 at gain 0.5: forward channel 1600 µs, norm 0.25; motors 1, 2 at -0.25 (1400 µs,
    // -0.480808 kgf at 16 V), motors 3, 4 at +0.25 (1600 µs, 0.603277 kgf).
    let f = c.manual_thrusts(&PilotInput {
        x: 500,
        ..PilotInput::NEUTRAL
    });
    let rev = -0.480808 * 9.80665;
    let fwd = 0.603277 * 9.80665;
    let want = [rev, rev, fwd, fwd, 0.0, 0.0];
    for i in 0..6 {
        assert!((f[i] - want[i]).abs() < 1e-9, "motor {}: {}", i + 1, f[i]);
    }
    let force = c.manual_force(&PilotInput {
        x: 500,
        ..PilotInput::NEUTRAL
    });
    // Four thrusters at 45 degrees: x = 2 cos 45 (|rev| + fwd); left-right symmetric.
    let fx = 2.0 * std::f64::consts::FRAC_1_SQRT_2 * (-rev + fwd);
    assert!((force.x - fx).abs() < 1e-3, "{force:?} vs {fx}");
    assert!(force.y.abs() < 1e-9 && force.z.abs() < 1e-9 && force.yaw.abs() < 1e-9);
}

#[test]
fn throttle_by_hand() {
    let c = chain();
    // z = 750 at gain 0.5: 750 * 0.4 + 1300 = 1600 µs, up 0.25: motors 5, 6 at -0.25 (1400 µs,
    // -0.480808 kgf at 16 V): each pushes up (their direction is down) by 0.480808 kgf.
    let force = c.manual_force(&PilotInput {
        z: 750,
        ..PilotInput::NEUTRAL
    });
    let up = 2.0 * 0.480808 * 9.80665;
    assert!((force.z + up).abs() < 1e-9, "{force:?}");
    assert!(force.x.abs() < 1e-9 && force.yaw.abs() < 1e-9);
    assert_eq!(c.manual_force(&PilotInput::NEUTRAL), BodyForce::default());
}

#[test]
fn inverse_round_trips_within_the_pulse_width_quantisation() {
    let c = chain();
    let mut worst = [0.0f64; 4];
    let mut checked = 0;
    for &x in &[-3.5, -1.0, -0.2, 0.0, 0.3, 2.0, 3.5] {
        for &y in &[-3.0, 0.0, 0.7, 3.0] {
            for &z in &[-22.0, -5.0, -2.0, 0.0, 1.0, 12.0, 20.0] {
                for &yaw in &[-3.0, -0.4, 0.0, 0.1, 3.0] {
                    let want = BodyForce { x, y, z, yaw };
                    let inv = c.pilot_for(&want);
                    assert!(!inv.saturated, "{want:?} is within reach at gain 0.5");
                    let got = c.manual_force(&inv.input);
                    let thrusts = c.manual_thrusts(&inv.input);
                    let bound = c.quantisation_bound(&thrusts);
                    let err = [got.x - x, got.y - y, got.z - z, got.yaw - yaw];
                    let lim = [bound.x, bound.y, bound.z, bound.yaw];
                    for k in 0..4 {
                        assert!(
                            err[k].abs() <= lim[k] + 1e-9,
                            "{want:?} -> {:?} -> {got:?}: axis {k} off by {} > {}",
                            inv.input,
                            err[k],
                            lim[k]
                        );
                        worst[k] = worst[k].max(err[k].abs());
                    }
                    checked += 1;
                }
            }
        }
    }
    assert_eq!(checked, 7 * 4 * 7 * 5);
    eprintln!("worst round-trip error x, y, z, yaw: {worst:?}");
    // The stated tolerance (docs/vehicle-contract.md): 0.2 N on x, y and z, 0.05 N m on yaw.
    assert!(worst[0] < 0.2 && worst[1] < 0.2, "{worst:?}");
    assert!(worst[2] < 0.2 && worst[3] < 0.05, "{worst:?}");
}

#[test]
fn beyond_the_joysticks_reach_is_saturated() {
    let c = chain();
    let inv = c.pilot_for(&BodyForce {
        x: 80.0,
        ..Default::default()
    });
    assert!(inv.saturated);
    assert_eq!(inv.input.x, 1000);
}
