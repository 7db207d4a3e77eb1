//! The `global` formulation (docs/certificate.md, part B): a Lyapunov-Krasovskii functional with
//! Lur'e-Postnikov terms, the plant in descriptor form and saturation described by pairwise
//! slope conditions only, checked at the 8 vertices (m, D, d_dot).
//!
//! State of the quadratic form, per axis:
//! `xi = [v, a, phi, psi_1..psi_nb, phi_d, phi_2, de, dv, de2, dv2]` with `phi = sat(k e + alpha v)`,
//! `psi_i = sat(k e + beta_i v)`, `phi_d = phi(t - d)`, `phi_2 = phi(t - d2)`, `de = e - e(t-d)`,
//! `dv = v - v(t-d)`, `de2 = e(t-d) - e(t-d2)`, `dv2 = v(t-d) - v(t-d2)`.
//!
//! Functional: `V = q_a Isat(sigma) + sum_i q_i Isat(k e + beta_i v) + p(m) v^2
//!  + int_{-d2}^0 int_{t+th}^t [v; a]^T R [v; a] + int_{t-d}^t w^T Q3 w + int_{t-d2}^{t-d} w^T Q2 w`,
//! `w = [v; phi]`, `Isat(s) = int_0^s sat_T`.

use super::bounds::AxisPlant;
use super::sdp::{add_quadratic, row, sym_outer, Problem, SymExpr, SymVar};
use crate::params::DelayBounds;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Margin of the strict derivative condition: `Psi <= -PSI_MARGIN I` in the solver.
pub const PSI_MARGIN: f64 = 1e-6;
/// Margin of the positivity conditions in the solver.
pub const POS_MARGIN: f64 = 1e-9;

/// Everything one axis's `global` LMIs are built from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GlobalData {
    /// k.
    pub kp: f64,
    /// alpha.
    pub kd: f64,
    /// T.
    pub saturation: f64,
    /// Largest delay d2 (s).
    pub d2: f64,
    /// Delay-rate range [mu1, mu2].
    pub mu: [f64; 2],
    /// Inertia range.
    pub mass: [f64; 2],
    /// Damping range.
    pub damping: [f64; 2],
    /// Virtual slopes beta_i.
    pub betas: Vec<f64>,
    /// Proven dissipation eps (V_dot <= -eps v^2).
    pub eps: f64,
}

impl GlobalData {
    /// From an axis's plant bounds and the delay bounds.
    pub fn new(plant: &AxisPlant, delay: &DelayBounds, betas: &[f64], eps: f64) -> Self {
        Self {
            kp: plant.kp,
            kd: plant.kd,
            saturation: plant.saturation,
            d2: delay.d2,
            mu: [delay.mu1, delay.mu2],
            mass: plant.mass,
            damping: plant.damping,
            betas: betas.to_vec(),
            eps,
        }
    }
}

/// Indices of one axis's functional and slope variables (everything but the plant terms).
#[derive(Debug, Clone)]
pub struct AxisVars {
    /// q_a (Lur'e weight of the actual saturation).
    pub q_a: usize,
    /// q_i (virtual saturations).
    pub q: Vec<usize>,
    /// R (2x2) of the double integral of [v; a].
    pub r: SymVar,
    /// X (2x2, full) of the reciprocally convex bound.
    pub x: [usize; 4],
    /// Q3 (2x2) on [t-d, t].
    pub q3: SymVar,
    /// Q2 (2x2) on [t-d2, t-d].
    pub q2: SymVar,
    /// Slope multipliers lambda_jl with the pair (j, l).
    pub lambda: Vec<((usize, usize), usize)>,
}

/// Indices of the decision variables in the [`Problem`].
#[derive(Debug, Clone)]
pub struct GlobalVars {
    /// The functional and slope variables.
    pub axis: AxisVars,
    /// p(m) = p0 + p1 m.
    pub p0: usize,
    /// p1.
    pub p1: usize,
    /// Descriptor multiplier N (dimension of xi).
    pub n: Vec<usize>,
}

