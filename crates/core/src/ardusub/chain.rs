//! The whole chain from ArduSub pilot input to the force on the vehicle, and its inverse
//! (pure): MANUAL_CONTROL -> RC override ([`super::joystick`]) -> AP_Motors6DOF mixing and
//! pulse widths ([`super::motors`]) -> T200 thrust ([`super::t200`]) -> body wrench (the
//! vehicle model's allocation matrix, `tau = B f`).
//!
//! The inverse ([`Chain::pilot_for`]) answers: which MANUAL_CONTROL makes ArduSub's MANUAL
//! mode produce a desired body force (x, y, z) and yaw moment? Roll and pitch inputs stay
//! neutral (ArduSub's joystick keeps them at 1500 µs in its maneuver mode). It solves the
//! continuous chain (no truncation) by damped Gauss-Newton on the four axis inputs within the
//! joystick's reach (`±gain`), starting from the per-thruster inverse of the T200 curve, then
//! picks for each axis the integer input whose RC pulse width is nearest the solution's.
//!
//! Round trip: what the integer input produces differs from the request by the pulse-width
//! quantisation ArduSub itself has (1 µs on the RC channel and 1 µs on the ESC, both truncated):
//! per thruster at most `2 µs x dF/dpwm` at its pulse width, [`Chain::quantisation_bound`].

use super::joystick::{AxisInputs, JoystickGains, PilotInput, RcOverride};
use super::motors::{self, MotorSettings, MOTORS};
use super::t200::T200;
use crate::model::VehicleModel;
use nalgebra::{DVector, Matrix4, Vector4, Vector6};

/// Body force (N, FRD) and yaw moment (N m): the part of a wrench the pilot input can set.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyForce {
    /// Surge force (N).
    pub x: f64,
    /// Sway force (N).
    pub y: f64,
    /// Heave force, down positive (N).
    pub z: f64,
    /// Yaw moment (N m).
    pub yaw: f64,
}

impl BodyForce {
    /// The force and yaw moment of a body wrench (roll and pitch moments dropped).
    pub fn of_wrench(w: &Vector6<f64>) -> Self {
        Self {
            x: w[0],
            y: w[1],
            z: w[2],
            yaw: w[5],
        }
    }

    fn vector(&self) -> Vector4<f64> {
        Vector4::new(self.x, self.y, self.z, self.yaw)
    }
}

/// What [`Chain::pilot_for`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inverse {
    /// The MANUAL_CONTROL axes to send.
    pub input: PilotInput,
    /// The request lies beyond what the joystick's gain lets the thrusters produce: the input
    /// is the nearest reachable one.
    pub saturated: bool,
}

/// ArduSub's MANUAL-mode chain for one vehicle.
#[derive(Debug, Clone)]
pub struct Chain {
    /// Joystick gain and throttle gain in force.
    pub gains: JoystickGains,
    /// MOT_* settings.
    pub motors: MotorSettings,
    /// The thrusters' curve.
    pub t200: T200,
    model: VehicleModel,
}

/// Axis order of the inverse's unknowns: forward, lateral, throttle, yaw.
fn axes(v: &Vector4<f64>) -> AxisInputs {
    AxisInputs {
        forward: v[0],
        lateral: v[1],
        throttle: v[2],
        yaw: v[3],
        ..Default::default()
    }
}

impl Chain {
    /// The chain for `model` (6 thrusters in ArduSub's motor order) with ArduSub's defaults
    /// and the T200 at 16 V.
    ///
    /// # Panics
    /// If the model does not have six thrusters.
    pub fn bluerov2(model: VehicleModel) -> Self {
        assert_eq!(
            model.thruster_count(),
            MOTORS,
            "the vectored frame has 6 thrusters"
        );
        Self {
            gains: JoystickGains::default(),
            motors: MotorSettings::default(),
            t200: T200::at_16v(),
            model,
        }
    }

    /// The vehicle model.
    pub fn model(&self) -> &VehicleModel {
        &self.model
    }

    /// Thrust (N) per motor for axis inputs, as ArduSub outputs them (pulse widths truncated).
    pub fn thrusts(&self, input: &AxisInputs) -> DVector<f64> {
        let out = motors::mix(input, &self.motors);
        DVector::from_iterator(
            MOTORS,
            out.iter().map(|&o| {
                self.t200
                    .thrust(f64::from(motors::thrust_to_pwm(o, &self.motors)))
            }),
        )
    }

