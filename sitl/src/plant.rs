//! The simulated vehicle (pure: no clock, no I/O): Fossen's 6-DOF model of the paper's eq. (1),
//!
//! ```text
//! p_dot = R(q) v,   q_dot = q (x) [0, omega] / 2
//! M nu_dot = tau - C(nu) nu - D(nu) nu - g(R, z),    tau = B f
//! ```
//!
//! with `M = M_RB + M_A`, `C = C_RB + C_A`, `D = D_l + D_n(|nu|)` and `g` from weight, buoyancy,
//! r_g and r_b, all from [`rovbridge_core::model::VehicleModel`]. The attitude is a unit
//! quaternion (body -> NED), so no attitude is singular; Euler angles are only computed for
//! reporting ([`Plant::eta`]). With a hull height in the params file, the buoyancy scales with
//! the submerged part of the hull ([`VehicleModel::buoyancy_at`]): the free surface is z = 0 and
//! a positively buoyant vehicle floats there. The thrusts `f` are held constant between commands
//! (zero-order hold) and clamped to each thruster's limits. The integrator is a fixed-step
//! classical Runge-Kutta (RK4) on (p, q, nu), the quaternion renormalised after each step;
//! [`Plant::advance`] runs it at `[sitl] physics_hz`.

use nalgebra::{DVector, Quaternion, UnitQuaternion, Vector3, Vector6};
use rovbridge_core::control::{Stamp, StateSample};
use rovbridge_core::model::VehicleModel;
use rovbridge_core::params::{Params, ParamsError, SitlParams};
use std::time::Duration;

/// The integrated state: NED position (m), attitude quaternion (body -> NED, not necessarily
/// of unit norm inside an RK4 stage) and body velocity.
#[derive(Debug, Clone, Copy)]
struct State {
    p: Vector3<f64>,
    q: Quaternion<f64>,
    nu: Vector6<f64>,
}

impl State {
    /// `self + k h`, componentwise.
    fn add(&self, k: &State, h: f64) -> State {
        State {
            p: self.p + k.p * h,
            q: self.q + k.q * h,
            nu: self.nu + k.nu * h,
        }
    }
}

/// The vehicle's state, its thrusters' commands and its own clock.
#[derive(Debug, Clone)]
pub struct Plant {
    model: VehicleModel,
    state: State,
    /// Position and Euler angles of `state`, for reporting.
    eta: Vector6<f64>,
    thrusts: DVector<f64>,
    tau: Vector6<f64>,
    time: f64,
    physics_dt: f64,
}

impl Plant {
    /// A plant built from a parameter file, at the initial state of its `[sitl]` section, with
    /// every thruster off.
    pub fn new(params: &Params) -> Result<Self, ParamsError> {
        Ok(Self::from_model(params.model()?, &params.sitl))
    }

    /// A plant with a given model, at the initial state and physics rate of `sitl`.
    pub fn from_model(model: VehicleModel, sitl: &SitlParams) -> Self {
        let [x, y, z] = sitl.initial_position;
        let [phi, theta, psi] = sitl.initial_attitude;
        let n = model.thruster_count();
        let mut plant = Self {
            model,
            state: State {
                p: Vector3::zeros(),
                q: Quaternion::identity(),
                nu: Vector6::zeros(),
            },
            eta: Vector6::zeros(),
            thrusts: DVector::zeros(n),
            tau: Vector6::zeros(),
            time: 0.0,
            physics_dt: 1.0 / sitl.physics_hz,
        };
        plant.set_state(
            Vector6::new(x, y, z, phi, theta, psi),
            Vector6::from(sitl.initial_velocity),
        );
        plant
    }

    /// The vehicle model.
    pub fn model(&self) -> &VehicleModel {
        &self.model
    }

    /// eta = [x, y, z, roll, pitch, yaw]: NED position (m) and the Euler angles (rad, roll and
    /// yaw in (-pi, pi], pitch in [-pi/2, pi/2]) of the attitude quaternion, for reporting.
    pub fn eta(&self) -> &Vector6<f64> {
        &self.eta
    }

    /// The attitude, body (FRD) -> world (NED).
    pub fn attitude(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::new_normalize(self.state.q)
    }

    /// nu = [u, v, w, p, q, r]: body (FRD) velocity (m/s, rad/s).
    pub fn nu(&self) -> &Vector6<f64> {
        &self.state.nu
    }

    /// NED position (m).
    pub fn position(&self) -> Vector3<f64> {
        self.state.p
    }

    /// The thrusts in force (N), within each thruster's limits.
    pub fn thrusts(&self) -> &DVector<f64> {
        &self.thrusts
    }

    /// The body wrench the thrusters produce, `tau = B f` (N, N m).
    pub fn wrench(&self) -> &Vector6<f64> {
        &self.tau
    }

