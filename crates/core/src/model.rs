//! The vehicle model built from the parameter file (pure): Fossen's matrices, the thruster
//! allocation, and the saturation box the thrusters can deliver at every heading.
//!
//! Used by the control law (allocation, gravity compensation), the certificate (per-axis bounds)
//! and the SITL plant (the full 6-DOF dynamics).

use crate::axis::Axis;
use crate::params::{ParamsError, ThrusterParams, VehicleParams};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3, Vector6};

/// Skew-symmetric cross-product matrix: `skew(a) b = a x b`.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Rotation body (FRD) -> world (NED) from roll, pitch, yaw (zyx convention): Fossen's J1.
pub fn rotation(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    Matrix3::new(
        cp * ct,
        -sp * cf + cp * st * sf,
        sp * sf + cp * cf * st,
        sp * ct,
        cp * cf + sf * st * sp,
        -cp * sf + st * sp * cf,
        -st,
        ct * sf,
        ct * cf,
    )
}

/// Euler-angle rate transform (body rates -> Euler angle rates): Fossen's J2.
/// Singular at theta = +-90 degrees, which a passive-pitch ROV does not reach.
pub fn euler_rate_transform(phi: f64, theta: f64) -> Matrix3<f64> {
    let (sf, cf) = phi.sin_cos();
    let (tt, ct) = (theta.tan(), theta.cos());
    Matrix3::new(1.0, sf * tt, cf * tt, 0.0, cf, -sf, 0.0, sf / ct, cf / ct)
}

/// The full kinematic transform J(eta) = diag(J1, J2).
pub fn kinematics(eta: &Vector6<f64>) -> Matrix6<f64> {
    let mut j = Matrix6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&rotation(eta[3], eta[4], eta[5]));
    j.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&euler_rate_transform(eta[3], eta[4]));
    j
}

