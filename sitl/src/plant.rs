//! The simulated vehicle (pure: no clock, no I/O): Fossen's 6-DOF model of the paper's eq. (1),
//!
//! ```text
//! eta_dot = J(eta) nu
//! M nu_dot = tau - C(nu) nu - D(nu) nu - g(eta),    tau = B f
//! ```
//!
//! with `M = M_RB + M_A`, `C = C_RB + C_A`, `D = D_l + D_n(|nu|)` and `g` from weight, buoyancy,
//! r_g and r_b, all from [`rovbridge_core::model::VehicleModel`]. The thrusts `f` are held constant
//! between commands (zero-order hold) and clamped to each thruster's limits. The integrator is
//! a fixed-step classical Runge-Kutta (RK4); [`Plant::advance`] runs it at `[sitl] physics_hz`.
//!
//! Roll and yaw are kept wrapped to (-pi, pi]; pitch stays inside (-pi/2, pi/2) for any
//! passively stable ROV (Euler angles are singular at +-90 degrees of pitch).

use nalgebra::{DVector, Vector3, Vector6};
use rovbridge_core::control::{Stamp, StateSample};
use rovbridge_core::model::{kinematics, wrap_angle, VehicleModel};
use rovbridge_core::params::{Params, ParamsError, SitlParams};
use std::time::Duration;

