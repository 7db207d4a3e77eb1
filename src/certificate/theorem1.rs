//! The `theorem1` formulation: the paper's Theorem 1 as reconstructed in docs/certificate.md
//! (part A), per axis (n = 1, J = 1 ellipsoid, Lemma 1 with the two saturation vertices).
//!
//! `xi = [v, e, v_d, e_2, e_d, nu1, nu2]`, `v_d = v(t-d)`, `e_2 = e(t-d2)`, `e_d = e(t-d)`,
//! `nu1 = (1/d) int_{t-d}^t e`, `nu2 = (1/(d2-d)) int_{t-d2}^{t-d} e`.
//! `V = m v^2 + W e^2 + int_{t-d2}^{t-d} S e^2 + int_{-d2}^0 int_{t+th}^t R v^2 + d^2 U nu1^2
//!  + (d2-d)^2 Z nu2^2 + int_{t-d}^t L v^2`. The level set is `V <= rho` (rho = 1/sigma), the
//! ellipsoid `W e^2 + kappa_min v^2 <= rho` must lie inside `|H_k e + H_alpha v| <= T`, and
//! `Gamma_delta = (c1 delta1^2 + c2 delta2^2) / rho <= 1` certifies an initial condition.

use super::bounds::AxisPlant;
use super::sdp::{row, sym_outer, Problem, SymExpr};
use crate::params::DelayBounds;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Everything one axis's `theorem1` LMIs are built from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Theorem1Data {
    /// k.
    pub kp: f64,
    /// alpha.
    pub kd: f64,
    /// T.
    pub saturation: f64,
    /// [d1, d2].
    pub d: [f64; 2],
    /// [mu1, mu2].
    pub mu: [f64; 2],
    /// [kappa_min, kappa_max] (the inertia range).
    pub kappa: [f64; 2],
    /// lambda_a, the smallest damping.
    pub lambda_a: f64,
    /// Dissipation proved in v (Phi + eps v^2 <= 0).
    pub eps: f64,
}

impl Theorem1Data {
    /// From an axis's plant bounds and the delay bounds.
    pub fn new(plant: &AxisPlant, delay: &DelayBounds, eps: f64) -> Self {
        Self {
            kp: plant.kp,
            kd: plant.kd,
            saturation: plant.saturation,
            d: [delay.d1, delay.d2],
            mu: [delay.mu1, delay.mu2],
            kappa: plant.mass,
            lambda_a: plant.damping[0],
            eps,
        }
    }
}

/// Indices of the decision variables.
#[derive(Debug, Clone)]
pub struct Theorem1Vars {
    /// W (e^2 weight, the ellipsoid's e axis).
    pub w: usize,
    /// S.
    pub s: usize,
    /// R.
    pub r: usize,
    /// U.
    pub u: usize,
    /// Z.
    pub z: usize,
    /// L.
    pub l: usize,
    /// X (2x2 full, row-major) of the reciprocally convex bound.
    pub x: [usize; 4],
    /// H_k, H_alpha of Lemma 1.
    pub h: [usize; 2],
}

/// Decision variables of a solved axis, and what they certify.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Theorem1Solution {
    /// W.
    pub w: f64,
    /// S, R, U, Z, L.
    pub s: f64,
    /// R.
    pub r: f64,
    /// U.
    pub u: f64,
    /// Z.
    pub z: f64,
    /// L.
    pub l: f64,
    /// X (row-major).
    pub x: [[f64; 2]; 2],
    /// [H_k, H_alpha].
    pub h: [f64; 2],
    /// Level rho of `V <= rho`.
    pub rho: f64,
    /// Gamma coefficients: `Gamma_delta = (c1 delta1^2 + c2 delta2^2) / rho`.
    pub c1: f64,
    /// Velocity coefficient c2.
    pub c2: f64,
    /// Largest |e0| certified from rest: sqrt(rho / c1).
    pub delta_max: f64,
    /// The raw solver vector.
    pub raw: Vec<f64>,
}