/// How the Lur'e weights of an axis are normalised (the LMIs are homogeneous).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Normalise {
    /// `q_a + sum q_i = 1` (one axis alone).
    Sum,
    /// `q_a + sum q_i >= 1` (several axes in one problem: their relative scale stays free).
    AtLeastOne,
}

impl AxisVars {
    /// Declares one axis's variables in `p`, names prefixed with `prefix`.
    pub fn declare(p: &mut Problem, d: &GlobalData, prefix: &str) -> Self {
        let lay = Layout { nb: d.betas.len() };
        let q_a = p.var(format!("{prefix}q_a"));
        let q = (0..d.betas.len())
            .map(|i| p.var(format!("{prefix}q{}", i + 1)))
            .collect();
        let r = SymVar::new(p, &format!("{prefix}R"), 2);
        let x = [
            p.var(format!("{prefix}X[0,0]")),
            p.var(format!("{prefix}X[0,1]")),
            p.var(format!("{prefix}X[1,0]")),
            p.var(format!("{prefix}X[1,1]")),
        ];
        let q3 = SymVar::new(p, &format!("{prefix}Q3"), 2);
        let q2 = SymVar::new(p, &format!("{prefix}Q2"), 2);
        let names: Vec<String> = nonlinearities(d, lay).into_iter().map(|t| t.0).collect();
        let mut lambda = Vec::new();
        for j in 0..names.len() {
            for l in (j + 1)..names.len() {
                let name = format!("{prefix}lambda[{},{}]", names[j], names[l]);
                lambda.push(((j, l), p.var(name)));
            }
        }
        Self {
            q_a,
            q,
            r,
            x,
            q3,
            q2,
            lambda,
        }
    }

    /// Adds the axis's sign, normalisation and positivity constraints to `p`.
    pub fn constrain(&self, p: &mut Problem, normalise: Normalise, prefix: &str) {
        let mut sum = vec![(self.q_a, 1.0)];
        sum.extend(self.q.iter().map(|&v| (v, 1.0)));
        match normalise {
            Normalise::Sum => p.equalities.push((sum, 1.0)),
            Normalise::AtLeastOne => {
                let mut e = SymExpr::zeros(1);
                for (v, c) in sum {
                    e.add_var(v, &DMatrix::from_element(1, 1, c));
                }
                e.add_const(&DMatrix::from_element(1, 1, -1.0));
                p.psd(format!("{prefix}q_a + sum q_i >= 1"), e, 0.0);
            }
        }
        p.nonneg(self.q_a, POS_MARGIN);
        for &qi in &self.q {
            p.nonneg(qi, POS_MARGIN);
        }
        for &(_, l) in &self.lambda {
            p.nonneg(l, POS_MARGIN);
        }
        p.psd(format!("{prefix}R >= 0"), self.r.expr(), POS_MARGIN);
        p.psd(format!("{prefix}Q2 >= 0"), self.q2.expr(), POS_MARGIN);
        p.psd(format!("{prefix}Q3 >= 0"), self.q3.expr(), POS_MARGIN);
        // [[R, X], [X^T, R]] >= 0.
        let mut theta = SymExpr::zeros(4);
        for off in [0usize, 2] {
            for j in 0..2 {
                for i in 0..=j {
                    let mut u = DMatrix::zeros(4, 4);
                    u[(off + i, off + j)] = 1.0;
                    u[(off + j, off + i)] = 1.0;
                    theta.add_var(self.r.at(i, j), &u);
                }
            }
        }
        for i in 0..2 {
            for j in 0..2 {
                let mut u = DMatrix::zeros(4, 4);
                u[(i, 2 + j)] = 1.0;
                u[(2 + j, i)] = 1.0;
                theta.add_var(self.x[2 * i + j], &u);
            }
        }
        p.psd(
            format!("{prefix}[[R, X], [X^T, R]] >= 0"),
            theta,
            POS_MARGIN,
        );
    }
}

