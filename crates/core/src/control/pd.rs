//! The PD law `tau = sat(-k (eta_s - X_d) - alpha eta_dot_s) + g_bar(eta_s)` on x, y, z, yaw,
//! and the attitude stabiliser that holds roll and pitch at 0 (as ArduSub does) on each axis
//! the thrusters can turn, through the same allocation. World-frame forces and the yaw moment
//! reach the body through the rotation matrix (`R^T [0, 0, tau_yaw]`), never through Euler-rate
//! terms, so nothing is singular at any attitude.

use super::StateSample;
use crate::axis::Axis;
use crate::model::{wrap_angle, VehicleModel};
use crate::params::{AttitudeParams, Params};
use nalgebra::{DVector, Vector2, Vector3, Vector6};

/// A position target: NED position (m) and yaw (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    /// x, y, z in the local NED frame (m).
    pub position: Vector3<f64>,
    /// Heading (rad).
    pub yaw: f64,
}

impl Target {
    /// The controlled coordinates [x, y, z, yaw] of the target.
    pub fn axes(&self) -> [f64; 4] {
        [self.position.x, self.position.y, self.position.z, self.yaw]
    }

    /// Error of a state against this target on x, y, z, yaw (yaw wrapped to (-pi, pi]).
    pub fn error(&self, eta: &Vector6<f64>) -> [f64; 4] {
        [
            eta[0] - self.position.x,
            eta[1] - self.position.y,
            eta[2] - self.position.z,
            wrap_angle(eta[5] - self.yaw),
        ]
    }
}

/// The output of one control step.
#[derive(Debug, Clone, PartialEq)]
pub struct ThrustCommand {
    /// The saturated PD term in the world frame on x, y, z (N) and yaw (N m).
    pub tau: [f64; 4],
    /// Body wrench requested from the thrusters, compensation included.
    pub wrench: Vector6<f64>,
    /// Thrust per thruster (N), within each thruster's limits.
    pub thrusts: DVector<f64>,
}

/// The delayed saturated PD law with gravity/buoyancy compensation and thruster allocation.
#[derive(Debug, Clone)]
pub struct PdLaw {
    kp: [f64; 4],
    kd: [f64; 4],
    saturation: [f64; 4],
    attitude: AttitudeParams,
    /// Whether roll and pitch can be turned by the thrusters (the stabiliser acts there).
    stabilised: [bool; 2],
    /// Which of x (surge), y (sway), z, yaw the thrusters can push ([`VehicleModel::actuated`]).
    actuated: [bool; 4],
    model: VehicleModel,
}

/// The tilt of the body from level as a body-frame rotation vector on roll and pitch (rad):
/// the axis `e_z x g` (g = world down seen in the body) times the angle between body z and
/// world down. It equals (roll, pitch) for small angles and stays defined at any attitude.
pub fn tilt(eta: &Vector6<f64>) -> Vector2<f64> {
    let r = crate::model::rotation(eta[3], eta[4], eta[5]);
    let g = r.transpose() * Vector3::z();
    let axis = Vector2::new(g.y, -g.x);
    let s = axis.norm();
    let angle = s.atan2(g.z);
    if s < 1e-12 {
        // Level (or upside down about an undefined axis): roll about x.
        Vector2::new(angle, 0.0)
    } else {
        axis * (angle / s)
    }
}

impl PdLaw {
    /// Builds the law from validated parameters.
    pub fn new(params: &Params, model: VehicleModel) -> Self {
        let saturation = params.control.saturation_box(&model);
        Self {
            kp: params.control.kp,
            kd: params.control.kd,
            saturation,
            attitude: params.control.attitude.clone(),
            stabilised: model.stabilised(),
            actuated: model.actuated(),
            model,
        }
    }

    /// The gains in force: (k, alpha) on x, y, z, yaw.
    pub fn gains(&self) -> ([f64; 4], [f64; 4]) {
        (self.kp, self.kd)
    }