/// Number of entries of xi.
pub const DIM: usize = 7;
const V: usize = 0;
const E: usize = 1;
const VD: usize = 2;
const E2: usize = 3;
const ED: usize = 4;
const NU1: usize = 5;
const NU2: usize = 6;

fn scalar(p: &mut Problem, name: &str) -> usize {
    p.var(name)
}

/// `Phi(E, d, d_dot) + eps v^2` as an affine expression. `saturated` selects Lemma 1's vertex
/// `E = 0` (the auxiliary feedback H) instead of `E = 1` (the PD law itself).
pub fn phi_expr(
    dat: &Theorem1Data,
    vars: &Theorem1Vars,
    saturated: bool,
    d: f64,
    dd: f64,
) -> SymExpr {
    let n = DIM;
    let d2 = dat.d[1];
    let v = row(n, &[(V, 1.0)]);
    let mut e = SymExpr::zeros(n);
    // V1' <= 2 v [(-E k + E^- H_k) e_d + (-E alpha + E^- H_alpha) v_d] - 2 lambda_a v^2.
    if saturated {
        e.add_var(vars.h[0], &sym_outer(&v, &row(n, &[(ED, 1.0)])));
        e.add_var(vars.h[1], &sym_outer(&v, &row(n, &[(VD, 1.0)])));
    } else {
        e.add_const(&sym_outer(&v, &row(n, &[(ED, -dat.kp), (VD, -dat.kd)])));
    }
    e.add_const(&(v.transpose() * &v * (-2.0 * dat.lambda_a)));
    // V2' = 2 W v e.
    e.add_var(vars.w, &sym_outer(&v, &row(n, &[(E, 1.0)])));
    // V3' = (1 - d_dot) S e_d^2 - S e_2^2.
    let ed = row(n, &[(ED, 1.0)]);
    let e2 = row(n, &[(E2, 1.0)]);
    e.add_var(
        vars.s,
        &(ed.transpose() * &ed * (1.0 - dd) - e2.transpose() * &e2),
    );
    // V4' <= d2 R v^2 - (1/d2) rho^T Theta rho.
    e.add_var(vars.r, &(v.transpose() * &v * d2));
    let rho = [
        row(n, &[(E, 1.0), (ED, -1.0)]),
        row(n, &[(E, 1.0), (ED, 1.0), (NU1, -2.0)]),
        row(n, &[(ED, 1.0), (E2, -1.0)]),
        row(n, &[(ED, 1.0), (E2, 1.0), (NU2, -2.0)]),
    ];
    // Theta = [[R, 0, X], [0, 3R, .], [X^T, R, 0], [., 0, 3R]]: diagonal part in R, X coupling.
    let diag_r = rho[0].transpose() * &rho[0]
        + rho[1].transpose() * &rho[1] * 3.0
        + rho[2].transpose() * &rho[2]
        + rho[3].transpose() * &rho[3] * 3.0;
    e.add_var(vars.r, &(diag_r * (-1.0 / d2)));
    for i in 0..2 {
        for j in 0..2 {
            e.add_var(
                vars.x[2 * i + j],
                &(sym_outer(&rho[i], &rho[2 + j]) * (-1.0 / d2)),
            );
        }
    }
    // V5' = 2 d U nu1 (e - (1 - d_dot) e_d) + 2 (d2 - d) Z nu2 ((1 - d_dot) e_d - e_2).
    let nu1 = row(n, &[(NU1, 1.0)]);
    let nu2 = row(n, &[(NU2, 1.0)]);
    e.add_var(
        vars.u,
        &(sym_outer(&nu1, &row(n, &[(E, 1.0), (ED, -(1.0 - dd))])) * d),
    );
    e.add_var(
        vars.z,
        &(sym_outer(&nu2, &row(n, &[(ED, 1.0 - dd), (E2, -1.0)])) * (d2 - d)),
    );
    // V6' = L v^2 - (1 - d_dot) L v_d^2.
    let vd = row(n, &[(VD, 1.0)]);
    e.add_var(
        vars.l,
        &(v.transpose() * &v - vd.transpose() * &vd * (1.0 - dd)),
    );
    e.add_const(&(v.transpose() * &v * dat.eps));
    e
}

