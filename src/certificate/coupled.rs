//! The coupled x-y-yaw extension of `global` (docs/certificate.md, "The coupled horizontal
//! motion"): one functional for the three horizontal axes of the level vehicle, with the
//! heading-dependent inertia and damping and the Coriolis/Munk coupling kept, not ignored.
//!
//! Model (roll = pitch = 0): `M_bar(psi) a + C_bar(psi, nu) v + D_bar(psi, nu) v = -phi_d` with
//! `v = [x_dot, y_dot, psi_dot]`, `M_bar = J diag(m_u, m_v, I_z) J^T`, `D_bar = J D(nu) J^T`, and
//! `C_bar v = (m_u - m_v) J [r v_s; r u; -u v_s]` (body velocities `nu = J^T v = [u, v_s, r]`).
//! Uncertainty is described without vertices where it is a matrix:
//! - `f_M = (M_bar_xy - m_lo I) a_xy` with `0 <= M_bar_xy - m_lo I <= (m_hi - m_lo) I`, so
//!   `f_M^T ((m_hi - m_lo) a_xy - f_M) >= 0`; the same for damping (`f_D`);
//! - `f_c = C_bar v`: `|f_c,xy| <= gamma_xy |v_xy|`, `|f_c,yaw| <= gamma_yaw |v_xy|` with
//!   `gamma_xy = dm r_b`, `gamma_yaw = dm s_b / 2`, `dm = max |m_u - m_v|`, valid while
//!   `|v_xy| <= s_b` and `|r| <= r_b`, which the kinetic-energy bound keeps for ever;
//! - the kinetic term `p1 v^T M_bar v` has the exact derivative `2 p1 (v^T tau - v^T D_bar v)`
//!   (skew-symmetry of `M_bar_dot - 2 C_bar`), so heading changes need no bound.
//!
//! `xi = [xi_x, xi_y, xi_yaw, f_M (2), f_D (2), f_c (3)]`, each `xi_l` the per-axis state of
//! [`super::global`]; Psi is checked at the 8 vertices (I_z, D_yaw, d_dot).

use super::bounds::{terminal_speed, AxisPlant};
use super::global::{
    axis_terms, AxisVars, GlobalData, GlobalSolution, Layout, Normalise, PSI_MARGIN,
};
use super::sdp::{row, sym_outer, Problem, SymExpr};
use super::{solve_checked, AxisStatus, CertificateParams};
use crate::params::{DelayBounds, Params, ParamsError};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Bounds of the level vehicle's horizontal motion that the coupled LMIs are built from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoupledPlant {
    /// Surge inertia m_u range (kg), rigid body + added mass, widened by the plant margin.
    pub surge_mass: [f64; 2],
    /// Sway inertia m_v range (kg).
    pub sway_mass: [f64; 2],
    /// Yaw inertia I_z range (kg m^2).
    pub yaw_inertia: [f64; 2],
    /// Range of the eigenvalues of the world-frame x-y inertia (kg).
    pub xy_mass: [f64; 2],
    /// max |m_u - m_v| over the ranges (kg): the size of every coupling term.
    pub inertia_gap: f64,
    /// Saturation of the PD term: x-y box side (N) and yaw (N m).
    pub saturation: [f64; 2],
    /// Kinetic energy the certificate covers (J): `H(0) <= energy_bound` keeps `H(t) <=
    /// energy_bound` (the largest energy the saturated loop can sustain).
    pub energy_bound: f64,
    /// Horizontal speed bound s_b implied by the energy bound (m/s).
    pub speed_bound: f64,
    /// Yaw-rate bound r_b (rad/s) from the yaw equation with the Munk moment at s_b.
    pub yaw_rate_bound: f64,
    /// World-frame x-y damping range over speeds up to s_b (N s/m).
    pub xy_damping: [f64; 2],
    /// Yaw damping range over rates up to r_b (N m s/rad).
    pub yaw_damping: [f64; 2],
    /// gamma_xy = inertia_gap * r_b: bound of the Coriolis force per unit horizontal speed.
    pub coriolis_gain: f64,
    /// gamma_yaw = inertia_gap * s_b / 2: bound of the Munk moment per unit horizontal speed.
    pub munk_gain: f64,
}