    /// Simulated time since the plant was built (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The integration step [`Plant::advance`] uses: `1 / physics_hz` (s).
    pub fn physics_dt(&self) -> f64 {
        self.physics_dt
    }

    /// Replaces the state from a position and Euler angles (zyx, as Fossen) and body velocity.
    pub fn set_state(&mut self, eta: Vector6<f64>, nu: Vector6<f64>) {
        let q = UnitQuaternion::from_euler_angles(eta[3], eta[4], eta[5]);
        self.set_pose(Vector3::new(eta[0], eta[1], eta[2]), q, nu);
    }

    /// Replaces the state from a position, an attitude and body velocity.
    pub fn set_pose(
        &mut self,
        position: Vector3<f64>,
        attitude: UnitQuaternion<f64>,
        nu: Vector6<f64>,
    ) {
        self.state = State {
            p: position,
            q: attitude.into_inner(),
            nu,
        };
        self.report();
    }

    fn report(&mut self) {
        let (phi, theta, psi) = self.attitude().euler_angles();
        let p = self.state.p;
        self.eta = Vector6::new(p.x, p.y, p.z, phi, theta, psi);
    }

    /// Sets the thrust of every thruster (N), clamped to `[-max_reverse, max_forward]`; a
    /// non-finite entry counts as 0. The thrusts stay in force until the next call.
    ///
    /// # Panics
    /// If `thrusts` does not have one entry per thruster.
    pub fn set_thrusts(&mut self, thrusts: &DVector<f64>) {
        let n = self.model.thruster_count();
        assert_eq!(
            thrusts.len(),
            n,
            "the plant has {n} thrusters, got {} thrusts",
            thrusts.len()
        );
        for i in 0..n {
            let f = if thrusts[i].is_finite() {
                thrusts[i]
            } else {
                0.0
            };
            self.thrusts[i] = f.clamp(-self.model.max_reverse[i], self.model.max_forward[i]);
        }
        self.tau = self.model.wrench(&self.thrusts);
    }

    /// The buoyancy (N) acting now: all of B when fully submerged, less near the surface.
    pub fn buoyancy(&self) -> f64 {
        self.buoyancy_of(&self.state)
    }

    fn buoyancy_of(&self, s: &State) -> f64 {
        let r = UnitQuaternion::new_normalize(s.q).to_rotation_matrix();
        let depth_of_cb = s.p.z + (r * self.model.r_b).z;
        self.model.buoyancy_at(depth_of_cb)
    }

    /// The state derivative under the thrusts in force.
    fn derivative(&self, s: &State) -> State {
        let m = &self.model;
        let r = UnitQuaternion::new_normalize(s.q)
            .to_rotation_matrix()
            .into_inner();
        let v = s.nu.fixed_rows::<3>(0);
        let w = s.nu.fixed_rows::<3>(3);
        let q_dot = s.q * Quaternion::new(0.0, w.x, w.y, w.z) * 0.5;
        let g = m.restoring_at(&r, self.buoyancy_of(s));
        let force = self.tau - m.coriolis(&s.nu) * s.nu - m.damping_force(&s.nu) - g;
        State {
            p: r * v,
            q: q_dot,
            nu: m.m_inv * force,
        }
    }

    /// One RK4 step of `dt` seconds (nothing happens if `dt` is not positive and finite).
    pub fn step(&mut self, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let s0 = self.state;
        let k1 = self.derivative(&s0);
        let k2 = self.derivative(&s0.add(&k1, dt / 2.0));
        let k3 = self.derivative(&s0.add(&k2, dt / 2.0));
        let k4 = self.derivative(&s0.add(&k3, dt));
        let mut s = s0
            .add(&k1, dt / 6.0)
            .add(&k2, dt / 3.0)
            .add(&k3, dt / 3.0)
            .add(&k4, dt / 6.0);
        s.q = UnitQuaternion::new_normalize(s.q).into_inner();
        self.state = s;
        self.report();
        self.time += dt;
    }

    /// Advances by `duration` in steps of [`Plant::physics_dt`]; a remainder shorter than one
    /// step is integrated as one shorter step, so that the plant lands exactly on `duration`.
    pub fn advance(&mut self, duration: Duration) {
        let end = self.time + duration.as_secs_f64();
        // Steps within a nanosecond of the end count as reaching it.
        while end - self.time > 1e-9 {
            let dt = self.physics_dt.min(end - self.time);
            self.step(dt);
        }
        self.time = self.time.max(end);
    }

    /// The state as the vehicle reports it, stamped with the plant's time (µs).
    pub fn sample(&self) -> StateSample {
        StateSample {
            stamp: Stamp((self.time * 1e6).round() as u64),
            eta: self.eta,
            nu: self.state.nu,
        }
    }

    /// Kinetic energy `nu^T M nu / 2` (J), rigid body plus added mass.
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.state.nu.dot(&(self.model.m * self.state.nu))
    }
}

#[cfg(test)]
#[path = "plant_tests.rs"]
mod tests;