/// The direction `v = v_d = 0`, `e = e_d = e_2 = nu1 = nu2`: `Phi` is zero along it at
/// `d_dot = 0` whatever the variables (docs/certificate.md, finding 3), so no strict margin
/// is asked for along it.
pub fn null_direction() -> DMatrix<f64> {
    let mut u = DMatrix::zeros(DIM, 1);
    for i in [E, E2, ED, NU1, NU2] {
        u[(i, 0)] = 1.0 / 5f64.sqrt();
    }
    u
}

/// Assembles the feasibility problem for one axis at a fixed `sigma = 1/rho`. With `sigma` None the containment constraint is left out and the problem is a
/// pure feasibility test of `Phi` (H free), which larger sigma only approaches.
pub fn build(dat: &Theorem1Data, sigma: Option<f64>) -> (Problem, Theorem1Vars) {
    let mut p = Problem::default();
    let vars = Theorem1Vars {
        w: scalar(&mut p, "W"),
        s: scalar(&mut p, "S"),
        r: scalar(&mut p, "R"),
        u: scalar(&mut p, "U"),
        z: scalar(&mut p, "Z"),
        l: scalar(&mut p, "L"),
        x: [
            p.var("X[0,0]"),
            p.var("X[0,1]"),
            p.var("X[1,0]"),
            p.var("X[1,1]"),
        ],
        h: [p.var("H_k"), p.var("H_alpha")],
    };
    // Structural eliminations (docs/certificate.md, findings 2 and 3): along the constant-error
    // direction u, Phi's quadratic form is -d_dot (S + 2 d U - 2 (d2 - d) Z) c^2, and -Phi >= 0
    // needs -Phi u = 0 wherever that form vanishes, which forces W = k (E = 1) and
    // H_k = -W (E = 0) when d_dot = 0 is in [mu1, mu2], and S = U = Z = 0 when mu1 < 0 < mu2.
    // Left implicit they remove the interior of the feasible set and the interior-point solver
    // stalls; they are stated as equalities (exact when d_dot = 0 is allowed, a restriction
    // otherwise) and snapped to exactly these values before the re-check.
    let fixed = fixed_values(dat, &vars);
    for &(v, val) in &fixed {
        p.equalities.push((vec![(v, 1.0)], val));
    }
    for v in [vars.w, vars.s, vars.r, vars.u, vars.z, vars.l] {
        if !fixed.iter().any(|f| f.0 == v) {
            p.nonneg(v, 1e-9);
        }
    }
    // Theta_bar = [[R~, X], [X^T, R~]] >= 0 with R~ = diag(R, 3R).
    let mut theta = SymExpr::zeros(4);
    let mut dr = DMatrix::zeros(4, 4);
    dr[(0, 0)] = 1.0;
    dr[(1, 1)] = 3.0;
    dr[(2, 2)] = 1.0;
    dr[(3, 3)] = 3.0;
    theta.add_var(vars.r, &dr);
    for i in 0..2 {
        for j in 0..2 {
            let mut u = DMatrix::zeros(4, 4);
            u[(i, 2 + j)] = 1.0;
            u[(2 + j, i)] = 1.0;
            theta.add_var(vars.x[2 * i + j], &u);
        }
    }
    p.psd("Theta_bar >= 0", theta, 1e-9);
    // Containment: [[W, 0, H_k], [0, kappa_min, H_alpha], [H_k, H_alpha, T^2 sigma]] >= 0.
    if let Some(sigma) = sigma {
        let mut c = SymExpr::zeros(3);
        let mut u = DMatrix::zeros(3, 3);
        u[(0, 0)] = 1.0;
        c.add_var(vars.w, &u);
        let mut k0 = DMatrix::zeros(3, 3);
        k0[(1, 1)] = dat.kappa[0];
        k0[(2, 2)] = dat.saturation * dat.saturation * sigma;
        c.add_const(&k0);
        for (i, &h) in vars.h.iter().enumerate() {
            let mut u = DMatrix::zeros(3, 3);
            u[(i, 2)] = 1.0;
            u[(2, i)] = 1.0;
            c.add_var(h, &u);
        }
        p.psd("ellipsoid inside L(H)", c, 1e-9);
    }
    // Phi + eps v^2 <= 0 at both saturation vertices and the four (d, d_dot) vertices.
    let un = null_direction();
    let margin = (DMatrix::identity(DIM, DIM) - &un * un.transpose()) * 1e-7;
    for saturated in [false, true] {
        for &d in &dat.d {
            for &dd in &dat.mu {
                let mut neg = SymExpr::zeros(DIM);
                neg.add_scaled(&phi_expr(dat, &vars, saturated, d, dd), -1.0);
                let name = format!(
                    "-Phi(E={}, d={d}, d_dot={dd})",
                    if saturated { 0 } else { 1 }
                );
                p.psd_with(name, neg, margin.clone(), 1e-9);
            }
        }
    }
    // A feasibility problem: with W and H_k fixed, c1 is k plus the small S, U, Z terms, and an
    // objective pushing S, U, Z to 0 drives the solver onto a face with no interior.
    (p, vars)
}