    /// Thrust (N) per motor for a MANUAL_CONTROL in MANUAL mode.
    pub fn manual_thrusts(&self, input: &PilotInput) -> DVector<f64> {
        let rc = RcOverride::from_pilot(input, &self.gains);
        self.thrusts(&AxisInputs::manual(&rc))
    }

    /// The body force and yaw moment a MANUAL_CONTROL produces in MANUAL mode.
    pub fn manual_force(&self, input: &PilotInput) -> BodyForce {
        BodyForce::of_wrench(&self.model.wrench(&self.manual_thrusts(input)))
    }

    /// The continuous chain (no truncation) for the inverse's unknowns, with a linear leak of
    /// `leak` N per unit of motor output added to each thrust (0: the chain itself).
    fn force_continuous(&self, v: &Vector4<f64>, leak: f64) -> Vector4<f64> {
        let out = motors::mix(&axes(v), &self.motors);
        let f = DVector::from_iterator(
            MOTORS,
            out.iter()
                .map(|&o| self.t200.thrust(1500.0 + 400.0 * o) + leak * o),
        );
        BodyForce::of_wrench(&self.model.wrench(&f)).vector()
    }

    /// Damped Gauss-Newton on `force_continuous(., leak) = w` from `v`, within the reach.
    fn newton(&self, mut v: Vector4<f64>, w: &Vector4<f64>, leak: f64) -> Vector4<f64> {
        let reach = self.reach();
        let clamp = |v: Vector4<f64>| Vector4::from_fn(|i, _| v[i].clamp(-reach[i], reach[i]));
        for _ in 0..12 {
            let r = self.force_continuous(&v, leak) - w;
            if r.norm() < 1e-9 {
                break;
            }
            let h = 1e-5;
            let mut jac = Matrix4::zeros();
            for j in 0..4 {
                let mut vp = v;
                let mut vm = v;
                vp[j] += h;
                vm[j] -= h;
                let col = (self.force_continuous(&vp, leak) - self.force_continuous(&vm, leak))
                    / (2.0 * h);
                jac.set_column(j, &col);
            }
            let lhs = jac.transpose() * jac + Matrix4::identity() * 1e-9;
            let Some(step) = lhs.lu().solve(&(jac.transpose() * r)) else {
                break;
            };
            // Backtracking: the curve is piecewise linear, a full step can overshoot a kink.
            let norm = r.norm();
            let mut alpha = 1.0;
            let better = loop {
                let next = clamp(v - step * alpha);
                if (self.force_continuous(&next, leak) - w).norm() < norm {
                    break Some(next);
                }
                alpha /= 2.0;
                if alpha < 1e-3 {
                    break None;
                }
            };
            match better {
                Some(next) if (next - v).norm() > 1e-12 => v = next,
                _ => break,
            }
        }
        v
    }

    /// The reach of each axis input (`gain`, and `gain x JS_THR_GAIN` on throttle).
    fn reach(&self) -> Vector4<f64> {
        let g = self.gains.gain;
        Vector4::new(g, g, g * self.gains.throttle_gain, g)
    }

