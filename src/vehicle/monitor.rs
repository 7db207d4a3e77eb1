//! The assumption monitor (pure): every assumption of the certificate in force
//! ([`Assumption`]) maps to exactly one check ([`check`], an exhaustive match), and all of them
//! are evaluated on every control step and every tick from what the bridge observes then: the
//! delay monitor (d, d_dot with its resolution, the age the held force reached), the bridge's
//! own clock (a stall, a silent plant link), the newest state sample (speeds, tilt) and the law
//! in force (gains, saturation, the model behind it).
//!
//! The outcome is the largest fraction of any certified bound in use (streamed as
//! `CERT_USE`) and the first assumption broken, if one is ([`Breach`]), which the failsafes act
//! on at once. Assumptions that cannot be observed in flight (the inertia) are checked against
//! the model the law flies with; the `theorem1` region is a condition on the start of a motion
//! and is decided when a target is accepted ([`CheckKind`]).

use crate::axis::Axis;
use crate::certificate::Assumption;
use crate::control::{tilt, DelayMonitor, PdLaw, StateSample, Violation};
use crate::params::{DelayBounds, Formulation};
use std::fmt;

/// When an assumption's check runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CheckKind {
    /// On every control step and tick, from a measurement.
    Measured,
    /// On every control step and tick, against the model and the law in force (the quantity
    /// itself cannot be measured in flight).
    Model,
    /// When a target is accepted (a condition on the initial history).
    AtAcceptance,
}

/// What a check found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// The fraction of the certified bound in use (None: not a bound, e.g. the gains).
    pub fraction: Option<f64>,
    /// What breaks the assumption, if it is broken.
    pub broken: Option<Found>,
}

/// The measurement that broke an assumption.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Found {
    /// A delay bound, as the delay monitor measured it.
    Delay(Violation),
    /// A measured value above (or below) its bound, in the assumption's unit.
    Value(f64),
    /// The law in force flies other gains or saturation: (k, alpha, T).
    Gains(f64, f64, f64),
    /// The model's value is outside the certified range.
    Model(f64),
}

/// An assumption broken, and by what.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Breach {
    /// The assumption.
    pub assumption: Assumption,
    /// What broke it.
    pub found: Found,
}

impl fmt::Display for Breach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} broken: ", self.assumption.name())?;
        match (self.found, self.assumption) {
            (Found::Delay(v), _) => write!(f, "{v}"),
            (Found::Value(x), Assumption::Level { max_tilt }) => write!(
                f,
                "tilt {:.1} deg > {:.1} deg",
                x.to_degrees(),
                max_tilt.to_degrees()
            ),
            (Found::Value(x), a) => write!(f, "{x:.3} outside {a}"),
            (Found::Gains(k, al, t), a) => {
                write!(f, "flying k = {k}, alpha = {al}, T = {t}; certified {a}")
            }
            (Found::Model(x), a) => write!(f, "model {x:.4} outside {a}"),
        }
    }
}

/// The monitor's verdict on one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Status {
    /// The largest fraction of any certified bound in use (None before anything was measured).
    pub use_fraction: Option<f64>,
    /// The first assumption broken, in the certificate's order.
    pub breach: Option<Breach>,
}

/// What the bridge observes on a step.
pub struct Observation<'a> {
    /// The delay measurements.
    pub delay: &'a DelayMonitor,
    /// A violation of the force-age bound seen on the bridge's own clock: a stall, or no state
    /// for longer than d2 plus a margin.
    pub clock: Option<Violation>,
    /// The newest state sample.
    pub state: Option<&'a StateSample>,
    /// The axes (x, y, z, yaw) the law flies: the speeds and damping of the others (driven by
    /// the pilot in ALT_HOLD) are not the certificate's.
    pub flown: [bool; 4],
    /// The law in force.
    pub law: &'a PdLaw,
}

/// The assumptions checked and their checks.
#[derive(Debug, Clone, Default)]
pub struct AssumptionMonitor {
    assumptions: Vec<Assumption>,
}