/// The variables fixed by the structural eliminations, with their values.
pub fn fixed_values(dat: &Theorem1Data, vars: &Theorem1Vars) -> Vec<(usize, f64)> {
    let mut f = vec![(vars.w, dat.kp), (vars.h[0], -dat.kp)];
    if dat.mu[0] < 0.0 && dat.mu[1] > 0.0 {
        f.extend([(vars.s, 0.0), (vars.u, 0.0), (vars.z, 0.0)]);
    }
    f
}

/// Weights of c1 = W + (d2-d1) S + d2^2 U + (d2-d1)^2 Z and of c2's R and L terms
/// (c2 = kappa_max + d2^2/2 R + d2 L).
pub fn coefficient_weights(d1: f64, d2: f64) -> ([f64; 4], [f64; 2]) {
    (
        [1.0, d2 - d1, d2 * d2, (d2 - d1) * (d2 - d1)],
        [0.5 * d2 * d2, d2],
    )
}

/// Reads the variables and the Gamma coefficients out of a solver vector.
pub fn extract(dat: &Theorem1Data, vars: &Theorem1Vars, sigma: f64, x: &[f64]) -> Theorem1Solution {
    let (c1w, c2w) = coefficient_weights(dat.d[0], dat.d[1]);
    let (w, s, r, u, z, l) = (
        x[vars.w], x[vars.s], x[vars.r], x[vars.u], x[vars.z], x[vars.l],
    );
    let c1 = c1w[0] * w + c1w[1] * s + c1w[2] * u + c1w[3] * z;
    let c2 = dat.kappa[1] + c2w[0] * r + c2w[1] * l;
    let rho = 1.0 / sigma;
    Theorem1Solution {
        w,
        s,
        r,
        u,
        z,
        l,
        x: [[x[vars.x[0]], x[vars.x[1]]], [x[vars.x[2]], x[vars.x[3]]]],
        h: [x[vars.h[0]], x[vars.h[1]]],
        rho,
        c1,
        c2,
        delta_max: (rho / c1).sqrt(),
        raw: x.to_vec(),
    }
}

