//! Falsification tools (pure): a per-axis simulator of the delayed saturated loop the
//! certificate is about, and the `global` and `coupled` functionals V evaluated along a
//! trajectory.
//!
//! Plant: `m a = -(lambda + c |v|) v - sat_T(k e(t - d(t)) + alpha v(t - d(t)))`, fixed-step RK4,
//! the delayed state read from the stored trajectory by linear interpolation. The history before
//! t = 0 is the consistent constant-velocity one, `e(th) = e0 + v0 th`, `v(th) = v0`, `a = 0`.

use super::coupled::{CoupledData, CoupledSolution};
use super::global::{isat, GlobalData, GlobalSolution};
use nalgebra::{Matrix3, Vector3};

/// One axis's plant for a simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisSim {
    /// Inertia m.
    pub mass: f64,
    /// Linear damping lambda.
    pub lambda: f64,
    /// Quadratic damping c.
    pub quad: f64,
    /// k.
    pub kp: f64,
    /// alpha.
    pub kd: f64,
    /// T.
    pub saturation: f64,
}

/// A simulated run, sampled every `h` from `-history` (the initial function) to the end.
#[derive(Debug, Clone)]
pub struct Run {
    /// Step (s).
    pub h: f64,
    /// Number of samples before t = 0 (the initial function), so index `n0` is t = 0.
    pub n0: usize,
    /// Position error.
    pub e: Vec<f64>,
    /// Velocity.
    pub v: Vec<f64>,
    /// Acceleration.
    pub a: Vec<f64>,
    /// The delay in force at each sample.
    pub d: Vec<f64>,
}

impl Run {
    /// Time of sample `i`.
    pub fn t(&self, i: usize) -> f64 {
        (i as f64 - self.n0 as f64) * self.h
    }

    fn interp(&self, xs: &[f64], t: f64) -> f64 {
        let s = t / self.h + self.n0 as f64;
        let s = s.max(0.0);
        let i = (s.floor() as usize).min(xs.len() - 1);
        let f = s - i as f64;
        if i + 1 < xs.len() {
            xs[i] * (1.0 - f) + xs[i + 1] * f
        } else {
            xs[i]
        }
    }
}

impl AxisSim {
    fn accel(&self, v: f64, e_d: f64, v_d: f64) -> f64 {
        let s = (self.kp * e_d + self.kd * v_d).clamp(-self.saturation, self.saturation);
        (-(self.lambda + self.quad * v.abs()) * v - s) / self.mass
    }

    /// Flies from (e0, v0) for `duration` with step `h` and delay profile `delay(t)`; `history`
    /// is how long the initial function is stored (at least the largest delay).
    pub fn run(
        &self,
        e0: f64,
        v0: f64,
        duration: f64,
        h: f64,
        history: f64,
        delay: impl Fn(f64) -> f64,
    ) -> Run {
        let n0 = (history / h).ceil() as usize;
        let steps = (duration / h).ceil() as usize;
        let mut run = Run {
            h,
            n0,
            e: Vec::with_capacity(n0 + steps + 1),
            v: Vec::with_capacity(n0 + steps + 1),
            a: Vec::with_capacity(n0 + steps + 1),
            d: Vec::with_capacity(n0 + steps + 1),
        };
        for i in 0..n0 {
            let th = (i as f64 - n0 as f64) * h;
            run.e.push(e0 + v0 * th);
            run.v.push(v0);
            run.a.push(0.0);
            run.d.push(delay(th.max(0.0)));
        }
        let (mut e, mut v) = (e0, v0);
        for k in 0..steps {
            let t = k as f64 * h;
            // The delayed state at the RK4 stages: t, t + h/2, t + h; the current sample is
            // provisionally stored so that interpolation inside [t, t + h] uses it.
            let at = |run: &Run, tt: f64| {
                let td = tt - delay(tt);
                (run.interp(&run.e, td), run.interp(&run.v, td))
            };
            run.e.push(e);
            run.v.push(v);
            let (ed0, vd0) = at(&run, t);
            let a0 = self.accel(v, ed0, vd0);
            run.a.push(a0);
            run.d.push(delay(t));
            let (edh, vdh) = at(&run, t + 0.5 * h);
            let (ed1, vd1) = at(&run, t + h);
            let k1v = a0;
            let k1e = v;
            let k2v = self.accel(v + 0.5 * h * k1v, edh, vdh);
            let k2e = v + 0.5 * h * k1v;
            let k3v = self.accel(v + 0.5 * h * k2v, edh, vdh);
            let k3e = v + 0.5 * h * k2v;
            let k4v = self.accel(v + h * k3v, ed1, vd1);
            let k4e = v + h * k3v;
            e += h / 6.0 * (k1e + 2.0 * k2e + 2.0 * k3e + k4e);
            v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        }
        let t = steps as f64 * h;
        run.e.push(e);
        run.v.push(v);
        let td = t - delay(t);
        let (ed, vd) = (run.interp(&run.e, td), run.interp(&run.v, td));
        run.a.push(self.accel(v, ed, vd));
        run.d.push(delay(t));
        run
    }
}