    /// The saturation box in force (x, y, z in N, yaw in N m).
    pub fn saturation(&self) -> [f64; 4] {
        self.saturation
    }

    /// The vehicle model the law allocates with.
    pub fn model(&self) -> &VehicleModel {
        &self.model
    }

    /// The saturated PD term `sat(-k e - alpha eta_dot)` on x, y, z, yaw (world frame).
    ///
    /// Where the thrusters cannot push one of surge and sway (an underactuated vehicle), the
    /// horizontal term acts along the body axis they can push, seen in the world: with `h` that
    /// axis's world direction at the current heading, `sat(-k (e . h) - alpha (v . h)) h`, and
    /// nothing across it (as ArduSub's SIMPLEROV frames drop the lateral command,
    /// libraries/AP_Motors/AP_Motors6DOF.cpp). An axis that is not actuated gets 0.
    pub fn pd_term(&self, sample: &StateSample, target: &Target) -> [f64; 4] {
        let e = target.error(&sample.eta);
        let eta_dot = sample.eta_dot();
        let mut tau = [0.0; 4];
        let sat = |i: usize, err: f64, rate: f64| {
            (-self.kp[i] * err - self.kd[i] * rate).clamp(-self.saturation[i], self.saturation[i])
        };
        for axis in Axis::ALL {
            let i = axis.index();
            if self.actuated[i] {
                tau[i] = sat(i, e[i], eta_dot[axis.dof()]);
            }
        }
        if !(self.actuated[0] && self.actuated[1]) {
            let (s, c) = sample.eta[5].sin_cos();
            // World directions of body x (surge) and body y (sway) at the heading.
            let dirs = [(c, s), (-s, c)];
            tau[0] = 0.0;
            tau[1] = 0.0;
            for (i, (hx, hy)) in dirs.into_iter().enumerate() {
                if self.actuated[i] {
                    let f = sat(i, e[0] * hx + e[1] * hy, eta_dot[0] * hx + eta_dot[1] * hy);
                    tau[0] += f * hx;
                    tau[1] += f * hy;
                }
            }
        }
        tau
    }

    /// The stabiliser's body moments on roll and pitch (N m): `sat(-kp tilt - kd rate)` where
    /// the thrusters can turn that axis, 0 elsewhere.
    pub fn stabiliser(&self, sample: &StateSample) -> [f64; 2] {
        let tilt = tilt(&sample.eta);
        let a = &self.attitude;
        [0, 1].map(|k| {
            if !self.stabilised[k] {
                return 0.0;
            }
            let m = -a.kp[k] * tilt[k] - a.kd[k] * sample.nu[3 + k];
            m.clamp(-a.limit[k], a.limit[k])
        })
    }

    /// One control step: PD term, `F = R^T tau` and the yaw moment `R^T [0, 0, tau_yaw]`,
    /// the stabiliser's roll and pitch moments, compensation, allocation.
    pub fn step(&self, sample: &StateSample, target: &Target) -> ThrustCommand {
        self.step_axes(sample, target, [true; 4], &Vector6::zeros())
    }

