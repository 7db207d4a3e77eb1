//! The PD law `tau = sat(-k (eta_s - X_d) - alpha eta_dot_s) + g_bar(eta_s)` on x, y, z, yaw.

use super::StateSample;
use crate::axis::Axis;
use crate::model::{wrap_angle, VehicleModel};
use crate::params::Params;
use nalgebra::{DVector, Vector3, Vector6};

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
    model: VehicleModel,
}

impl PdLaw {
    /// Builds the law from validated parameters.
    pub fn new(params: &Params, model: VehicleModel) -> Self {
        let saturation = params.control.saturation_box(&model);
        Self {
            kp: params.control.kp,
            kd: params.control.kd,
            saturation,
            model,
        }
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
    pub fn pd_term(&self, sample: &StateSample, target: &Target) -> [f64; 4] {
        let e = target.error(&sample.eta);
        let eta_dot = sample.eta_dot();
        let mut tau = [0.0; 4];
        for axis in Axis::ALL {
            let i = axis.index();
            let sigma = -self.kp[i] * e[i] - self.kd[i] * eta_dot[axis.dof()];
            tau[i] = sigma.clamp(-self.saturation[i], self.saturation[i]);
        }
        tau
    }

    /// One control step: PD term, `F = J^T tau`, compensation, allocation.
    pub fn step(&self, sample: &StateSample, target: &Target) -> ThrustCommand {
        let tau = self.pd_term(sample, target);
        let (phi, theta, psi) = (sample.eta[3], sample.eta[4], sample.eta[5]);
        let r = crate::model::rotation(phi, theta, psi);
        let force = r.transpose() * Vector3::new(tau[0], tau[1], tau[2]);
        // J2^T [0, 0, tau_psi]: the yaw moment expressed in body moments.
        let (sf, cf) = phi.sin_cos();
        let ct = theta.cos();
        let moment = Vector3::new(0.0, sf / ct * tau[3], cf / ct * tau[3]);
        let mut g = self.model.restoring(&sample.eta);
        // Roll and pitch are passive: their restoring moments are left to act.
        g[3] = 0.0;
        g[4] = 0.0;
        let wrench = Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z) + g;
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
}