impl AssumptionMonitor {
    /// A monitor of the certificate's `assumptions`; without any (no certificate, or a test
    /// gate), of the delay assumptions of `delay`, which the law is flown under regardless.
    pub fn new(assumptions: Vec<Assumption>, delay: &DelayBounds) -> Self {
        let assumptions = if assumptions.is_empty() {
            delay_only(delay)
        } else {
            assumptions
        };
        Self { assumptions }
    }

    /// The assumptions checked, in order.
    pub fn assumptions(&self) -> &[Assumption] {
        &self.assumptions
    }

    /// Evaluates every check on `obs`.
    pub fn evaluate(&self, obs: &Observation<'_>) -> Status {
        let mut status = Status::default();
        for a in &self.assumptions {
            let r = check(a, obs);
            if let Some(f) = r.fraction.filter(|f| f.is_finite()) {
                status.use_fraction = Some(status.use_fraction.map_or(f, |u| u.max(f)));
            }
            if status.breach.is_none() {
                status.breach = r.broken.map(|found| Breach {
                    assumption: *a,
                    found,
                });
            }
        }
        status
    }
}

/// The delay assumptions of params without a certificate (the `global` ones).
fn delay_only(d: &DelayBounds) -> Vec<Assumption> {
    crate::certificate::assumption::delay_assumptions(d, Formulation::Global).to_vec()
}

/// When the check of `a` runs.
pub fn kind(a: &Assumption) -> CheckKind {
    match a {
        Assumption::DelayBound { .. }
        | Assumption::DelayRate { .. }
        | Assumption::ForceAge { .. }
        | Assumption::Damping { .. }
        | Assumption::Speed { .. }
        | Assumption::Level { .. }
        | Assumption::CoupledEnergy { .. }
        | Assumption::CoupledYawRate { .. } => CheckKind::Measured,
        Assumption::Gains { .. }
        | Assumption::Inertia { .. }
        | Assumption::CoupledInertia { .. } => CheckKind::Model,
        Assumption::Region { .. } | Assumption::NotActuated { .. } => CheckKind::AtAcceptance,
    }
}