/// Builds the quadratic form of `Phi` by hand (for tests): `xi^T Phi xi` at given values.
#[cfg(test)]
#[allow(clippy::too_many_arguments)]
fn phi_by_hand(
    dat: &Theorem1Data,
    sol: &[f64; 14],
    saturated: bool,
    d: f64,
    dd: f64,
    xi: &[f64; 7],
) -> f64 {
    let [w, s, r, u, z, l, x00, x01, x10, x11, hk, ha, _, _] = *sol;
    let [v, e, vd, e2, ed, nu1, nu2] = *xi;
    let d2 = dat.d[1];
    let mut f = if saturated {
        2.0 * v * (hk * ed + ha * vd)
    } else {
        2.0 * v * (-dat.kp * ed - dat.kd * vd)
    };
    f -= 2.0 * dat.lambda_a * v * v;
    f += 2.0 * w * v * e;
    f += (1.0 - dd) * s * ed * ed - s * e2 * e2;
    let rh = [e - ed, e + ed - 2.0 * nu1, ed - e2, ed + e2 - 2.0 * nu2];
    let theta = [
        [r, 0.0, x00, x01],
        [0.0, 3.0 * r, x10, x11],
        [x00, x10, r, 0.0],
        [x01, x11, 0.0, 3.0 * r],
    ];
    let mut q = 0.0;
    for i in 0..4 {
        for j in 0..4 {
            q += rh[i] * theta[i][j] * rh[j];
        }
    }
    f += d2 * r * v * v - q / d2;
    f += 2.0 * d * u * nu1 * (e - (1.0 - dd) * ed)
        + 2.0 * (d2 - d) * z * nu2 * ((1.0 - dd) * ed - e2);
    f += l * v * v - (1.0 - dd) * l * vd * vd;
    f + dat.eps * v * v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phi_block_matches_hand_computed_quadratic_form() {
        let dat = Theorem1Data {
            kp: 60.0,
            kd: 31.0,
            saturation: 1.0,
            d: [0.027, 0.055],
            mu: [0.001, 0.003],
            kappa: [1.0, 2.0],
            lambda_a: 0.5,
            eps: 1e-3,
        };
        let (_, vars) = build(&dat, Some(1.0));
        let sol = [
            0.7, 0.3, 1.1, 0.2, 0.4, 0.9, 0.05, -0.3, 0.12, 0.6, -2.0, 0.8, 0.0, 0.0,
        ];
        let xi = [0.3, -0.7, 0.25, 0.4, -0.1, 0.6, -0.35];
        let xiv = nalgebra::DVector::from_row_slice(&xi);
        for saturated in [false, true] {
            for (d, dd) in [(0.027, 0.001), (0.055, 0.003), (0.04, -0.05)] {
                let phi = phi_expr(&dat, &vars, saturated, d, dd).eval(&sol);
                let got = (xiv.transpose() * &phi * &xiv)[(0, 0)];
                let hand = phi_by_hand(&dat, &sol, saturated, d, dd, &xi);
                assert!(
                    (got - hand).abs() < 1e-10,
                    "{saturated} {d} {dd}: {got} vs {hand}"
                );
            }
        }
    }

    #[test]
    fn phi_vanishes_along_the_null_direction_at_zero_delay_rate() {
        let dat = Theorem1Data {
            kp: 5.0,
            kd: 3.0,
            saturation: 1.0,
            d: [0.01, 0.05],
            mu: [-0.1, 0.1],
            kappa: [1.0, 2.0],
            lambda_a: 4.0,
            eps: 0.0,
        };
        let (_, vars) = build(&dat, Some(1.0));
        let sol = [
            0.7, 0.3, 1.1, 0.2, 0.4, 0.9, 0.05, -0.3, 0.12, 0.6, -2.0, 0.8, 0.0, 0.0,
        ];
        let u = null_direction();
        let phi = phi_expr(&dat, &vars, true, 0.03, 0.0).eval(&sol);
        assert!((u.transpose() * phi * &u)[(0, 0)].abs() < 1e-12);
    }
}