/// The vehicle's state, its thrusters' commands and its own clock.
#[derive(Debug, Clone)]
pub struct Plant {
    model: VehicleModel,
    eta: Vector6<f64>,
    nu: Vector6<f64>,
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
        Self {
            model,
            eta: Vector6::new(x, y, z, wrap_angle(phi), theta, wrap_angle(psi)),
            nu: Vector6::from(sitl.initial_velocity),
            thrusts: DVector::zeros(n),
            tau: Vector6::zeros(),
            time: 0.0,
            physics_dt: 1.0 / sitl.physics_hz,
        }
    }

    /// The vehicle model.
    pub fn model(&self) -> &VehicleModel {
        &self.model
    }

    /// eta = [x, y, z, roll, pitch, yaw]: NED position (m) and Euler angles (rad).
    pub fn eta(&self) -> &Vector6<f64> {
        &self.eta
    }

    /// nu = [u, v, w, p, q, r]: body (FRD) velocity (m/s, rad/s).
    pub fn nu(&self) -> &Vector6<f64> {
        &self.nu
    }

    /// NED position (m).
    pub fn position(&self) -> Vector3<f64> {
        self.eta.fixed_rows::<3>(0).into_owned()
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

    /// Replaces the state (roll and yaw are wrapped to (-pi, pi]).
    pub fn set_state(&mut self, eta: Vector6<f64>, nu: Vector6<f64>) {
        self.eta = eta;
        self.eta[3] = wrap_angle(eta[3]);
        self.eta[5] = wrap_angle(eta[5]);
        self.nu = nu;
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

    /// The state derivative `(eta_dot, nu_dot)` at `(eta, nu)` under the thrusts in force.
    pub fn derivative(
        &self,
        eta: &Vector6<f64>,
        nu: &Vector6<f64>,
    ) -> (Vector6<f64>, Vector6<f64>) {
        let m = &self.model;
        let eta_dot = kinematics(eta) * nu;
        let force = self.tau - m.coriolis(nu) * nu - m.damping_force(nu) - m.restoring(eta);
        (eta_dot, m.m_inv * force)
    }

    /// One RK4 step of `dt` seconds (nothing happens if `dt` is not positive and finite).
    pub fn step(&mut self, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let (e0, n0) = (self.eta, self.nu);
        let (k1e, k1n) = self.derivative(&e0, &n0);
        let (k2e, k2n) = self.derivative(&(e0 + k1e * (dt / 2.0)), &(n0 + k1n * (dt / 2.0)));
        let (k3e, k3n) = self.derivative(&(e0 + k2e * (dt / 2.0)), &(n0 + k2n * (dt / 2.0)));
        let (k4e, k4n) = self.derivative(&(e0 + k3e * dt), &(n0 + k3n * dt));
        let eta = e0 + (k1e + k2e * 2.0 + k3e * 2.0 + k4e) * (dt / 6.0);
        let nu = n0 + (k1n + k2n * 2.0 + k3n * 2.0 + k4n) * (dt / 6.0);
        self.set_state(eta, nu);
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
            nu: self.nu,
        }
    }

    /// Kinetic energy `nu^T M nu / 2` (J), rigid body plus added mass.
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.nu.dot(&(self.model.m * self.nu))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rovbridge_core::axis::Axis;
    use std::f64::consts::FRAC_PI_2;

    fn params() -> Params {
        Params::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../params/bluerov2.toml"
        ))
        .unwrap()
    }

    /// The BlueROV2 made neutrally buoyant (W = B), still righted by its centre of gravity
    /// below its centre of buoyancy.
    fn neutral() -> Plant {
        let mut p = params();
        p.vehicle.buoyancy = p.vehicle.weight;
        Plant::new(&p).unwrap()
    }

    /// The BlueROV2 with no hydrostatics at all (W = B, both acting at the origin): pure surge
    /// is then decoupled from every other axis.
    fn decoupled() -> Plant {
        let mut p = params();
        p.vehicle.buoyancy = p.vehicle.weight;
        p.vehicle.cog = [0.0; 3];
        p.vehicle.cob = [0.0; 3];
        Plant::new(&p).unwrap()
    }

    /// Kinetic plus potential energy (J) of the neutral vehicle: the righting moment of weight
    /// W at r_g below the centre of buoyancy derives from `W z_g (1 - cos(phi) cos(theta))`.
    fn energy(plant: &Plant) -> f64 {
        let m = plant.model();
        let arm = m.r_g.z - m.r_b.z;
        let (phi, theta) = (plant.eta()[3], plant.eta()[4]);
        plant.kinetic_energy() + m.weight * arm * (1.0 - phi.cos() * theta.cos())
    }

    /// Thrusts that produce `wrench` on the controlled axes.
    fn thrusts_for(plant: &Plant, wrench: Vector6<f64>) -> DVector<f64> {
        let f = plant.model().allocate(&wrench);
        let got = plant.model().wrench(&f);
        for i in Axis::ALL.map(Axis::dof) {
            assert!((got[i] - wrench[i]).abs() < 1e-9, "{got} vs {wrench}");
        }
        f
    }

    #[test]
    fn unforced_neutral_vehicle_loses_energy_at_every_step() {
        let mut plant = neutral();
        assert!(plant.model().restoring(plant.eta()).norm() < 1e-12);
        plant.set_state(
            Vector6::new(0.0, 0.0, 5.0, 0.3, -0.2, 0.3),
            Vector6::new(0.8, -0.4, 0.3, 0.5, -0.4, 0.6),
        );
        let e0 = energy(&plant);
        let mut last = e0;
        for _ in 0..30_000 {
            plant.step(1e-3);
            let e = energy(&plant);
            assert!(e <= last + 1e-12, "energy grew from {last} to {e}");
            last = e;
        }
        assert!(last < 1e-3 * e0, "{last} of {e0} J left after 30 s");
        assert!(plant.nu().norm() < 0.02, "{}", plant.nu());
    }

    #[test]
    fn constant_surge_thrust_reaches_the_damping_terminal_velocity() {
        let mut plant = decoupled();
        // The four horizontal thrusters pushing forward in pairs: the sway force and every
        // moment cancel exactly, so nothing perturbs the pure surge (open loop, the Munk
        // moments would amplify even rounding noise into pitch and yaw; see below).
        let a = 20.0 / (4.0 * plant.model().allocation[(0, 2)]);
        let f = DVector::from_vec(vec![-a, -a, a, a, 0.0, 0.0]);
        let w = plant.model().wrench(&f);
        assert!(w.iter().skip(1).all(|&x| x == 0.0), "{w}");
        let force = w[0];
        plant.set_thrusts(&f);
        plant.advance(Duration::from_secs(30));
        // lambda u + c u^2 = F, lambda = -X_u, c = -X_uu.
        let (lambda, c) = plant.model().axis_damping()[0];
        let expect = (-lambda + (lambda * lambda + 4.0 * c * force).sqrt()) / (2.0 * c);
        let u = plant.nu()[0];
        assert!((u - expect).abs() < 1e-9, "u = {u}, expected {expect}");
        assert!(
            plant.nu().iter().skip(1).all(|&x| x == 0.0),
            "{}",
            plant.nu()
        );
        assert!(plant.eta()[0] > 25.0, "{}", plant.eta());
    }

    /// Largest |pitch| (rad) over `secs` seconds of constant surge force `force` (N).
    fn worst_pitch_under_surge(force: f64, secs: u64) -> f64 {
        let mut plant = neutral();
        let f = thrusts_for(&plant, Vector6::new(force, 0.0, 0.0, 0.0, 0.0, 0.0));
        plant.set_thrusts(&f);
        let mut worst = 0.0f64;
        for _ in 0..secs * 10 {
            plant.advance(Duration::from_millis(100));
            worst = worst.max(plant.eta()[4].abs());
        }
        worst
    }

    #[test]
    fn pitch_diverges_above_the_munk_critical_speed() {
        // Moving forward, the added-mass Coriolis term gives the pitch moment
        // (Z_wdot - X_udot) u w (the Munk moment), against the righting moment W z_g sin(theta):
        // level flight is unstable above u_c = sqrt(W z_g / (|Z_wdot| - |X_udot|)), about
        // 0.5 m/s for this set. 5 N gives 0.43 m/s, 20 N would give 0.94 m/s.
        let m = neutral().model().clone();
        let u_c = (m.weight * m.r_g.z / (m.m_a[(2, 2)] - m.m_a[(0, 0)])).sqrt();
        assert!((0.45..0.55).contains(&u_c), "{u_c}");
        assert!(worst_pitch_under_surge(5.0, 10) < 0.05);
        assert!(worst_pitch_under_surge(20.0, 10) > 0.5);
    }

    #[test]
    fn positively_buoyant_vehicle_rises_without_thrust() {
        let mut plant = Plant::new(&params()).unwrap();
        plant.advance(Duration::from_secs(30));
        // B - W = 2 N upwards against lambda w + c w^2 in heave.
        let (lambda, c) = plant.model().axis_damping()[2];
        let lift = plant.model().buoyancy - plant.model().weight;
        let rise = (-lambda + (lambda * lambda + 4.0 * c * lift).sqrt()) / (2.0 * c);
        assert!(
            plant.eta()[2] < -0.9 * rise * 30.0,
            "z = {}",
            plant.eta()[2]
        );
        assert!((plant.nu()[2] + rise).abs() < 1e-6, "w = {}", plant.nu()[2]);
        // It stays level: the centre of gravity is below the centre of buoyancy.
        assert!(plant.eta()[3].abs() < 1e-9 && plant.eta()[4].abs() < 1e-9);
    }

    #[test]
    fn surge_follows_the_heading_in_the_world() {
        for (psi, dir) in [
            (FRAC_PI_2, Vector3::new(0.0, 1.0, 0.0)),
            (std::f64::consts::PI, Vector3::new(-1.0, 0.0, 0.0)),
            (-FRAC_PI_2 / 2.0, Vector3::new(1.0, -1.0, 0.0).normalize()),
        ] {
            let mut plant = neutral();
            plant.set_state(Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, psi), Vector6::zeros());
            let f = thrusts_for(&plant, Vector6::new(5.0, 0.0, 0.0, 0.0, 0.0, 0.0));
            plant.set_thrusts(&f);
            plant.advance(Duration::from_secs(5));
            let p = plant.position();
            let horizontal = Vector3::new(p.x, p.y, 0.0);
            assert!(horizontal.norm() > 1.0, "{p}");
            assert!(
                (horizontal.normalize() - dir).norm() < 1e-6,
                "yaw {psi}: moved {p}"
            );
            // Only the pitch transient (thrust above the centre of gravity) moves it in z.
            assert!(p.z.abs() < 0.05, "{p}");
            assert!((plant.eta()[5] - psi).abs() < 1e-9);
        }
    }

    #[test]
    fn yaw_moment_turns_the_vehicle_and_the_forward_axis_with_it() {
        let mut plant = neutral();
        let moment = 0.5;
        let f = thrusts_for(&plant, Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, moment));
        plant.set_thrusts(&f);
        plant.advance(Duration::from_secs(2));
        // Positive N turns clockwise seen from above (FRD / NED): yaw grows, and the rate
        // settles where lambda r + c r^2 = N.
        let (lambda, c) = plant.model().axis_damping()[3];
        let r = (-lambda + (lambda * lambda + 4.0 * c * moment).sqrt()) / (2.0 * c);
        assert!((plant.nu()[5] - r).abs() < 1e-3, "r = {}", plant.nu()[5]);
        assert!(plant.eta()[5] > 0.8, "yaw {}", plant.eta()[5]);
        // Coast until the turn has nearly stopped, then push forward with no moment: the
        // vehicle moves along its new heading, not along north.
        plant.set_thrusts(&DVector::zeros(f.len()));
        plant.advance(Duration::from_secs(10));
        let psi0 = plant.eta()[5];
        let f = thrusts_for(&plant, Vector6::new(5.0, 0.0, 0.0, 0.0, 0.0, 0.0));
        plant.set_thrusts(&f);
        let start = plant.position();
        plant.advance(Duration::from_secs(2));
        let moved = plant.position() - start;
        let course = moved.y.atan2(moved.x);
        let psi1 = plant.eta()[5];
        assert!(moved.norm() > 0.3, "{moved}");
        assert!(
            course > psi0.min(psi1) - 0.01 && course < psi0.max(psi1) + 0.01,
            "course {course}, heading from {psi0} to {psi1}"
        );
    }

    #[test]
    fn surging_vehicle_is_directionally_unstable_in_yaw() {
        // The Munk moment (Y_vdot - X_udot) u v beats the tiny yaw damping N_r at any useful
        // speed: open loop, a heading error of 1 mrad grows while the vehicle surges.
        let mut plant = neutral();
        plant.set_state(
            Vector6::zeros(),
            Vector6::new(0.4, 0.0, 0.0, 0.0, 0.0, 1e-3),
        );
        let f = thrusts_for(&plant, Vector6::new(5.0, 0.0, 0.0, 0.0, 0.0, 0.0));
        plant.set_thrusts(&f);
        plant.advance(Duration::from_secs(5));
        assert!(plant.eta()[5].abs() > 0.1, "yaw {}", plant.eta()[5]);
    }

    /// The state after 4 s of a manoeuvre on every axis, integrated at `dt`; `smooth` drops the
    /// quadratic damping, whose `|nu|` is not differentiable where a velocity changes sign.
    fn manoeuvre(dt: f64, smooth: bool) -> (Vector6<f64>, Vector6<f64>) {
        let mut p = params();
        if smooth {
            p.vehicle.quadratic_damping = [0.0; 6];
        }
        let mut plant = Plant::new(&p).unwrap();
        plant.set_state(
            Vector6::new(1.0, -2.0, 3.0, 0.2, -0.1, 2.5),
            Vector6::new(0.5, 0.3, -0.2, 0.4, 0.3, -0.5),
        );
        let f = thrusts_for(&plant, Vector6::new(15.0, -10.0, 8.0, 0.0, 0.0, 1.0));
        plant.set_thrusts(&f);
        let n = (4.0 / dt).round() as usize;
        for _ in 0..n {
            plant.step(dt);
        }
        (*plant.eta(), *plant.nu())
    }

    #[test]
    fn rk4_converges_as_the_step_is_halved() {
        let (e1, n1) = manoeuvre(1e-3, false);
        let (e2, n2) = manoeuvre(5e-4, false);
        let diff = (e1 - e2).norm() + (n1 - n2).norm();
        assert!(diff < 1e-9, "halving 1 ms changed the state by {diff}");
        // Fourth order on the smooth model: halving the step divides the error by about 16.
        let (er, nr) = manoeuvre(1e-4, true);
        let err = |(e, n): (Vector6<f64>, Vector6<f64>)| (e - er).norm() + (n - nr).norm();
        let coarse = err(manoeuvre(2.5e-3, true));
        let fine = err(manoeuvre(1.25e-3, true));
        let ratio = coarse / fine;
        assert!(
            (12.0..20.0).contains(&ratio),
            "error {coarse} at 2.5 ms, {fine} at 1.25 ms (ratio {ratio}): not fourth order"
        );
    }

    #[test]
    fn thrusts_are_clamped_and_sanitised() {
        let mut plant = neutral();
        let n = plant.model().thruster_count();
        let mut f = DVector::from_element(n, 1000.0);
        f[1] = -1000.0;
        f[2] = f64::NAN;
        plant.set_thrusts(&f);
        let t = plant.thrusts();
        assert_eq!(t[0], plant.model().max_forward[0]);
        assert_eq!(t[1], -plant.model().max_reverse[1]);
        assert_eq!(t[2], 0.0);
        assert_eq!(*plant.wrench(), plant.model().wrench(t));
    }

    #[test]
    fn advance_lands_on_the_duration_and_stamps_in_microseconds() {
        let mut plant = neutral();
        plant.advance(Duration::from_micros(2_500_250));
        assert!((plant.time() - 2.50025).abs() < 1e-12);
        assert_eq!(plant.sample().stamp, Stamp(2_500_250));
    }
}