/// The one check of assumption `a` on `obs`.
pub fn check(a: &Assumption, obs: &Observation<'_>) -> Reading {
    let state = obs.state;
    let velocity = state.map(|s| s.eta_dot());
    let speed = |axis: Axis| {
        velocity
            .filter(|_| obs.flown[axis.index()])
            .map(|v| v[axis.dof()].abs())
    };
    let model = obs.law.model();
    let body_inertia = model.axis_inertia();
    let body_damping = model.axis_damping();
    // The body axes whose values the world axis takes (x, y: surge and sway with the heading,
    // when both are actuated), as the certificate's ranges were derived.
    let body = |axis: Axis| model.body_axes_of(axis);
    match *a {
        Assumption::DelayBound { d1, d2 } => {
            let d = obs.delay.delay();
            let broken = d
                .filter(|&d| d > d2 || d < d1)
                .map(|delay| match delay > d2 {
                    true => Found::Delay(Violation::AboveD2 { delay, d2 }),
                    false => Found::Delay(Violation::BelowD1 { delay, d1 }),
                });
            Reading {
                fraction: d.map(|d| d / d2),
                broken,
            }
        }
        Assumption::DelayRate { mu1, mu2 } => {
            let Some(rate) = obs.delay.rate() else {
                return Reading::nothing();
            };
            // Outside unless the whole interval the stamps' resolution allows is inside.
            let res = obs.delay.rate_resolution();
            let broken = if rate + res > mu2 {
                Some(Found::Delay(Violation::RateAboveMu2 { rate, mu2 }))
            } else if rate - res < mu1 {
                Some(Found::Delay(Violation::RateBelowMu1 { rate, mu1 }))
            } else {
                None
            };
            let fraction = if rate >= 0.0 {
                (rate + res) / mu2
            } else {
                (rate - res) / mu1
            };
            Reading {
                fraction: Some(fraction),
                broken,
            }
        }
        Assumption::ForceAge { bound } => {
            let age = obs.delay.force_age();
            let broken = obs.clock.map(Found::Delay).or_else(|| {
                age.filter(|&a| a > bound)
                    .map(|age| Found::Delay(Violation::ForceAge { age, d2: bound }))
            });
            Reading {
                fraction: age.map(|a| a / bound),
                broken,
            }
        }
        Assumption::Gains {
            axis,
            kp,
            kd,
            saturation,
        } => {
            let (k, al) = obs.law.gains();
            let i = axis.index();
            let flown = (k[i], al[i], obs.law.saturation()[i]);
            Reading {
                fraction: None,
                broken: (flown != (kp, kd, saturation))
                    .then_some(Found::Gains(flown.0, flown.1, flown.2)),
            }
        }
        Assumption::Inertia { axis, range } => Reading {
            fraction: None,
            broken: body(axis)
                .iter()
                .map(|&j| body_inertia[j])
                .find(|&m| m < range[0] || m > range[1])
                .map(Found::Model),
        },
        Assumption::Damping { axis, range } => {
            // The model's damping at the measured speed: the weakest linear term and the
            // strongest total over the body axes the world axis takes.
            let Some(v) = speed(axis) else {
                return Reading::nothing();
            };
            let v = match axis {
                Axis::X | Axis::Y => velocity.map_or(v, |w| w[0].hypot(w[1])),
                _ => v,
            };
            let lo = body(axis)
                .iter()
                .map(|&j| body_damping[j].0)
                .fold(f64::INFINITY, f64::min);
            let hi = body(axis)
                .iter()
                .map(|&j| body_damping[j].0 + body_damping[j].1 * v)
                .fold(f64::NEG_INFINITY, f64::max);
            let broken = if hi > range[1] {
                Some(Found::Value(hi))
            } else if lo < range[0] {
                Some(Found::Model(lo))
            } else {
                None
            };
            Reading {
                fraction: Some(hi / range[1]),
                broken,
            }
        }
        Assumption::Speed { axis, bound } => match speed(axis) {
            Some(v) => Reading::bound(v, bound),
            None => Reading::nothing(),
        },
        Assumption::Level { max_tilt } => match state {
            Some(s) => Reading::bound(tilt(&s.eta).norm(), max_tilt),
            None => Reading::nothing(),
        },
        Assumption::Region { .. } | Assumption::NotActuated { .. } => Reading::nothing(),
        Assumption::CoupledInertia { surge, sway, yaw } => {
            let outside = |m: f64, r: [f64; 2]| (m < r[0] || m > r[1]).then_some(m);
            Reading {
                fraction: None,
                broken: outside(body_inertia[0], surge)
                    .or(outside(body_inertia[1], sway))
                    .or(outside(body_inertia[3], yaw))
                    .map(Found::Model),
            }
        }
        Assumption::CoupledEnergy {
            bound,
            mass,
            yaw_inertia,
        } => match velocity {
            Some(w) => {
                let s = w[0].hypot(w[1]);
                Reading::bound(0.5 * (mass * s * s + yaw_inertia * w[5] * w[5]), bound)
            }
            None => Reading::nothing(),
        },
        Assumption::CoupledYawRate { bound } => match speed(Axis::Yaw) {
            Some(r) => Reading::bound(r, bound),
            None => Reading::nothing(),
        },
    }
}

impl Reading {
    /// Nothing measured yet.
    fn nothing() -> Self {
        Self {
            fraction: None,
            broken: None,
        }
    }

    /// `x <= bound`.
    fn bound(x: f64, bound: f64) -> Self {
        Self {
            fraction: Some(x / bound),
            broken: (x > bound).then_some(Found::Value(x)),
        }
    }
}

#[cfg(test)]
mod tests;
