//! The mapping is complete: every assumption of the certificates the bridge flies has a check,
//! and each check fires when (and only when) its own assumption is broken.

use super::*;
use crate::certificate::{certify, CoupledMode};
use crate::contract::Echo;
use crate::control::Stamp;
use crate::params::Params;
use nalgebra::Vector6;

fn bluerov2() -> Params {
    Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap()
}

/// A delay monitor fed 0.3 s of commands at 50 Hz with a constant delay `d`.
fn steady(p: &Params, d: f64) -> DelayMonitor {
    let mut m = DelayMonitor::new(p.delay, crate::control::RATE_WINDOW_S);
    for k in 0..15 {
        let origin = 10.0 + k as f64 * 0.02;
        m.observe(&Echo {
            origin: Stamp((origin * 1e6) as u64),
            applied: Stamp(((origin + d) * 1e6) as u64),
        });
    }
    m
}

fn at_rest() -> StateSample {
    StateSample {
        stamp: Stamp(10_000_000),
        eta: Vector6::new(0.0, 0.0, 5.0, 0.0, 0.0, 0.0),
        nu: Vector6::zeros(),
    }
}

/// What to change so that `a` alone is broken: a state, a delay monitor, the clock, or (for the
/// assumptions checked against the model) the certified value itself.
fn breaking(
    a: &Assumption,
    p: &Params,
) -> (
    Assumption,
    Option<StateSample>,
    DelayMonitor,
    Option<Violation>,
) {
    let mut s = at_rest();
    let quiet = steady(p, 0.1);
    match *a {
        Assumption::DelayBound { d2, .. } => (*a, Some(s), steady(p, d2 + 0.005), None),
        Assumption::DelayRate { mu2, .. } => {
            // The delay grows at 3 mu2 (the sine case of the issue).
            let mut m = DelayMonitor::new(p.delay, crate::control::RATE_WINDOW_S);
            for k in 0..15 {
                let origin = 10.0 + k as f64 * 0.02;
                let d = 0.05 + 3.0 * mu2 * k as f64 * 0.02;
                m.observe(&Echo {
                    origin: Stamp((origin * 1e6) as u64),
                    applied: Stamp(((origin + d) * 1e6) as u64),
                });
            }
            (*a, Some(s), m, None)
        }
        Assumption::ForceAge { .. } => {
            let stall = Violation::Stall {
                gap: 2.0,
                limit: 0.3,
            };
            (*a, Some(s), quiet, Some(stall))
        }
        Assumption::Gains {
            axis,
            kp,
            kd,
            saturation,
        } => {
            let other = Assumption::Gains {
                axis,
                kp: kp * 2.0,
                kd,
                saturation,
            };
            (other, Some(s), quiet, None)
        }
        Assumption::Inertia { axis, range } => {
            let other = Assumption::Inertia {
                axis,
                range: [range[1] * 2.0, range[1] * 3.0],
            };
            (other, Some(s), quiet, None)
        }
        Assumption::CoupledInertia { surge, sway, .. } => {
            let other = Assumption::CoupledInertia {
                surge,
                sway,
                yaw: [100.0, 200.0],
            };
            (other, Some(s), quiet, None)
        }
        Assumption::Damping { axis, range } => {
            // Faster than the speed whose damping is D2: lambda + c v > c v > D2.
            let model = p.model().unwrap();
            let damping = model.axis_damping();
            let c = model
                .body_axes_of(axis)
                .iter()
                .map(|&j| damping[j].1)
                .fold(0.0, f64::max);
            s.nu[axis.dof()] = range[1] / c + 1.0;
            (*a, Some(s), quiet, None)
        }
        Assumption::Speed { axis, bound } => {
            s.nu[axis.dof()] = bound * 1.01;
            (*a, Some(s), quiet, None)
        }
        Assumption::CoupledYawRate { bound } => {
            s.nu[5] = bound * 1.01;
            (*a, Some(s), quiet, None)
        }
        Assumption::CoupledEnergy { bound, mass, .. } => {
            s.nu[0] = (2.0 * bound / mass).sqrt() * 1.01;
            (*a, Some(s), quiet, None)
        }
        Assumption::Level { max_tilt } => {
            s.eta[4] = max_tilt + 0.01;
            (*a, Some(s), quiet, None)
        }
        Assumption::Region { .. } | Assumption::NotActuated { .. } => (*a, Some(s), quiet, None),
    }
}