/// Decision variables of a solved axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GlobalSolution {
    /// q_a.
    pub q_a: f64,
    /// q_i per virtual slope.
    pub q: Vec<f64>,
    /// p0, p1 of p(m) = p0 + p1 m.
    pub p: [f64; 2],
    /// R (row-major 2x2).
    pub r: [[f64; 2]; 2],
    /// X (row-major 2x2).
    pub x: [[f64; 2]; 2],
    /// Q3.
    pub q3: [[f64; 2]; 2],
    /// Q2.
    pub q2: [[f64; 2]; 2],
    /// N.
    pub n: Vec<f64>,
    /// lambda_jl by pair of nonlinearity names.
    pub lambda: Vec<(String, String, f64)>,
    /// The raw solver vector, for re-verification from a cache.
    pub raw: Vec<f64>,
}

/// Index layout of xi.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    /// Number of virtual slopes.
    pub nb: usize,
}

impl Layout {
    /// Dimension of xi.
    pub fn dim(self) -> usize {
        9 + self.nb
    }
    /// v.
    pub const V: usize = 0;
    /// a = v_dot.
    pub const A: usize = 1;
    /// phi.
    pub const PHI: usize = 2;
    /// psi_i.
    pub fn psi(self, i: usize) -> usize {
        3 + i
    }
    /// phi(t - d).
    pub fn phi_d(self) -> usize {
        3 + self.nb
    }
    /// phi(t - d2).
    pub fn phi_2(self) -> usize {
        4 + self.nb
    }
    /// e - e(t-d).
    pub fn de(self) -> usize {
        5 + self.nb
    }
    /// v - v(t-d).
    pub fn dv(self) -> usize {
        6 + self.nb
    }
    /// e(t-d) - e(t-d2).
    pub fn de2(self) -> usize {
        7 + self.nb
    }
    /// v(t-d) - v(t-d2).
    pub fn dv2(self) -> usize {
        8 + self.nb
    }
}

fn stack(rows: &[DMatrix<f64>]) -> DMatrix<f64> {
    let n = rows[0].ncols();
    let mut m = DMatrix::zeros(rows.len(), n);
    for (i, r) in rows.iter().enumerate() {
        m.row_mut(i).copy_from(&r.row(0));
    }
    m
}

/// The nonlinearities (selector row, slope argument row minus the common k e(t)) with names.
pub fn nonlinearities(d: &GlobalData, lay: Layout) -> Vec<(String, DMatrix<f64>, DMatrix<f64>)> {
    let n = lay.dim();
    let (k, al) = (d.kp, d.kd);
    let mut out = vec![(
        "phi".to_string(),
        row(n, &[(Layout::PHI, 1.0)]),
        row(n, &[(Layout::V, al)]),
    )];
    for (i, &b) in d.betas.iter().enumerate() {
        out.push((
            format!("psi{}", i + 1),
            row(n, &[(lay.psi(i), 1.0)]),
            row(n, &[(Layout::V, b)]),
        ));
    }
    let s_d = row(n, &[(lay.de(), -k), (Layout::V, al), (lay.dv(), -al)]);
    let s_2 = &s_d + row(n, &[(lay.de2(), -k), (lay.dv2(), -al)]);
    out.push(("phi_d".into(), row(n, &[(lay.phi_d(), 1.0)]), s_d));
    out.push(("phi_2".into(), row(n, &[(lay.phi_2(), 1.0)]), s_2));
    out
}