/// Everything the coupled LMIs are built from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoupledData {
    /// Per-axis data of x, y and yaw (gains, saturation, delay, virtual slopes, eps); their
    /// mass and damping fields are not used here.
    pub axes: [GlobalData; 3],
    /// The horizontal plant.
    pub plant: CoupledPlant,
    /// Multiplier on both coupling gains (1 = the model; the margin search varies it).
    pub coupling_scale: f64,
}

/// The coupled verdict kept in the [`super::Certificate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoupledCertificate {
    /// Certified (status Solved and re-checked).
    pub certified: bool,
    /// Solver status or refusal.
    pub status: AxisStatus,
    /// The problem data.
    pub data: CoupledData,
    /// What the result needs when it holds.
    pub assumptions: Vec<super::Assumption>,
    /// Solver wall time (ms).
    pub solve_ms: f64,
    /// The raw solver vector when certified (re-verifiable).
    pub raw: Option<Vec<f64>>,
}

/// Largest s >= 0 with `a s^2 + b s^3 - c s <= level` (a, b >= 0, not both 0; c >= 0).
fn cubic_level(a: f64, b: f64, c: f64, level: f64) -> f64 {
    let f = |s: f64| a * s * s + b * s * s * s - c * s;
    let mut hi = 1.0;
    while f(hi) <= level {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) <= level {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// Minimum over s >= 0 of `a s^2 + b s^3 - c s` (<= 0).
fn cubic_min(a: f64, b: f64, c: f64) -> f64 {
    // f'(s) = 2 a s + 3 b s^2 - c = 0.
    let s = if b > 0.0 {
        (-2.0 * a + (4.0 * a * a + 12.0 * b * c).sqrt()) / (6.0 * b)
    } else {
        c / (2.0 * a)
    };
    a * s * s + b * s * s * s - c * s
}

impl CoupledPlant {
    /// Derives the bounds from the vehicle model (None when the file gives explicit per-axis
    /// plant bounds instead of a vehicle, or the damping does not bound the speed).
    pub fn from_params(params: &Params) -> Result<Option<Self>, ParamsError> {
        let cp = &params.certificate;
        let o = &cp.plant;
        if o.mass.is_some() || o.damping_linear.is_some() || o.damping_quadratic.is_some() {
            return Ok(None);
        }
        let model = params.model()?;
        // The coupled model is the fully actuated horizontal plane (surge, sway and yaw).
        if !model.horizontal_actuated() || !model.actuated()[3] {
            return Ok(None);
        }
        let inertia = model.axis_inertia();
        let damping = model.axis_damping();
        let sat = match o.saturation {
            Some(s) => s,
            None => params.control.saturation_box(&model),
        };
        let w = |x: f64| [x * (1.0 - cp.plant_margin), x * (1.0 + cp.plant_margin)];
        let (mu, mv, iz) = (w(inertia[0]), w(inertia[1]), w(inertia[3]));
        let (lu, lv, lr) = (w(damping[0].0), w(damping[1].0), w(damping[3].0));
        let (cu, cv, cr) = (w(damping[0].1), w(damping[1].1), w(damping[3].1));
        let (t_xy, t_yaw) = (sat[0].min(sat[1]).max(0.0), sat[3]);
        let xy_mass = [mu[0].min(mv[0]), mu[1].max(mv[1])];
        let gap = (mu[1] - mv[0]).abs().max((mv[1] - mu[0]).abs());
        let (l_xy, c_xy) = (lu[0].min(lv[0]), cu[0].min(cv[0]));
        if (l_xy <= 0.0 && c_xy <= 0.0) || (lr[0] <= 0.0 && cr[0] <= 0.0) {
            return Ok(None);
        }
        // Kinetic energy H = (m_u u^2 + m_v v_s^2 + I r^2) / 2 of the level vehicle:
        // H_dot = v^T tau - nu^T D(nu) nu <= sqrt2 T_xy s + T_yaw rho - (l s^2 + c s^3 / sqrt2)
        // - (l_r rho^2 + c_r rho^3), s = |v_xy|, rho = |r|. It decreases outside the set where
        // f(s) + g(rho) <= 0, and there s <= s*, rho <= rho*.
        let sq2 = std::f64::consts::SQRT_2;
        let (fa, fb, fc) = (l_xy, c_xy / sq2, sq2 * t_xy);
        let (ga, gb, gc) = (lr[0], cr[0], t_yaw);
        let s_star = cubic_level(fa, fb, fc, -cubic_min(ga, gb, gc));
        let r_star = cubic_level(ga, gb, gc, -cubic_min(fa, fb, fc));
        let h_star = 0.5 * (xy_mass[1] * s_star * s_star + iz[1] * r_star * r_star);
        // H* already covers every speed the saturated loop can sustain; speed_factor (which
        // widens the per-axis speed bounds) is not applied again to the energy.
        let energy_bound = h_star;
        let speed_bound = (2.0 * energy_bound / xy_mass[0]).sqrt();
        // Yaw: I r_dot = -(m_v - m_u) u v_s - D_r r + tau_yaw, |u v_s| <= s_b^2 / 2.
        let munk = gap * speed_bound * speed_bound / 2.0;
        let r_term = terminal_speed(lr[0], cr[0], t_yaw + munk).unwrap_or(f64::INFINITY);
        let yaw_rate_bound = r_term.min((2.0 * energy_bound / iz[0]).sqrt());
        Ok(Some(Self {
            surge_mass: mu,
            sway_mass: mv,
            yaw_inertia: iz,
            xy_mass,
            inertia_gap: gap,
            saturation: [t_xy, t_yaw],
            energy_bound,
            speed_bound,
            yaw_rate_bound,
            xy_damping: [l_xy, lu[1].max(lv[1]) + cu[1].max(cv[1]) * speed_bound],
            yaw_damping: [lr[0], lr[1] + cr[1] * yaw_rate_bound],
            coriolis_gain: gap * yaw_rate_bound,
            munk_gain: gap * speed_bound / 2.0,
        }))
    }

    /// Upper bound of the kinetic energy of a level vehicle with horizontal speed `speed` and
    /// yaw rate `yaw_rate` (the largest inertias).
    pub fn kinetic_energy(&self, speed: f64, yaw_rate: f64) -> f64 {
        0.5 * (self.xy_mass[1] * speed * speed + self.yaw_inertia[1] * yaw_rate * yaw_rate)
    }
}

impl CoupledData {
    /// From the per-axis plants of x, y, yaw (for gains and saturation) and the coupled plant.
    pub fn new(
        axes: [&AxisPlant; 3],
        plant: CoupledPlant,
        delay: &DelayBounds,
        cp: &CertificateParams,
    ) -> Self {
        let g = |a: &AxisPlant| GlobalData::new(a, delay, &cp.virtual_slopes, cp.dissipation);
        Self {
            axes: [g(axes[0]), g(axes[1]), g(axes[2])],
            plant,
            coupling_scale: 1.0,
        }
    }
}

/// Indices of the decision variables of the coupled problem.
#[derive(Debug, Clone)]
pub struct CoupledVars {
    /// Per-axis functional and slope variables of x, y, yaw.
    pub axes: [AxisVars; 3],
    /// Kinetic term `v^T (diag(p0_xy, p0_xy, p0_yaw) + p1 M_bar) v`.
    pub p0_xy: usize,
    /// p0_yaw.
    pub p0_yaw: usize,
    /// p1 (weight of the kinetic energy).
    pub p1: usize,
    /// Descriptor multiplier N (dim x 3, column by column).
    pub n: Vec<[usize; 3]>,
    /// S-procedure multipliers of f_M, f_D, f_c,xy, f_c,yaw.
    pub s: [usize; 4],
}

/// Index layout of the coupled xi.
#[derive(Debug, Clone, Copy)]
pub struct CoupledLayout {
    /// The per-axis layout.
    pub axis: Layout,
}

impl CoupledLayout {
    /// Start of axis `l`'s block.
    pub fn off(self, l: usize) -> usize {
        l * self.axis.dim()
    }
    /// f_M (2 entries).
    pub fn f_m(self) -> usize {
        3 * self.axis.dim()
    }
    /// f_D (2 entries).
    pub fn f_d(self) -> usize {
        self.f_m() + 2
    }
    /// f_c (3 entries).
    pub fn f_c(self) -> usize {
        self.f_m() + 4
    }
    /// Dimension of xi.
    pub fn dim(self) -> usize {
        self.f_m() + 7
    }
}

/// `-Psi(I_z, D_yaw, d_dot)` for the coupled problem.
pub fn psi_expr(d: &CoupledData, vars: &CoupledVars, iz: f64, d_yaw: f64, dd: f64) -> SymExpr {
    let lay = CoupledLayout {
        axis: Layout {
            nb: d.axes[0].betas.len(),
        },
    };
    let n = lay.dim();
    let pl = &d.plant;
    let r = |i: usize| row(n, &[(i, 1.0)]);
    let v: Vec<_> = (0..3).map(|l| r(lay.off(l) + Layout::V)).collect();
    let a: Vec<_> = (0..3).map(|l| r(lay.off(l) + Layout::A)).collect();
    let phi_d: Vec<_> = (0..3).map(|l| r(lay.off(l) + lay.axis.phi_d())).collect();
    let f_m = [r(lay.f_m()), r(lay.f_m() + 1)];
    let f_d = [r(lay.f_d()), r(lay.f_d() + 1)];
    let f_c = [r(lay.f_c()), r(lay.f_c() + 1), r(lay.f_c() + 2)];
    let mut e = SymExpr::zeros(n);
    for l in 0..3 {
        let axis = axis_terms(&d.axes[l], lay.axis, &vars.axes[l], dd);
        e.add_scaled(&axis.embed(n, lay.off(l)), 1.0);
    }
    // d/dt v^T P0 v = 2 v^T P0 a.
    e.add_var(
        vars.p0_xy,
        &(sym_outer(&v[0], &a[0]) + sym_outer(&v[1], &a[1])),
    );
    e.add_var(vars.p0_yaw, &sym_outer(&v[2], &a[2]));
    // d/dt p1 v^T M_bar v = 2 p1 (-v^T phi_d - v^T D_bar v), D_bar_xy v_xy = D_lo v_xy + f_D.
    let vv_xy = v[0].transpose() * &v[0] + v[1].transpose() * &v[1];
    let mut kin = DMatrix::zeros(n, n);
    for l in 0..3 {
        kin -= sym_outer(&v[l], &phi_d[l]);
    }
    kin -= &vv_xy * (2.0 * pl.xy_damping[0]);
    kin -= sym_outer(&v[0], &f_d[0]) + sym_outer(&v[1], &f_d[1]);
    kin -= v[2].transpose() * &v[2] * (2.0 * d_yaw);
    e.add_var(vars.p1, &kin);
    // Descriptor: M_bar a + f_c + D_bar v + phi_d = 0, row by row.
    let g = [
        &a[0] * pl.xy_mass[0] + &f_m[0] + &f_c[0] + &v[0] * pl.xy_damping[0] + &f_d[0] + &phi_d[0],
        &a[1] * pl.xy_mass[0] + &f_m[1] + &f_c[1] + &v[1] * pl.xy_damping[0] + &f_d[1] + &phi_d[1],
        &a[2] * iz + &f_c[2] + &v[2] * d_yaw + &phi_d[2],
    ];
    for (i, cols) in vars.n.iter().enumerate() {
        for (j, &var) in cols.iter().enumerate() {
            e.add_var(var, &sym_outer(&r(i), &g[j]));
        }
    }
    // S-procedure: f_M, f_D in their sectors, f_c within its gains.
    let dm = pl.xy_mass[1] - pl.xy_mass[0];
    let dd_xy = pl.xy_damping[1] - pl.xy_damping[0];
    let sector = |f: &[DMatrix<f64>; 2], w: [&DMatrix<f64>; 2], width: f64| {
        sym_outer(&f[0], &(w[0] * width - &f[0])) + sym_outer(&f[1], &(w[1] * width - &f[1]))
    };
    e.add_var(vars.s[0], &sector(&f_m, [&a[0], &a[1]], dm));
    e.add_var(vars.s[1], &sector(&f_d, [&v[0], &v[1]], dd_xy));
    let (gxy, gyaw) = (
        pl.coriolis_gain * d.coupling_scale,
        pl.munk_gain * d.coupling_scale,
    );
    let fc_xy = f_c[0].transpose() * &f_c[0] + f_c[1].transpose() * &f_c[1];
    e.add_var(vars.s[2], &(&vv_xy * (gxy * gxy) - fc_xy));
    e.add_var(
        vars.s[3],
        &(&vv_xy * (gyaw * gyaw) - f_c[2].transpose() * &f_c[2]),
    );
    e
}

/// Assembles the coupled problem.
pub fn build(d: &CoupledData) -> (Problem, CoupledVars) {
    let lay = CoupledLayout {
        axis: Layout {
            nb: d.axes[0].betas.len(),
        },
    };
    let n = lay.dim();
    let mut p = Problem {
        supernodal: true,
        ..Problem::default()
    };
    let names = ["x.", "y.", "yaw."];
    let axes = [0, 1, 2].map(|l| AxisVars::declare(&mut p, &d.axes[l], names[l]));
    let p0_xy = p.var("p0_xy");
    let p0_yaw = p.var("p0_yaw");
    let p1 = p.var("p1");
    let nv = (0..n)
        .map(|i| [0, 1, 2].map(|j| p.var(format!("N[{i},{j}]"))))
        .collect();
    let s = ["s_M", "s_D", "s_cxy", "s_cyaw"].map(|name| p.var(name));
    let vars = CoupledVars {
        axes,
        p0_xy,
        p0_yaw,
        p1,
        n: nv,
        s,
    };
    for (l, a) in vars.axes.iter().enumerate() {
        a.constrain(&mut p, Normalise::AtLeastOne, names[l]);
    }
    for &sv in &vars.s {
        p.nonneg(sv, 0.0);
    }
    let pl = &d.plant;
    let ends = [
        ("p0_xy + p1 m", vars.p0_xy, pl.xy_mass),
        ("p0_yaw + p1 I", vars.p0_yaw, pl.yaw_inertia),
    ];
    for (name, p0, range) in ends {
        for m in range {
            let mut e = SymExpr::zeros(1);
            e.add_var(p0, &DMatrix::from_element(1, 1, 1.0));
            e.add_var(vars.p1, &DMatrix::from_element(1, 1, m));
            p.psd(format!("{name} > 0 at {m:.4}"), e, 1e-6);
        }
    }
    for &iz in &pl.yaw_inertia {
        for &dy in &pl.yaw_damping {
            for &dd in &d.axes[0].mu {
                let mut neg = SymExpr::zeros(n);
                neg.add_scaled(&psi_expr(d, &vars, iz, dy, dd), -1.0);
                let name = format!("-Psi(I={iz:.4}, D_yaw={dy:.4}, d_dot={dd})");
                p.psd(name, neg, PSI_MARGIN);
            }
        }
    }
    (p, vars)
}

/// The decision variables of a solved coupled problem, per axis in the shape of
/// [`GlobalSolution`] (with `p = 0`: the kinetic term is shared, below), for the monitor.
#[derive(Debug, Clone, PartialEq)]
pub struct CoupledSolution {
    /// x, y, yaw: Lur'e weights, R, X, Q2, Q3 (p, N and lambda left empty).
    pub axes: [GlobalSolution; 3],
    /// Kinetic term `v^T (diag(p0_xy, p0_xy, p0_yaw) + p1 M_bar) v`.
    pub p0_xy: f64,
    /// p0_yaw.
    pub p0_yaw: f64,
    /// p1.
    pub p1: f64,
}

/// Reads the functional's variables out of a solver vector of [`build`]`(data)`.
pub fn extract(data: &CoupledData, x: &[f64]) -> CoupledSolution {
    let (_, vars) = build(data);
    let m2 = |s: &super::sdp::SymVar| {
        let m = s.value(x);
        [[m[(0, 0)], m[(0, 1)]], [m[(1, 0)], m[(1, 1)]]]
    };
    let axis = |a: &AxisVars| GlobalSolution {
        q_a: x[a.q_a],
        q: a.q.iter().map(|&v| x[v]).collect(),
        p: [0.0, 0.0],
        r: m2(&a.r),
        x: [[x[a.x[0]], x[a.x[1]]], [x[a.x[2]], x[a.x[3]]]],
        q3: m2(&a.q3),
        q2: m2(&a.q2),
        n: Vec::new(),
        lambda: Vec::new(),
        raw: Vec::new(),
    };
    CoupledSolution {
        axes: [
            axis(&vars.axes[0]),
            axis(&vars.axes[1]),
            axis(&vars.axes[2]),
        ],
        p0_xy: x[vars.p0_xy],
        p0_yaw: x[vars.p0_yaw],
        p1: x[vars.p1],
    }
}

/// Solves the coupled problem, through its symmetric reduction when the x and y axes allow it
/// ([`super::coupled_symmetry`]), and re-checks the point against every block of the full
/// problem.
pub fn solve(data: &CoupledData) -> Result<Vec<f64>, AxisStatus> {
    let (problem, vars) = build(data);
    match super::coupled_symmetry::reduced(data, &problem, &vars) {
        Ok((reduced, reduction)) => {
            let y = solve_checked(&reduced)?;
            let x = reduction.expand(&y);
            super::recheck_status(&problem, &x)?;
            Ok(x)
        }
        Err(why) => {
            tracing::debug!("coupled problem solved whole: {why}");
            solve_checked(&problem)
        }
    }
}

/// Solves and re-checks the coupled problem.
pub fn certify(data: CoupledData) -> CoupledCertificate {
    use super::Assumption;
    let start = Instant::now();
    let out = solve(&data);
    let solve_ms = start.elapsed().as_secs_f64() * 1e3;
    let pl = &data.plant;
    // Level attitude is the certificate's own assumption (`Assumption::Level`).
    let assumptions = vec![
        Assumption::CoupledInertia {
            surge: pl.surge_mass,
            sway: pl.sway_mass,
            yaw: pl.yaw_inertia,
        },
        Assumption::CoupledEnergy {
            bound: pl.energy_bound,
            mass: pl.xy_mass[1],
            yaw_inertia: pl.yaw_inertia[1],
        },
        Assumption::CoupledYawRate {
            bound: pl.yaw_rate_bound,
        },
    ];
    match out {
        Ok(x) => CoupledCertificate {
            certified: true,
            status: AxisStatus::Certified,
            data,
            assumptions,
            solve_ms,
            raw: Some(x),
        },
        Err(status) => CoupledCertificate {
            certified: false,
            status,
            data,
            assumptions,
            solve_ms,
            raw: None,
        },
    }
}

#[cfg(test)]
#[path = "coupled_tests.rs"]
mod tests;