    /// The MANUAL_CONTROL that makes MANUAL mode produce `want` (see the module doc).
    pub fn pilot_for(&self, want: &BodyForce) -> Inverse {
        let w = want.vector();
        let reach = self.reach();
        let clamp = |v: Vector4<f64>| Vector4::from_fn(|i, _| v[i].clamp(-reach[i], reach[i]));
        // Start: per-thruster thrust by least squares, each through the T200 inverse, projected
        // onto the mixing's column space.
        let wrench = Vector6::new(w[0], w[1], w[2], 0.0, 0.0, w[3]);
        let f = &self.model.allocation_pinv * DVector::from_column_slice(wrench.as_slice());
        let outs = DVector::from_iterator(
            MOTORS,
            f.iter().map(|&t| (self.t200.pwm_for(t) - 1500.0) / 400.0),
        );
        let mix = nalgebra::DMatrix::from_fn(MOTORS, 4, |i, j| {
            let fac = motors::VECTORED[i];
            [fac.forward, fac.lateral, fac.throttle, fac.yaw][j]
        });
        let Ok(mix_pinv) = mix.pseudo_inverse(1e-12) else {
            return Inverse {
                input: PilotInput::NEUTRAL,
                saturated: true,
            };
        };
        let project = |o: &DVector<f64>| {
            let v = &mix_pinv * o;
            clamp(Vector4::from_column_slice(v.as_slice()))
        };
        // The dead band (1472..1528 µs, 0.07 of output either side) has no slope: a thruster
        // inside it gives Gauss-Newton nothing to follow, and the mixing ties the four
        // horizontal outputs together (they sum to zero), so which of them leave the dead band
        // on which side is a choice. Gauss-Newton therefore starts from the least-squares
        // projection and from every sign pattern of the horizontal thrusters pushed out of the
        // dead band, with a linear leak withdrawn step by step (continuation); the best
        // solution wins.
        let edge = 28.0 / 400.0;
        let mut starts = vec![project(&outs)];
        for pattern in 0..16u32 {
            let mut o = outs.clone();
            for i in 0..4 {
                let s = if pattern & (1 << i) != 0 { 1.0 } else { -1.0 };
                o[i] = s * (edge + o[i].abs());
            }
            starts.push(project(&o));
        }
        let mut best: Option<(f64, Vector4<f64>)> = None;
        for start in starts {
            let mut v = start;
            for leak in [2.0, 0.2, 0.0] {
                v = self.newton(v, &w, leak);
            }
            let r = (self.force_continuous(&v, 0.0) - w).norm();
            if best.is_none_or(|(b, _)| r < b) {
                best = Some((r, v));
            }
            if r < 1e-6 {
                break;
            }
        }
        let v = best.map_or(Vector4::zeros(), |(_, v)| v);
        let reached = (self.force_continuous(&v, 0.0) - w).norm();
        let saturated = reached > 1e-3 && (0..4).any(|i| (v[i].abs() - reach[i]).abs() < 1e-9);
        Inverse {
            input: self.quantise(&v),
            saturated,
        }
    }

    /// The integer MANUAL_CONTROL whose RC pulse widths are nearest those of axis inputs `v`.
    fn quantise(&self, v: &Vector4<f64>) -> PilotInput {
        let g = self.gains;
        let rpy = 0.4 * g.gain;
        let thr = 0.8 * g.gain * g.throttle_gain;
        let nearest = |want_pwm: f64, scale: f64, base: f64, lo: i16, hi: i16| -> i16 {
            let guess = ((want_pwm - base) / scale).round() as i64;
            (guess - 4..=guess + 4)
                .map(|k| k.clamp(i64::from(lo), i64::from(hi)))
                .min_by(|&a, &b| {
                    let pa = (a as f64 * scale + base).trunc();
                    let pb = (b as f64 * scale + base).trunc();
                    ((pa - want_pwm).abs(), a.abs())
                        .partial_cmp(&((pb - want_pwm).abs(), b.abs()))
                        .unwrap_or(std::cmp::Ordering::Equal)
                })
                .unwrap_or(0) as i16
        };
        let pwm = |a: f64| 1500.0 + 400.0 * a;
        PilotInput {
            x: nearest(pwm(v[0]), rpy, 1500.0, -1000, 1000),
            y: nearest(pwm(v[1]), rpy, 1500.0, -1000, 1000),
            z: nearest(pwm(v[2]), thr, 1500.0 - 500.0 * thr, 0, 1000),
            r: nearest(pwm(v[3]), rpy, 1500.0, -1000, 1000),
        }
    }

    /// The largest error the pulse-width quantisation can leave on each of x, y, z, yaw for
    /// the thrusts `f` (N): `sum_i |B_ji| x 2 µs x dF_i/dpwm`, the slope taken at the larger of
    /// the two neighbouring table segments.
    pub fn quantisation_bound(&self, f: &DVector<f64>) -> BodyForce {
        let mut b = [0.0; 4];
        for (i, &t) in f.iter().enumerate() {
            let pwm = self.t200.pwm_for(t);
            let slope = self
                .t200
                .slope(pwm - 4.0)
                .max(self.t200.slope(pwm))
                .max(self.t200.slope(pwm + 4.0));
            for (k, row) in [0, 1, 2, 5].into_iter().enumerate() {
                b[k] += self.model.allocation[(row, i)].abs() * 2.0 * slope;
            }
        }
        BodyForce {
            x: b[0],
            y: b[1],
            z: b[2],
            yaw: b[3],
        }
    }
}

#[cfg(test)]
#[path = "chain_tests.rs"]
mod tests;