/// The part of `Psi` that one axis contributes whatever its plant model: the Lur'e terms, the
/// integral terms, the slope conditions and eps v^2 (in the axis's own xi).
pub fn axis_terms(d: &GlobalData, lay: Layout, vars: &AxisVars, dd: f64) -> SymExpr {
    let n = lay.dim();
    let (k, al, d2) = (d.kp, d.kd, d.d2);
    let v = row(n, &[(Layout::V, 1.0)]);
    let a = row(n, &[(Layout::A, 1.0)]);
    let phi = row(n, &[(Layout::PHI, 1.0)]);
    let mut e = SymExpr::zeros(n);
    // Lur'e terms: d/dt Isat(sigma) = phi (k v + alpha a).
    e.add_var(vars.q_a, &(sym_outer(&phi, &(&v * k + &a * al)) * 0.5));
    for (i, &b) in d.betas.iter().enumerate() {
        let psi = row(n, &[(lay.psi(i), 1.0)]);
        e.add_var(vars.q[i], &(sym_outer(&psi, &(&v * k + &a * b)) * 0.5));
    }
    // Double integral of [v; a]: d2 B^T R B - (1/d2) Zr^T [[R, X], [X^T, R]] Zr.
    let b = stack(&[v.clone(), a.clone()]);
    add_quadratic(&mut e, &b, &vars.r, d2);
    let z1 = stack(&[row(n, &[(lay.de(), 1.0)]), row(n, &[(lay.dv(), 1.0)])]);
    let z2 = stack(&[row(n, &[(lay.de2(), 1.0)]), row(n, &[(lay.dv2(), 1.0)])]);
    add_quadratic(&mut e, &z1, &vars.r, -1.0 / d2);
    add_quadratic(&mut e, &z2, &vars.r, -1.0 / d2);
    for i in 0..2 {
        for j in 0..2 {
            // z1^T X z2 + z2^T X^T z1 = Sym(z1_i^T z2_j) X_ij.
            let m_ij = sym_outer(&z1.rows(i, 1).into_owned(), &z2.rows(j, 1).into_owned());
            e.add_var(vars.x[2 * i + j], &(m_ij * (-1.0 / d2)));
        }
    }
    // Integrals of w = [v; phi].
    let w0 = stack(&[v.clone(), phi.clone()]);
    let wd = stack(&[
        row(n, &[(Layout::V, 1.0), (lay.dv(), -1.0)]),
        row(n, &[(lay.phi_d(), 1.0)]),
    ]);
    let w2 = stack(&[
        row(n, &[(Layout::V, 1.0), (lay.dv(), -1.0), (lay.dv2(), -1.0)]),
        row(n, &[(lay.phi_2(), 1.0)]),
    ]);
    add_quadratic(&mut e, &w0, &vars.q3, 1.0);
    add_quadratic(&mut e, &wd, &vars.q3, -(1.0 - dd));
    add_quadratic(&mut e, &wd, &vars.q2, 1.0 - dd);
    add_quadratic(&mut e, &w2, &vars.q2, -1.0);
    // Pairwise slope conditions.
    let nl = nonlinearities(d, lay);
    for &((j, l), var) in &vars.lambda {
        let dob = &nl[j].1 - &nl[l].1;
        let ds = &nl[j].2 - &nl[l].2;
        e.add_var(var, &sym_outer(&dob, &(ds - &dob)));
    }
    // eps v^2.
    e.add_const(&(v.transpose() * &v * d.eps));
    e
}

/// Builds `Psi(m, D, d_dot)` as an affine expression in the decision variables
/// (the eps v^2 term included; the solver requires `-Psi >= PSI_MARGIN I`).
pub fn psi_expr(
    d: &GlobalData,
    lay: Layout,
    vars: &GlobalVars,
    m: f64,
    dmp: f64,
    dd: f64,
) -> SymExpr {
    let n = lay.dim();
    let v = row(n, &[(Layout::V, 1.0)]);
    let a = row(n, &[(Layout::A, 1.0)]);
    let mut e = axis_terms(d, lay, &vars.axis, dd);
    // Kinetic term p(m) v^2.
    let sva = sym_outer(&v, &a);
    e.add_var(vars.p0, &sva);
    e.add_var(vars.p1, &(&sva * m));
    // Descriptor: Sym(N g), g = -m a - D v - phi_d.
    let g = row(
        n,
        &[(Layout::A, -m), (Layout::V, -dmp), (lay.phi_d(), -1.0)],
    );
    for (i, &ni) in vars.n.iter().enumerate() {
        let ei = row(n, &[(i, 1.0)]);
        e.add_var(ni, &sym_outer(&ei, &g));
    }
    e
}