    /// [`Self::step`] on the axes in `flown` only (x, y, z, yaw), with the pilot's body wrench
    /// `pilot` (surge, sway, heave forces, roll, pitch, yaw moments) added: the PD term is 0
    /// on an axis not flown, the compensation of the weight and buoyancy is added only when z
    /// is flown (and the yaw restoring moment when yaw is), and the stabiliser always acts.
    /// ArduSub's ALT_HOLD likewise flies depth and heading and passes the forward and lateral
    /// sticks through (`ArduSub/mode_althold.cpp`).
    pub fn step_axes(
        &self,
        sample: &StateSample,
        target: &Target,
        flown: [bool; 4],
        pilot: &Vector6<f64>,
    ) -> ThrustCommand {
        let mut tau = self.pd_term(sample, target);
        for (t, f) in tau.iter_mut().zip(flown) {
            if !f {
                *t = 0.0;
            }
        }
        let (phi, theta, psi) = (sample.eta[3], sample.eta[4], sample.eta[5]);
        let rt = crate::model::rotation(phi, theta, psi).transpose();
        let force = rt * Vector3::new(tau[0], tau[1], tau[2]);
        let [roll, pitch] = self.stabiliser(sample);
        let moment = rt * Vector3::new(0.0, 0.0, tau[3]) + Vector3::new(roll, pitch, 0.0);
        let mut g = self.model.restoring(&sample.eta);
        // The stabiliser holds roll and pitch; their restoring moments are left to act.
        g[3] = 0.0;
        g[4] = 0.0;
        if !flown[2] {
            g[0] = 0.0;
            g[1] = 0.0;
            g[2] = 0.0;
        }
        if !flown[3] {
            g[5] = 0.0;
        }
        let wrench =
            Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z) + g + pilot;
        let thrusts = self.model.allocate(&wrench);
        ThrustCommand {
            tau,
            wrench,
            thrusts,
        }
    }

    /// A command with every thruster off (disarmed, manual, failsafe).
    pub fn idle(&self) -> ThrustCommand {
        ThrustCommand {
            tau: [0.0; 4],
            wrench: Vector6::zeros(),
            thrusts: DVector::zeros(self.model.thruster_count()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Stamp;

    fn law() -> PdLaw {
        let p = Params::load(crate::params::repo_file("bluerov2.toml")).unwrap();
        let m = p.model().unwrap();
        PdLaw::new(&p, m)
    }

    fn at_rest(eta: Vector6<f64>) -> StateSample {
        StateSample {
            stamp: Stamp(0),
            eta,
            nu: Vector6::zeros(),
        }
    }

    #[test]
    fn far_target_saturates_every_axis_towards_it() {
        let l = law();
        let t = Target {
            position: Vector3::new(100.0, -100.0, 50.0),
            yaw: 3.0,
        };
        let tau = l.pd_term(&at_rest(Vector6::zeros()), &t);
        let s = l.saturation();
        assert_eq!(tau, [s[0], -s[1], s[2], s[3]]);
    }

    #[test]
    fn yaw_error_takes_the_short_way_round() {
        let l = law();
        let mut eta = Vector6::zeros();
        eta[5] = 3.0;
        let t = Target {
            position: Vector3::zeros(),
            yaw: -3.0,
        };
        // From 3.0 to -3.0 rad the short way is +0.28 rad: a positive moment.
        assert!(l.pd_term(&at_rest(eta), &t)[3] > 0.0);
    }

    #[test]
    fn at_target_only_the_compensation_remains() {
        let l = law();
        let t = Target {
            position: Vector3::new(1.0, 2.0, 3.0),
            yaw: 0.5,
        };
        let mut eta = Vector6::zeros();
        eta[0] = 1.0;
        eta[1] = 2.0;
        eta[2] = 3.0;
        eta[5] = 0.5;
        let cmd = l.step(&at_rest(eta), &t);
        assert_eq!(cmd.tau, [0.0; 4]);
        let w = l.model().wrench(&cmd.thrusts);
        assert!(
            (w[2] - 2.0).abs() < 1e-9,
            "holds 2 N down against buoyancy: {w}"
        );
        assert!(w[0].abs() < 1e-9 && w[1].abs() < 1e-9 && w[5].abs() < 1e-9);
    }

    #[test]
    fn world_force_is_rotated_into_the_body() {
        let l = law();
        let mut eta = Vector6::zeros();
        eta[5] = std::f64::consts::FRAC_PI_2; // facing east
        let t = Target {
            position: Vector3::new(0.0, 0.1, 0.0),
            yaw: eta[5],
        };
        let cmd = l.step(&at_rest(eta), &t);
        // Target east = straight ahead: surge force, no sway.
        assert!(
            cmd.wrench[0] > 1.0 && cmd.wrench[1].abs() < 1e-9,
            "{}",
            cmd.wrench
        );
    }

    #[test]
    fn stabiliser_rights_roll_but_not_pitch_on_the_six_thruster_frame() {
        let l = law();
        assert_eq!(l.model().stabilised(), [true, false]);
        let mut eta = Vector6::zeros();
        eta[3] = 0.2;
        eta[4] = 0.1;
        let [roll, pitch] = l.stabiliser(&at_rest(eta));
        // Rolled to starboard: a moment to port, within the reserve; pitch cannot be turned.
        assert!(roll < 0.0 && roll >= -l.attitude.limit[0], "{roll}");
        assert_eq!(pitch, 0.0);
        let cmd = l.step(&at_rest(eta), &hold(&eta));
        let w = l.model().wrench(&cmd.thrusts);
        assert!((w[3] - roll).abs() < 1e-9, "{w}");
    }

    #[test]
    fn tilt_is_roll_and_pitch_when_small_and_defined_at_ninety_degrees() {
        let mut eta = Vector6::zeros();
        eta[3] = 0.01;
        eta[4] = -0.02;
        eta[5] = 2.0;
        let t = tilt(&eta);
        assert!(
            (t[0] - 0.01).abs() < 1e-5 && (t[1] + 0.02).abs() < 1e-5,
            "{t}"
        );
        eta[3] = 0.0;
        eta[4] = std::f64::consts::FRAC_PI_2;
        let t = tilt(&eta);
        assert!((t[1] - std::f64::consts::FRAC_PI_2).abs() < 1e-9 && t[0].abs() < 1e-9);
    }

    #[test]
    fn yaw_moment_is_about_the_vertical_at_any_pitch() {
        let l = law();
        let mut eta = Vector6::zeros();
        eta[4] = 1.5; // near 90 degrees: the Euler map 1/cos(theta) would be 14x
        let t = Target {
            position: Vector3::zeros(),
            yaw: 0.5,
        };
        let cmd = l.step(&at_rest(eta), &t);
        let r = crate::model::rotation(0.0, 1.5, 0.0);
        let world = r * cmd.wrench.fixed_rows::<3>(3);
        assert!((world.z - cmd.tau[3]).abs() < 1e-9, "{world}");
        assert!(cmd.wrench.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn without_sway_the_horizontal_force_is_along_the_heading_only() {
        let p = Params::load(crate::params::repo_file("videoray-pro3.toml")).unwrap();
        let l = PdLaw::new(&p, p.model().unwrap());
        let mut eta = Vector6::zeros();
        eta[2] = 2.0;
        eta[5] = std::f64::consts::FRAC_PI_2; // facing east
        let at = |x: f64, y: f64| Target {
            position: Vector3::new(x, y, 2.0),
            yaw: eta[5],
        };
        // Ahead (east): the saturated surge force along the heading, nothing across.
        let ahead = l.pd_term(&at_rest(eta), &at(0.0, 1.0));
        assert!(ahead[0].abs() < 1e-12 && (ahead[1] - l.saturation()[0]).abs() < 1e-12);
        let cmd = l.step(&at_rest(eta), &at(0.0, 1.0));
        let w = l.model().wrench(&cmd.thrusts);
        assert!(w[0] > 1.0 && w[1].abs() < 1e-9, "{w}");
        // Abeam (north): no horizontal force at all; the y gains are never used.
        let abeam = l.pd_term(&at_rest(eta), &at(1.0, 0.0));
        assert!(
            abeam[0].abs() < 1e-12 && abeam[1].abs() < 1e-12,
            "{abeam:?}"
        );
    }

    fn hold(eta: &Vector6<f64>) -> Target {
        Target {
            position: Vector3::new(eta[0], eta[1], eta[2]),
            yaw: eta[5],
        }
    }
}