/// The certificates the bridge can fly: per axis `global` and `theorem1`, with the coupled
/// part required.
fn certificates() -> Vec<(String, Params, Vec<Assumption>)> {
    let p = bluerov2();
    let mut out = Vec::new();
    for f in [Formulation::Global, Formulation::Theorem1] {
        let c = certify(&p, f).unwrap();
        out.push((format!("{f}"), p.clone(), c.assumptions));
    }
    // The coupled part's assumptions (its LMIs need not hold for them to be listed).
    let mut q = p.clone();
    q.certificate.coupled = CoupledMode::Require;
    let plants = crate::certificate::axis_plants(&q).unwrap();
    let coupled = crate::certificate::certify_coupled(&q, &plants)
        .unwrap()
        .unwrap();
    out.push(("coupled".into(), p.clone(), coupled.assumptions));
    // A vehicle that cannot push sideways.
    let videoray = Params::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/params/videoray-pro3.toml"
    ))
    .unwrap();
    let c = certify(&videoray, Formulation::Global).unwrap();
    out.push(("videoray global".into(), videoray, c.assumptions));
    out
}

#[test]
fn every_assumption_has_one_check_that_fires_on_it_alone() {
    let mut seen = std::collections::HashSet::new();
    for (which, p, assumptions) in certificates() {
        let law = PdLaw::new(&p, p.model().unwrap());
        assert!(!assumptions.is_empty(), "{which}");
        // At rest, every assumption holds.
        let m = AssumptionMonitor::new(assumptions.clone(), &p.delay);
        assert_eq!(m.assumptions(), &assumptions[..], "{which}: one check each");
        let delay = steady(&p, 0.1);
        let s = at_rest();
        let ok = m.evaluate(&Observation {
            delay: &delay,
            clock: None,
            state: Some(&s),
            flown: [true; 4],
            law: &law,
        });
        assert_eq!(ok.breach, None, "{which}: broken at rest");
        let used = ok.use_fraction.unwrap();
        assert!((0.0..1.0).contains(&used), "{which}: {used}");
        for a in &assumptions {
            seen.insert(std::mem::discriminant(a));
            let (broken, state, delay, clock) = breaking(a, &p);
            let obs = Observation {
                delay: &delay,
                clock,
                state: state.as_ref(),
                flown: [true; 4],
                law: &law,
            };
            let r = check(&broken, &obs);
            if kind(a) == CheckKind::AtAcceptance {
                // The target decision checks it (`Certificate::decide`, Refusal::Gamma).
                assert_eq!(r.broken, None, "{which}: {a}");
                assert!(matches!(
                    a,
                    Assumption::Region { .. } | Assumption::NotActuated { .. }
                ));
                continue;
            }
            assert!(
                r.broken.is_some(),
                "{which}: the check of '{a}' did not fire"
            );
            // Only its own check fires on what breaks it (the others are evaluated on the same
            // observation, with the certified values).
            let mut list = assumptions.clone();
            let i = list.iter().position(|x| x == a).unwrap();
            list[i] = broken;
            let status = AssumptionMonitor::new(list, &p.delay).evaluate(&obs);
            let b = status.breach.expect("breach");
            let own = b.assumption == broken
                || (matches!(a, Assumption::Speed { .. } | Assumption::Damping { .. })
                    && matches!(
                        b.assumption,
                        Assumption::Speed { .. } | Assumption::Damping { .. }
                    ));
            assert!(own, "{which}: breaking '{a}' was reported as {b}");
            assert!(b.to_string().contains(&a.name()) || own, "{b}");
        }
    }
    // Every kind of assumption there is was met by a certificate above.
    let all = [
        Assumption::DelayBound { d1: 0.0, d2: 0.0 },
        Assumption::DelayRate { mu1: 0.0, mu2: 0.0 },
        Assumption::ForceAge { bound: 0.0 },
        Assumption::Gains {
            axis: Axis::X,
            kp: 0.0,
            kd: 0.0,
            saturation: 0.0,
        },
        Assumption::Inertia {
            axis: Axis::X,
            range: [0.0; 2],
        },
        Assumption::Damping {
            axis: Axis::X,
            range: [0.0; 2],
        },
        Assumption::Speed {
            axis: Axis::X,
            bound: 0.0,
        },
        Assumption::Level { max_tilt: 0.0 },
        Assumption::Region {
            axis: Axis::X,
            c1: 0.0,
            c2: 0.0,
            rho: 0.0,
        },
        Assumption::NotActuated { axis: Axis::Y },
        Assumption::CoupledInertia {
            surge: [0.0; 2],
            sway: [0.0; 2],
            yaw: [0.0; 2],
        },
        Assumption::CoupledEnergy {
            bound: 0.0,
            mass: 0.0,
            yaw_inertia: 0.0,
        },
        Assumption::CoupledYawRate { bound: 0.0 },
    ];
    for a in &all {
        // (theorem1's Region only exists where an axis is certified: not for the BlueROV2.)
        if !matches!(a, Assumption::Region { .. }) {
            assert!(
                seen.contains(&std::mem::discriminant(a)),
                "no certificate lists {}",
                a.name()
            );
        }
    }
}