/// Assembles the full `global` problem for one axis.
pub fn build(d: &GlobalData) -> (Problem, GlobalVars) {
    let lay = Layout { nb: d.betas.len() };
    let n = lay.dim();
    let mut p = Problem::default();
    let axis = AxisVars::declare(&mut p, d, "");
    let p0 = p.var("p0");
    let p1 = p.var("p1");
    let nvars: Vec<usize> = (0..n).map(|i| p.var(format!("N[{i}]"))).collect();
    let vars = GlobalVars {
        axis,
        p0,
        p1,
        n: nvars,
    };
    vars.axis.constrain(&mut p, Normalise::Sum, "");
    for (name, m) in [("p(m1)", d.mass[0]), ("p(m2)", d.mass[1])] {
        let mut e = SymExpr::zeros(1);
        e.add_var(vars.p0, &DMatrix::from_element(1, 1, 1.0));
        e.add_var(vars.p1, &DMatrix::from_element(1, 1, m));
        p.psd(format!("{name} > 0"), e, 1e-6);
    }
    for &m in &d.mass {
        for &dmp in &d.damping {
            for &dd in &d.mu {
                let mut neg = SymExpr::zeros(n);
                neg.add_scaled(&psi_expr(d, lay, &vars, m, dmp, dd), -1.0);
                p.psd(
                    format!("-Psi(m={m:.4}, D={dmp:.4}, d_dot={dd})"),
                    neg,
                    PSI_MARGIN,
                );
            }
        }
    }
    (p, vars)
}

fn mat2(s: &SymVar, x: &[f64]) -> [[f64; 2]; 2] {
    let m = s.value(x);
    [[m[(0, 0)], m[(0, 1)]], [m[(1, 0)], m[(1, 1)]]]
}

/// Reads the decision variables out of a solver vector.
pub fn extract(d: &GlobalData, vars: &GlobalVars, x: &[f64]) -> GlobalSolution {
    let names: Vec<String> = nonlinearities(d, Layout { nb: d.betas.len() })
        .into_iter()
        .map(|t| t.0)
        .collect();
    GlobalSolution {
        q_a: x[vars.axis.q_a],
        q: vars.axis.q.iter().map(|&v| x[v]).collect(),
        p: [x[vars.p0], x[vars.p1]],
        r: mat2(&vars.axis.r, x),
        x: [
            [x[vars.axis.x[0]], x[vars.axis.x[1]]],
            [x[vars.axis.x[2]], x[vars.axis.x[3]]],
        ],
        q3: mat2(&vars.axis.q3, x),
        q2: mat2(&vars.axis.q2, x),
        n: vars.n.iter().map(|&v| x[v]).collect(),
        lambda: vars
            .axis
            .lambda
            .iter()
            .map(|&((j, l), v)| (names[j].clone(), names[l].clone(), x[v]))
            .collect(),
        raw: x.to_vec(),
    }
}

/// `Isat(s) = int_0^s sat_T(r) dr`.
pub fn isat(s: f64, t: f64) -> f64 {
    let a = s.abs();
    if a <= t {
        0.5 * s * s
    } else {
        t * a - 0.5 * t * t
    }
}