/// The velocity in the world frame, `[R v; R omega]` with R the rotation body -> NED: linear
/// (m/s) and angular (rad/s) velocity in NED. No Euler-rate transform, so no singularity at
/// 90 degrees of pitch; the last entry is the rate of turn about the vertical, the yaw rate at
/// level attitude.
pub fn world_velocity(eta: &Vector6<f64>, nu: &Vector6<f64>) -> Vector6<f64> {
    let r = rotation(eta[3], eta[4], eta[5]);
    let v = r * nu.fixed_rows::<3>(0);
    let w = r * nu.fixed_rows::<3>(3);
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// Fossen's model of one vehicle plus its thrusters.
#[derive(Debug, Clone)]
pub struct VehicleModel {
    /// Rigid-body inertia M_RB.
    pub m_rb: Matrix6<f64>,
    /// Added mass M_A (positive semi-definite).
    pub m_a: Matrix6<f64>,
    /// Total inertia M = M_RB + M_A.
    pub m: Matrix6<f64>,
    /// M^-1, precomputed for the integrator.
    pub m_inv: Matrix6<f64>,
    /// Linear damping D_l (positive semi-definite, diagonal).
    pub d_lin: Vector6<f64>,
    /// Quadratic damping magnitudes (positive): D_n(nu) = diag(d_quad .* |nu|).
    pub d_quad: Vector6<f64>,
    /// Weight W (N).
    pub weight: f64,
    /// Buoyancy B (N).
    pub buoyancy: f64,
    /// Centre of gravity (m, FRD).
    pub r_g: Vector3<f64>,
    /// Centre of buoyancy (m, FRD).
    pub r_b: Vector3<f64>,
    /// Allocation matrix (6 x n): body wrench = `allocation * thrusts`.
    pub allocation: DMatrix<f64>,
    /// Least-squares (minimum-norm) inverse of the allocation (n x 6).
    pub allocation_pinv: DMatrix<f64>,
    /// Largest forward thrust per thruster (N).
    pub max_forward: DVector<f64>,
    /// Largest reverse thrust per thruster, positive (N).
    pub max_reverse: DVector<f64>,
    /// Height of the hull box centred on the centre of buoyancy (m); `None`: no free surface.
    pub hull_height: Option<f64>,
}

/// Headings checked when testing a world-frame box against the thrusters (every 0.25 degree).
const HEADING_STEPS: usize = 1440;

impl VehicleModel {
    /// Builds the model of a vehicle and its thrusters and checks that the thrusters can be
    /// allocated. [`Params::model`] also checks the saturation box against it.
    ///
    /// [`Params::model`]: crate::params::Params::model
    pub fn new(v: &VehicleParams, thrusters: &[ThrusterParams]) -> Result<Self, ParamsError> {
        let r_g = Vector3::from(v.cog);
        let mut m_rb = Matrix6::zeros();
        m_rb.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * v.mass));
        m_rb.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-v.mass * skew(&r_g)));
        m_rb.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&(v.mass * skew(&r_g)));
        m_rb.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&Matrix3::from_diagonal(&Vector3::from(v.inertia)));
        let m_a = Matrix6::from_diagonal(&-Vector6::from(v.added_mass));
        let m = m_rb + m_a;
        let m_inv = m
            .try_inverse()
            .ok_or_else(|| ParamsError::invalid("vehicle", "inertia matrix M is singular"))?;

        let n = thrusters.len();
        let mut allocation = DMatrix::zeros(6, n);
        let mut max_forward = DVector::zeros(n);
        let mut max_reverse = DVector::zeros(n);
        for (i, t) in thrusters.iter().enumerate() {
            let d = Vector3::from(t.direction);
            let r = Vector3::from(t.position);
            let moment = r.cross(&d);
            for k in 0..3 {
                allocation[(k, i)] = d[k];
                allocation[(k + 3, i)] = moment[k];
            }
            max_forward[i] = t.max_forward;
            max_reverse[i] = t.max_reverse;
        }
        let allocation_pinv = allocation
            .clone()
            .pseudo_inverse(1e-9)
            .map_err(|e| ParamsError::invalid("thrusters", format!("allocation failed: {e}")))?;
        let model = Self {
            m_rb,
            m_a,
            m,
            m_inv,
            d_lin: -Vector6::from(v.linear_damping),
            d_quad: -Vector6::from(v.quadratic_damping),
            weight: v.weight,
            buoyancy: v.buoyancy,
            r_g,
            r_b: Vector3::from(v.cob),
            allocation,
            allocation_pinv,
            max_forward,
            max_reverse,
            hull_height: v.hull_height,
        };
        // An underactuated vehicle loads: the axes its thrusters cannot push are not flown and
        // not certified (`actuated`). One with no axis at all has nothing to fly.
        if !model.actuated().contains(&true) {
            return Err(ParamsError::invalid(
                "thrusters",
                "the thrusters cannot produce force or moment on any of x, y, z, yaw",
            ));
        }
        Ok(model)
    }

    /// Number of thrusters.
    pub fn thruster_count(&self) -> usize {
        self.max_forward.len()
    }

    /// Coriolis-centripetal matrix C(nu) = C_RB(nu) + C_A(nu), in Fossen's parametrisation
    /// that is skew-symmetric for any symmetric M.
    pub fn coriolis(&self, nu: &Vector6<f64>) -> Matrix6<f64> {
        let m = &self.m;
        let nu1 = nu.fixed_rows::<3>(0).into_owned();
        let nu2 = nu.fixed_rows::<3>(3).into_owned();
        let m11 = m.fixed_view::<3, 3>(0, 0);
        let m12 = m.fixed_view::<3, 3>(0, 3);
        let m21 = m.fixed_view::<3, 3>(3, 0);
        let m22 = m.fixed_view::<3, 3>(3, 3);
        let a = skew(&(m11 * nu1 + m12 * nu2));
        let b = skew(&(m21 * nu1 + m22 * nu2));
        let mut c = Matrix6::zeros();
        c.fixed_view_mut::<3, 3>(0, 3).copy_from(&-a);
        c.fixed_view_mut::<3, 3>(3, 0).copy_from(&-a);
        c.fixed_view_mut::<3, 3>(3, 3).copy_from(&-b);
        c
    }

    /// Damping force D(nu) nu (positive dissipation), linear plus quadratic.
    pub fn damping_force(&self, nu: &Vector6<f64>) -> Vector6<f64> {
        Vector6::from_fn(|i, _| (self.d_lin[i] + self.d_quad[i] * nu[i].abs()) * nu[i])
    }

    /// Restoring forces g(eta) in the body frame, fully submerged (Fossen eq. 4.6).
    pub fn restoring(&self, eta: &Vector6<f64>) -> Vector6<f64> {
        self.restoring_at(&rotation(eta[3], eta[4], eta[5]), self.buoyancy)
    }

    /// Restoring forces in the body frame at attitude `r` (body -> NED) with buoyancy `b` (N):
    /// `g = -[f_g + f_b; r_g x f_g + r_b x f_b]`, `f_g = R^T [0, 0, W]`, `f_b = -R^T [0, 0, b]`
    /// (Fossen 2011, eq. 4.5; from the rotation, so valid at any attitude).
    pub fn restoring_at(&self, r: &Matrix3<f64>, b: f64) -> Vector6<f64> {
        let down = r.transpose() * Vector3::z();
        let f_g = down * self.weight;
        let f_b = -down * b;
        let f = f_g + f_b;
        let m = self.r_g.cross(&f_g) + self.r_b.cross(&f_b);
        -Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z)
    }

    /// The buoyancy (N) with the centre of buoyancy `depth` metres below the free surface: the
    /// submerged fraction of the hull box (height h, centred on r_b) times B, i.e.
    /// `B clamp(depth / h + 1/2, 0, 1)`; B at any depth without a hull. The box's vertical
    /// extent is taken as h at every attitude (a tilted box pierces the surface over a longer
    /// span; the vehicle flies level).
    pub fn buoyancy_at(&self, depth: f64) -> f64 {
        match self.hull_height {
            Some(h) => self.buoyancy * (depth / h + 0.5).clamp(0.0, 1.0),
            None => self.buoyancy,
        }
    }

    /// Depth of the body origin (m) of the vehicle floating level at rest: where the submerged
    /// part of the hull carries the weight, `h (W / B - 1/2) - z_b`. `None` without a hull or
    /// for a vehicle that is not positively buoyant (it sinks).
    pub fn floating_depth(&self) -> Option<f64> {
        let h = self.hull_height?;
        (self.buoyancy > self.weight).then(|| h * (self.weight / self.buoyancy - 0.5) - self.r_b.z)
    }

    /// Whether the thrusters can produce a wrench on 6-DOF row `dof` alone (X, Y, Z, K, M, N).
    pub fn can_produce(&self, dof: usize) -> bool {
        let mut w = DVector::zeros(6);
        w[dof] = 1.0;
        let got = &self.allocation * (&self.allocation_pinv * w);
        (got[dof] - 1.0).abs() <= 1e-6
    }

    /// Which body axes the thrusters can push on their own, per [`Axis`] (x: surge, y: sway,
    /// z: heave, yaw): the controlled axes. A VideoRay Pro III-class vehicle (two aft
    /// horizontal thrusters and one vertical) has `[true, false, true, true]`. The PD law puts
    /// nothing on the others and the certificate leaves them out.
    pub fn actuated(&self) -> [bool; 4] {
        Axis::ALL.map(|a| self.can_produce(a.dof()))
    }

    /// Whether the horizontal plane is fully actuated (surge and sway): then the PD law acts
    /// on world x and y at any heading; otherwise on the actuated body axis only.
    pub fn horizontal_actuated(&self) -> bool {
        let a = self.actuated();
        a[0] && a[1]
    }

    /// The body axes (indices into [`Self::axis_inertia`]: surge, sway, heave, yaw) whose
    /// inertia and damping the world axis takes. World x and y take surge and sway, whose
    /// world-frame values rotate with the heading, when both are actuated; without sway (or
    /// surge) the PD law pushes along the actuated body axis only, so each axis takes its own.
    /// The certificate's ranges and the run-time monitor both read this.
    pub fn body_axes_of(&self, axis: Axis) -> &'static [usize] {
        const OWN: [&[usize]; 4] = [&[0], &[1], &[2], &[3]];
        match axis {
            Axis::X | Axis::Y if self.horizontal_actuated() => &[0, 1],
            _ => OWN[axis.index()],
        }
    }

    /// Which of roll and pitch the thrusters can turn (where the attitude stabiliser acts).
    pub fn stabilised(&self) -> [bool; 2] {
        [self.can_produce(3), self.can_produce(4)]
    }

    /// The critical Munk speed (m/s): moving forward, the added-mass pitch moment
    /// `(Z_wdot - X_udot) u w` against the righting moment `(z_g W - z_b B) sin(theta)` makes
    /// passive level flight unstable above `u_c = sqrt((z_g W - z_b B) / (|Z_wdot| - |X_udot|))`
    /// (Fossen 2011, sec. 6.4 on the Munk moment). `None` if the Munk moment does not destabilise
    /// (heave added mass not above surge) or nothing rights the vehicle.
    pub fn munk_critical_speed(&self) -> Option<f64> {
        let gap = self.m_a[(2, 2)] - self.m_a[(0, 0)];
        let righting = self.r_g.z * self.weight - self.r_b.z * self.buoyancy;
        (gap > 0.0 && righting > 0.0).then(|| (righting / gap).sqrt())
    }

    /// Terminal speed (m/s) of 6-DOF row `dof` under a constant force `f` (N):
    /// `lambda v + c v^2 = f`.
    pub fn terminal_speed(&self, dof: usize, f: f64) -> f64 {
        let (l, c) = (self.d_lin[dof], self.d_quad[dof]);
        if c > 0.0 {
            (-l + (l * l + 4.0 * c * f.abs()).sqrt()) / (2.0 * c)
        } else if l > 0.0 {
            f.abs() / l
        } else {
            f64::INFINITY
        }
    }

    /// Thrust per thruster for a body wrench, least squares, clamped to each thruster's limits.
    pub fn allocate(&self, wrench: &Vector6<f64>) -> DVector<f64> {
        let mut f = &self.allocation_pinv * DVector::from_column_slice(wrench.as_slice());
        for i in 0..f.len() {
            f[i] = f[i].clamp(-self.max_reverse[i], self.max_forward[i]);
        }
        f
    }

    /// The largest force (N) or moment (N m) each body degree of freedom gets alone from the
    /// thrusters, the smaller of the two directions: full stick in ArduSub's MANUAL.
    pub fn axis_capacity(&self) -> [f64; 6] {
        std::array::from_fn(|j| {
            let mut s = f64::INFINITY;
            for i in 0..self.thruster_count() {
                let a = self.allocation_pinv[(i, j)].abs();
                if a > 1e-12 {
                    s = s.min(self.max_forward[i].min(self.max_reverse[i]) / a);
                }
            }
            if s.is_finite() {
                s
            } else {
                0.0
            }
        })
    }

    /// Body wrench produced by the given thrusts.
    pub fn wrench(&self, thrusts: &DVector<f64>) -> Vector6<f64> {
        let w = &self.allocation * thrusts;
        Vector6::from_column_slice(w.as_slice())
    }

    /// The gravity/buoyancy compensation the controller adds at level attitude (body frame).
    pub fn level_compensation(&self) -> Vector6<f64> {
        let mut g = self.restoring(&Vector6::zeros());
        // Roll and pitch are passive: only compensate the controlled axes.
        g[3] = 0.0;
        g[4] = 0.0;
        g
    }

    /// For each thruster, the thrust needed at worst over a world-frame box `t` (x, y, z, yaw)
    /// at every heading, on top of the level compensation: `(largest forward, largest reverse)`.
    fn worst_thrusts(&self, t: &[f64; 4], reserve: &[f64; 2]) -> Vec<(f64, f64)> {
        let stabilised = self.stabilised();
        let reserve = [0, 1].map(|k| if stabilised[k] { reserve[k] } else { 0.0 });
        let comp = &self.allocation_pinv
            * DVector::from_column_slice(self.level_compensation().as_slice());
        let a = &self.allocation_pinv;
        (0..self.thruster_count())
            .map(|i| {
                let mut worst = 0.0f64;
                for k in 0..HEADING_STEPS {
                    let psi = std::f64::consts::TAU * k as f64 / HEADING_STEPS as f64;
                    let (s, c) = psi.sin_cos();
                    // World x and y map into the body as R(psi)^T.
                    let from_x = a[(i, 0)] * c - a[(i, 1)] * s;
                    let from_y = a[(i, 0)] * s + a[(i, 1)] * c;
                    let spread = from_x.abs() * t[0]
                        + from_y.abs() * t[1]
                        + a[(i, 2)].abs() * t[2]
                        + a[(i, 5)].abs() * t[3];
                    worst = worst.max(spread);
                }
                // 0.25 degree steps: inflate by 1/cos(step/2) to cover the headings in between.
                let inflate = 1.0 / (std::f64::consts::TAU / HEADING_STEPS as f64 / 2.0).cos();
                let worst =
                    worst * inflate + a[(i, 3)].abs() * reserve[0] + a[(i, 4)].abs() * reserve[1];
                (comp[i] + worst, -comp[i] + worst)
            })
            .collect()
    }

    /// Checks that the world-frame saturation box `t` (x, y, z in N, yaw in N m) plus the
    /// gravity compensation is within every thruster's limits at every heading.
    pub fn check_saturation_box(&self, t: &[f64; 4]) -> Result<(), ParamsError> {
        self.check_saturation_box_with(t, &[0.0; 2])
    }

    /// As [`Self::check_saturation_box`], with the attitude stabiliser's moments `reserve`
    /// (roll, pitch in N m) on top on each axis the thrusters can turn.
    pub fn check_saturation_box_with(
        &self,
        t: &[f64; 4],
        reserve: &[f64; 2],
    ) -> Result<(), ParamsError> {
        for (i, (fwd, rev)) in self.worst_thrusts(t, reserve).into_iter().enumerate() {
            if fwd > self.max_forward[i] + 1e-9 || rev > self.max_reverse[i] + 1e-9 {
                return Err(ParamsError::invalid(
                    "control.saturation",
                    format!(
                        "box {t:?} is not attainable at every heading with the attitude \
                         stabiliser's {reserve:?} N m: thruster {} would need {fwd:.1} N \
                         forward / {rev:.1} N reverse (limits {:.1} / {:.1} N)",
                        i + 1,
                        self.max_forward[i],
                        self.max_reverse[i]
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The largest box, in proportion to what each axis can get alone, that the thrusters
    /// deliver at every heading with the gravity compensation and the stabiliser's `reserve`
    /// (roll, pitch in N m) on top.
    pub fn attainable_box(&self, reserve: &[f64; 2]) -> [f64; 4] {
        let unit = |axis: usize| {
            let mut t = [0.0; 4];
            t[axis] = 1.0;
            self.largest_scale(&t, reserve)
        };
        let alone = [unit(0), unit(1), unit(2), unit(3)];
        let s = self.largest_scale(&alone, reserve);
        alone.map(|x| x * s)
    }

    /// Largest s with `s * shape` attainable on top of `reserve` (the spread is affine in s).
    fn largest_scale(&self, shape: &[f64; 4], reserve: &[f64; 2]) -> f64 {
        let comp = &self.allocation_pinv
            * DVector::from_column_slice(self.level_compensation().as_slice());
        let fixed = self.worst_thrusts(&[0.0; 4], reserve);
        let spread = self.worst_thrusts(shape, &[0.0; 2]);
        let mut s = f64::INFINITY;
        for (i, ((fwd, rev), (fwd0, rev0))) in spread.into_iter().zip(fixed).enumerate() {
            let per_unit_fwd = fwd - comp[i];
            let per_unit_rev = rev + comp[i];
            if per_unit_fwd > 1e-12 {
                s = s.min((self.max_forward[i] - fwd0) / per_unit_fwd);
            }
            if per_unit_rev > 1e-12 {
                s = s.min((self.max_reverse[i] - rev0) / per_unit_rev);
            }
        }
        s.max(0.0)
    }

    /// Per-axis inertia seen by the controller on x, y, z, yaw: rigid body plus added mass.
    pub fn axis_inertia(&self) -> [f64; 4] {
        Axis::ALL.map(|a| self.m[(a.dof(), a.dof())])
    }

    /// Per-axis (linear, quadratic) damping on x, y, z, yaw.
    pub fn axis_damping(&self) -> [(f64, f64); 4] {
        Axis::ALL.map(|a| (self.d_lin[a.dof()], self.d_quad[a.dof()]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bluerov2() -> VehicleModel {
        let p = crate::params::Params::load(crate::params::repo_file("bluerov2.toml")).unwrap();
        p.model().unwrap()
    }

    #[test]
    fn wrap_angle_range() {
        use std::f64::consts::PI;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-12);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn coriolis_is_skew_symmetric() {
        let m = bluerov2();
        let nu = Vector6::new(0.3, -0.2, 0.1, 0.05, -0.02, 0.4);
        let c = m.coriolis(&nu);
        assert!((c + c.transpose()).norm() < 1e-12);
        // Coriolis forces do no work.
        assert!(nu.dot(&(c * nu)).abs() < 1e-12);
    }

    #[test]
    fn rotation_is_orthonormal_and_yaw_only_matches() {
        let r = rotation(0.1, -0.2, 1.3);
        assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
        let y = rotation(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        // Body forward points world east at yaw 90 degrees.
        assert!((y * Vector3::x() - Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn bluerov2_cannot_pitch_but_reaches_controlled_axes() {
        let m = bluerov2();
        assert!(m.allocation.row(4).norm() < 1e-12);
        let w = Vector6::new(10.0, -5.0, 8.0, 0.0, 0.0, 1.0);
        let f = &m.allocation_pinv * DVector::from_column_slice(w.as_slice());
        let back = m.wrench(&f);
        for i in Axis::ALL.map(Axis::dof) {
            assert!((back[i] - w[i]).abs() < 1e-9);
        }
    }

    #[test]
    fn positively_buoyant_vehicle_needs_downward_compensation() {
        let m = bluerov2();
        // W - B = -2 N: to stay put the thrusters push down (+z in NED) by 2 N.
        assert!((m.level_compensation()[2] - 2.0).abs() < 1e-9);
    }

    #[test]
    fn attainable_box_is_attainable_and_tight() {
        let m = bluerov2();
        for reserve in [[0.0; 2], [2.0, 2.0]] {
            let b = m.attainable_box(&reserve);
            m.check_saturation_box_with(&b, &reserve).unwrap();
            assert!(m
                .check_saturation_box_with(&b.map(|x| x * 1.01), &reserve)
                .is_err());
        }
    }
}