/// Evaluates the `global` functional V at sample `i` of a run (needs `d2` of history before i).
pub fn global_functional(
    data: &GlobalData,
    sol: &GlobalSolution,
    mass: f64,
    run: &Run,
    i: usize,
) -> f64 {
    let (k, al, t) = (data.kp, data.kd, data.saturation);
    let h = run.h;
    let n2 = (data.d2 / h).round() as usize;
    assert!(i >= n2, "not enough history for V at sample {i}");
    let (e, v) = (run.e[i], run.v[i]);
    let mut val = sol.q_a * isat(k * e + al * v, t);
    for (qi, b) in sol.q.iter().zip(&data.betas) {
        val += qi * isat(k * e + b * v, t);
    }
    val += sol.p_of(mass) * v * v;
    let quad = |m: &[[f64; 2]; 2], x: f64, y: f64| {
        m[0][0] * x * x + 2.0 * m[0][1] * x * y + m[1][1] * y * y
    };
    let phi = |j: usize| (k * run.e[j] + al * run.v[j]).clamp(-t, t);
    // Split point of [t - d2, t] at t - d(t), in samples from the start of the window.
    let d = run.d[i].min(data.d2);
    let split = (data.d2 - d) / h;
    let mut dbl = 0.0;
    let mut q2 = 0.0;
    let mut q3 = 0.0;
    let start = i - n2;
    for s in 0..n2 {
        // Trapezoid on [s, s+1] (window-relative), the weight (s - (t - d2)) included.
        let (j0, j1) = (start + s, start + s + 1);
        let r0 = quad(&sol.r, run.v[j0], run.a[j0]) * (s as f64 * h);
        let r1 = quad(&sol.r, run.v[j1], run.a[j1]) * ((s + 1) as f64 * h);
        dbl += 0.5 * h * (r0 + r1);
        let w0q2 = quad(&sol.q2, run.v[j0], phi(j0));
        let w1q2 = quad(&sol.q2, run.v[j1], phi(j1));
        let w0q3 = quad(&sol.q3, run.v[j0], phi(j0));
        let w1q3 = quad(&sol.q3, run.v[j1], phi(j1));
        // Fraction of this interval before the split (Q2) and after it (Q3).
        let f = (split - s as f64).clamp(0.0, 1.0);
        q2 += 0.5 * h * (w0q2 + w1q2) * f;
        q3 += 0.5 * h * (w0q3 + w1q3) * (1.0 - f);
    }
    val + dbl + q2 + q3
}

/// The largest increase of V between consecutive evaluations every `stride` samples from t = 0
/// on, relative to V(0): `max_j (V_{j+1} - V_j) / V(0)`, and V(0).
pub fn largest_increase(
    data: &GlobalData,
    sol: &GlobalSolution,
    mass: f64,
    run: &Run,
    stride: usize,
) -> (f64, f64) {
    let n2 = (data.d2 / run.h).round() as usize;
    let first = run.n0.max(n2);
    let v0 = global_functional(data, sol, mass, run, first);
    let mut prev = v0;
    let mut worst = f64::NEG_INFINITY;
    let mut i = first + stride;
    while i < run.e.len() {
        let vi = global_functional(data, sol, mass, run, i);
        worst = worst.max((vi - prev) / v0.max(1e-300));
        prev = vi;
        i += stride;
    }
    (worst, v0)
}

/// Evaluates the `coupled` functional at sample `i` of the x, y and yaw runs (world-frame
/// errors, velocities, accelerations and the delay), with `m_bar` the vehicle's world-frame
/// inertia `J diag(m_u, m_v, I_z) J^T` at that instant.
pub fn coupled_functional(
    data: &CoupledData,
    sol: &CoupledSolution,
    runs: [&Run; 3],
    i: usize,
    m_bar: &Matrix3<f64>,
) -> f64 {
    let val: f64 = (data.axes.iter().zip(&sol.axes).zip(runs))
        .map(|((d, s), run)| global_functional(d, s, 0.0, run, i))
        .sum();
    let v = Vector3::new(runs[0].v[i], runs[1].v[i], runs[2].v[i]);
    let p0 = Matrix3::from_diagonal(&Vector3::new(sol.p0_xy, sol.p0_xy, sol.p0_yaw));
    val + (v.transpose() * (p0 + m_bar * sol.p1) * v)[(0, 0)]
}