#[test]
fn the_global_certificate_lists_every_kind_the_issue_names() {
    let p = bluerov2();
    let c = certify(&p, Formulation::Global).unwrap();
    let has = |f: &dyn Fn(&Assumption) -> bool| c.assumptions.iter().filter(|a| f(a)).count();
    assert_eq!(has(&|a| matches!(a, Assumption::DelayBound { .. })), 1);
    assert_eq!(has(&|a| matches!(a, Assumption::DelayRate { .. })), 1);
    assert_eq!(has(&|a| matches!(a, Assumption::ForceAge { .. })), 1);
    assert_eq!(has(&|a| matches!(a, Assumption::Level { .. })), 1);
    for axis in Axis::ALL {
        let on = |a: &Assumption| match a {
            Assumption::Speed { axis: x, .. } => Some((0, *x)),
            Assumption::Gains { axis: x, .. } => Some((1, *x)),
            Assumption::Inertia { axis: x, .. } => Some((2, *x)),
            Assumption::Damping { axis: x, .. } => Some((3, *x)),
            _ => None,
        };
        for k in 0..4 {
            let n = c
                .assumptions
                .iter()
                .filter(|a| on(a) == Some((k, axis)))
                .count();
            assert_eq!(n, 1, "{axis}: kind {k}");
        }
    }
}

#[test]
fn without_a_certificate_the_delay_bounds_are_still_checked() {
    let p = bluerov2();
    let m = AssumptionMonitor::new(Vec::new(), &p.delay);
    assert_eq!(m.assumptions().len(), 3);
    let law = PdLaw::new(&p, p.model().unwrap());
    let delay = steady(&p, p.delay.d2 + 0.001);
    let s = at_rest();
    let status = m.evaluate(&Observation {
        delay: &delay,
        clock: None,
        state: Some(&s),
        flown: [true; 4],
        law: &law,
    });
    let b = status.breach.unwrap();
    assert!(matches!(b.assumption, Assumption::DelayBound { .. }), "{b}");
    assert!(status.use_fraction.unwrap() > 1.0);
}