impl GlobalSolution {
    /// p(m) for a plant of inertia `m`.
    pub fn p_of(&self, m: f64) -> f64 {
        self.p[0] + self.p[1] * m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data() -> GlobalData {
        GlobalData {
            kp: 60.0,
            kd: 31.0,
            saturation: 40.0,
            d2: 0.055,
            mu: [-0.1, 0.1],
            mass: [11.5, 20.0],
            damping: [4.0, 6.0],
            betas: vec![0.0],
            eps: 1e-3,
        }
    }

    /// Evaluates `xi^T Psi xi` term by term by hand for one point and compares.
    #[test]
    fn psi_block_matches_hand_computed_quadratic_form() {
        let d = data();
        let (_, vars) = build(&d);
        let lay = Layout { nb: 1 };
        // A point in decision-variable space with every variable non-zero.
        let nv = *vars.n.last().unwrap() + 1;
        let xs: Vec<f64> = (0..nv)
            .map(|i| 0.1 + 0.37 * ((i * 7 % 11) as f64) - 1.0)
            .collect();
        let (m, dmp, dd) = (13.0, 5.0, 0.07);
        let psi = psi_expr(&d, lay, &vars, m, dmp, dd).eval(&xs);
        // A state.
        let xi = [0.3, -0.8, 0.9, -0.2, 0.4, 0.1, 0.05, -0.12, 0.07, 0.2];
        let xiv = nalgebra::DVector::from_row_slice(&xi);
        let got = (xiv.transpose() * &psi * &xiv)[(0, 0)];
        let [v, a, phi, psi1, phid, phi2, de, dv, de2, dv2] = xi;
        let (k, al, d2) = (d.kp, d.kd, d.d2);
        let val = |i: usize| xs[i];
        let rm = |s: &SymVar| {
            [
                [val(s.at(0, 0)), val(s.at(0, 1))],
                [val(s.at(1, 0)), val(s.at(1, 1))],
            ]
        };
        let quad = |mm: [[f64; 2]; 2], u: [f64; 2]| {
            u[0] * mm[0][0] * u[0] + 2.0 * u[0] * mm[0][1] * u[1] + u[1] * mm[1][1] * u[1]
        };
        let (r, q3, q2) = (rm(&vars.axis.r), rm(&vars.axis.q3), rm(&vars.axis.q2));
        let x = [
            [val(vars.axis.x[0]), val(vars.axis.x[1])],
            [val(vars.axis.x[2]), val(vars.axis.x[3])],
        ];
        let mut hand = val(vars.axis.q_a) * phi * (k * v + al * a);
        hand += val(vars.axis.q[0]) * psi1 * (k * v + 0.0 * a);
        hand += 2.0 * (val(vars.p0) + val(vars.p1) * m) * v * a;
        hand += d2 * quad(r, [v, a]);
        let z1 = [de, dv];
        let z2 = [de2, dv2];
        let mut zx = 0.0;
        for i in 0..2 {
            for j in 0..2 {
                zx += z1[i] * x[i][j] * z2[j];
            }
        }
        hand -= (quad(r, z1) + quad(r, z2) + 2.0 * zx) / d2;
        let w0 = [v, phi];
        let wd = [v - dv, phid];
        let w2 = [v - dv - dv2, phi2];
        hand += quad(q3, w0) - (1.0 - dd) * quad(q3, wd) + (1.0 - dd) * quad(q2, wd) - quad(q2, w2);
        let g = -m * a - dmp * v - phid;
        let nxi: f64 = vars
            .n
            .iter()
            .zip(xi.iter())
            .map(|(&i, &s)| val(i) * s)
            .sum();
        hand += 2.0 * nxi * g;
        // Slopes: (phi, alpha v), (psi1, 0), (phi_d, s_d), (phi_2, s_2).
        let s_d = -k * de + al * (v - dv);
        let s_2 = s_d - k * de2 - al * dv2;
        let o = [(phi, al * v), (psi1, 0.0), (phid, s_d), (phi2, s_2)];
        for &((j, l), var) in &vars.axis.lambda {
            let dob = o[j].0 - o[l].0;
            let ds = o[j].1 - o[l].1;
            hand += val(var) * 2.0 * dob * (ds - dob);
        }
        hand += d.eps * v * v;
        assert!(
            (got - hand).abs() < 1e-9 * (1.0 + hand.abs()),
            "{got} vs {hand}"
        );
    }

    #[test]
    fn isat_is_the_integral_of_sat() {
        let t = 2.0;
        for s in [-5.0, -2.0, -0.5, 0.0, 1.0, 2.0, 3.5] {
            let n = 20000;
            let h = s / n as f64;
            let num: f64 = (0..n)
                .map(|i| {
                    let r = (i as f64 + 0.5) * h;
                    r.clamp(-t, t) * h
                })
                .sum();
            assert!((isat(s, t) - num).abs() < 1e-6, "{s}");
        }
    }
}
