//! A small modelling layer over clarabel's SDP cones (pure, no I/O).
//!
//! A [`Problem`] holds scalar decision variables, affine symmetric matrix expressions
//! `F(x) = F0 + sum_i x_i F_i` that must be positive semidefinite (each with a solver margin),
//! linear equalities and a linear objective. [`Problem::solve`] hands it to clarabel with one
//! `PSDTriangleConeT` per matrix block (one `NonnegativeConeT` per scalar block), packed as
//! clarabel's `example_sdp.rs` does: the upper triangle by columns, off-diagonals times sqrt 2.
//! [`Problem::recheck`] re-evaluates every block at a point with nalgebra's symmetric eigen
//! decomposition, without the margins, before a solution is trusted.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};
use std::time::Instant;

/// Length of the packed upper triangle of an `n x n` symmetric matrix.
pub fn svec_len(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Packs a symmetric matrix the way clarabel's `PSDTriangleConeT` reads it: upper triangle by
/// columns, `(0,0), (0,1), (1,1), (0,2), ...`, off-diagonal entries scaled by sqrt 2.
pub fn svec(m: &DMatrix<f64>) -> Vec<f64> {
    let n = m.nrows();
    let s2 = std::f64::consts::SQRT_2;
    let mut out = Vec::with_capacity(svec_len(n));
    for j in 0..n {
        for i in 0..=j {
            let x = 0.5 * (m[(i, j)] + m[(j, i)]);
            out.push(if i == j { x } else { s2 * x });
        }
    }
    out
}

/// Inverse of [`svec`].
pub fn smat(v: &[f64], n: usize) -> DMatrix<f64> {
    assert_eq!(v.len(), svec_len(n), "packed length does not match n = {n}");
    let s2 = std::f64::consts::SQRT_2;
    let mut m = DMatrix::zeros(n, n);
    let mut k = 0;
    for j in 0..n {
        for i in 0..=j {
            let x = if i == j { v[k] } else { v[k] / s2 };
            m[(i, j)] = x;
            m[(j, i)] = x;
            k += 1;
        }
    }
    m
}

/// An affine symmetric matrix expression `F0 + sum_i x_i F_i` of size `n`.
#[derive(Debug, Clone)]
pub struct SymExpr {
    /// Size of the matrix.
    pub n: usize,
    /// Constant part F0.
    pub constant: DMatrix<f64>,
    /// Coefficient matrices, one per variable that appears (variable index, F_i).
    pub terms: Vec<(usize, DMatrix<f64>)>,
}

impl SymExpr {
    /// The zero expression of size `n`.
    pub fn zeros(n: usize) -> Self {
        Self {
            n,
            constant: DMatrix::zeros(n, n),
            terms: Vec::new(),
        }
    }

    /// Adds a constant symmetric matrix (symmetrised).
    pub fn add_const(&mut self, m: &DMatrix<f64>) {
        self.constant += 0.5 * (m + m.transpose());
    }

    /// Adds `x_var * m` (symmetrised).
    pub fn add_var(&mut self, var: usize, m: &DMatrix<f64>) {
        let sym = 0.5 * (m + m.transpose());
        if let Some((_, f)) = self.terms.iter_mut().find(|(v, _)| *v == var) {
            *f += sym;
        } else {
            self.terms.push((var, sym));
        }
    }

    /// Adds `scale * other`.
    pub fn add_scaled(&mut self, other: &SymExpr, scale: f64) {
        assert_eq!(self.n, other.n);
        self.constant += &other.constant * scale;
        for (v, f) in &other.terms {
            self.add_var(*v, &(f * scale));
        }
    }

    /// This expression placed in the diagonal block `offset..offset + self.n` of a size-`n` one
    /// (the congruence with a selection matrix), for problems that stack several sub-states.
    pub fn embed(&self, n: usize, offset: usize) -> SymExpr {
        assert!(offset + self.n <= n);
        let place = |m: &DMatrix<f64>| {
            let mut big = DMatrix::zeros(n, n);
            big.view_mut((offset, offset), (self.n, self.n))
                .copy_from(m);
            big
        };
        SymExpr {
            n,
            constant: place(&self.constant),
            terms: self.terms.iter().map(|(v, f)| (*v, place(f))).collect(),
        }
    }

    /// The value at `x`.
    pub fn eval(&self, x: &[f64]) -> DMatrix<f64> {
        let mut m = self.constant.clone();
        for (v, f) in &self.terms {
            m += f * x[*v];
        }
        m
    }
}

/// One constraint `F(x) - margin >= 0` (PSD), with a name for reports.
#[derive(Debug, Clone)]
pub struct Block {
    /// What the block is, e.g. `Psi(m2, D1, mu1)`.
    pub name: String,
    /// The expression that must be positive semidefinite for the proof.
    pub expr: SymExpr,
    /// Subtracted in the solver only: `F(x) >= margin` there, `F(x) >= 0` at the re-check.
    pub margin: DMatrix<f64>,
    /// Relative tolerance of the re-check: `lambda_min(F) >= -tol * (1 + |F|)`. Zero for
    /// blocks the solver sees with a strictly positive margin.
    pub recheck_tol: f64,
}

/// A linear semidefinite feasibility/optimisation problem in scalar variables.
#[derive(Debug, Clone, Default)]
pub struct Problem {
    /// Variable names, by index.
    pub names: Vec<String>,
    /// PSD (or, for size 1, non-negativity) constraints.
    pub blocks: Vec<Block>,
    /// Equalities `a . x = b`.
    pub equalities: Vec<(Vec<(usize, f64)>, f64)>,
    /// Linear objective to minimise (zero: feasibility).
    pub objective: Vec<(usize, f64)>,
    /// Factor the KKT system with faer's supernodal LDL instead of QDLDL: much faster when
    /// several large PSD cones make its blocks dense (the coupled problem); QDLDL otherwise.
    pub supernodal: bool,
}

/// What clarabel returned.
#[derive(Debug, Clone)]
pub struct SolveOutcome {
    /// Solver status.
    pub status: SolverStatus,
    /// Primal point (meaningful when `status` is `Solved`).
    pub x: Vec<f64>,
    /// Primal objective.
    pub objective: f64,
    /// Wall time of setup plus solve (ms).
    pub wall_ms: f64,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// The worst block of a re-check.
#[derive(Debug, Clone)]
pub struct RecheckFailure {
    /// The block's name.
    pub block: String,
    /// Its smallest eigenvalue at the solution.
    pub min_eigenvalue: f64,
    /// What was required.
    pub required: f64,
}

impl Problem {
    /// Adds a scalar variable and returns its index.
    pub fn var(&mut self, name: impl Into<String>) -> usize {
        self.names.push(name.into());
        self.names.len() - 1
    }

    /// Number of variables.
    pub fn nvar(&self) -> usize {
        self.names.len()
    }

    /// Requires `expr >= margin * I` in the solver and `expr >= 0` at the re-check.
    pub fn psd(&mut self, name: impl Into<String>, expr: SymExpr, margin: f64) {
        let n = expr.n;
        self.blocks.push(Block {
            name: name.into(),
            expr,
            margin: DMatrix::identity(n, n) * margin,
            recheck_tol: 0.0,
        });
    }

    /// Adds a block with an explicit margin matrix and re-check tolerance.
    pub fn psd_with(
        &mut self,
        name: impl Into<String>,
        expr: SymExpr,
        margin: DMatrix<f64>,
        recheck_tol: f64,
    ) {
        self.blocks.push(Block {
            name: name.into(),
            expr,
            margin,
            recheck_tol,
        });
    }

    /// Requires `x_var >= margin` (re-checked as `x_var >= 0`).
    pub fn nonneg(&mut self, var: usize, margin: f64) {
        let mut e = SymExpr::zeros(1);
        e.add_var(var, &DMatrix::from_element(1, 1, 1.0));
        let name = format!("{} >= 0", self.names[var]);
        self.psd(name, e, margin);
    }

    /// Assembles clarabel's `A x + s = b, s in K` and solves.
    pub fn solve(&self) -> SolveOutcome {
        let start = Instant::now();
        let nvar = self.nvar();
        let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nvar];
        let mut b: Vec<f64> = Vec::new();
        let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
        let mut row = 0usize;
        // Equalities first (ZeroCone).
        if !self.equalities.is_empty() {
            for (a, rhs) in &self.equalities {
                for &(v, c) in a {
                    cols[v].push((row, c));
                }
                b.push(*rhs);
                row += 1;
            }
            cones.push(SupportedConeT::ZeroConeT(self.equalities.len()));
        }
        // s = svec(F0 - margin + sum x_i F_i) = b - A x  =>  b = svec(F0 - margin), A_i = -svec(F_i).
        for blk in &self.blocks {
            let n = blk.expr.n;
            let b0 = svec(&(&blk.expr.constant - &blk.margin));
            for (v, f) in &blk.expr.terms {
                for (k, val) in svec(f).into_iter().enumerate() {
                    if val != 0.0 {
                        cols[*v].push((row + k, -val));
                    }
                }
            }
            row += b0.len();
            b.extend(b0);
            cones.push(if n == 1 {
                SupportedConeT::NonnegativeConeT(1)
            } else {
                SupportedConeT::PSDTriangleConeT(n)
            });
        }
        let (mut colptr, mut rowval, mut nzval) = (vec![0usize], Vec::new(), Vec::new());
        for c in &mut cols {
            c.sort_by_key(|e| e.0);
            // Merge duplicates (a variable appearing twice in one row).
            let mut last: Option<usize> = None;
            for &(r, v) in c.iter() {
                if last == Some(r) {
                    *nzval.last_mut().unwrap() += v;
                } else {
                    rowval.push(r);
                    nzval.push(v);
                    last = Some(r);
                }
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(row, nvar, colptr, rowval, nzval);
        let p = CscMatrix::zeros((nvar, nvar));
        let mut q = vec![0.0; nvar];
        for &(v, c) in &self.objective {
            q[v] += c;
        }
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(200)
            .direct_solve_method(if self.supernodal { "faer" } else { "qdldl" }.into())
            .build()
            .expect("static clarabel settings are valid");
        single_threaded_blas();
        let mut solver = match DefaultSolver::new(&p, &q, &a, &b, &cones, settings) {
            Ok(s) => s,
            Err(_) => {
                return SolveOutcome {
                    status: SolverStatus::NumericalError,
                    x: vec![f64::NAN; nvar],
                    objective: f64::NAN,
                    wall_ms: start.elapsed().as_secs_f64() * 1e3,
                    iterations: 0,
                }
            }
        };
        solver.solve();
        SolveOutcome {
            status: solver.solution.status,
            x: solver.solution.x.clone(),
            objective: solver.solution.obj_val,
            wall_ms: start.elapsed().as_secs_f64() * 1e3,
            iterations: solver.solution.iterations,
        }
    }

    /// Re-checks every block at `x` with symmetric eigenvalues (margins removed) and every
    /// equality to `1e-7` relative. Returns the worst failure, if any.
    pub fn recheck(&self, x: &[f64]) -> Result<(), RecheckFailure> {
        if x.len() != self.nvar() || x.iter().any(|v| !v.is_finite()) {
            return Err(RecheckFailure {
                block: "solution vector".into(),
                min_eigenvalue: f64::NAN,
                required: 0.0,
            });
        }
        for blk in &self.blocks {
            let m = blk.expr.eval(x);
            let lmin = min_eigenvalue(&m);
            let required = -blk.recheck_tol * (1.0 + m.norm());
            if lmin.is_nan() || lmin < required {
                return Err(RecheckFailure {
                    block: blk.name.clone(),
                    min_eigenvalue: lmin,
                    required,
                });
            }
        }
        for (k, (a, rhs)) in self.equalities.iter().enumerate() {
            let lhs: f64 = a.iter().map(|&(v, c)| c * x[v]).sum();
            if (lhs - rhs).abs() > 1e-7 * (1.0 + rhs.abs()) {
                return Err(RecheckFailure {
                    block: format!("equality {k}"),
                    min_eigenvalue: lhs - rhs,
                    required: 0.0,
                });
            }
        }
        Ok(())
    }

    /// Smallest eigenvalue of every block at `x` (for reports and tests).
    pub fn block_eigenvalues(&self, x: &[f64]) -> Vec<(String, f64)> {
        self.blocks
            .iter()
            .map(|b| (b.name.clone(), min_eigenvalue(&b.expr.eval(x))))
            .collect()
    }
}

/// Smallest eigenvalue of a symmetric matrix (NaN if it has non-finite entries).
pub fn min_eigenvalue(m: &DMatrix<f64>) -> f64 {
    if m.iter().any(|v| !v.is_finite()) {
        return f64::NAN;
    }
    if m.nrows() == 1 {
        return m[(0, 0)];
    }
    let sym = 0.5 * (m + m.transpose());
    sym.symmetric_eigenvalues().min()
}

/// A row vector (linear functional of the state xi) as a dense `1 x n` matrix.
pub fn row(n: usize, entries: &[(usize, f64)]) -> DMatrix<f64> {
    let mut r = DMatrix::zeros(1, n);
    for &(i, c) in entries {
        r[(0, i)] += c;
    }
    r
}

/// `Sym(a^T b) = a^T b + b^T a` for row vectors `a`, `b` (so `xi^T Sym(a^T b) xi = 2 (a xi)(b xi)`).
pub fn sym_outer(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    a.transpose() * b + b.transpose() * a
}

/// `L^T M L` for a stacked-rows matrix `L` (k x n) and a constant `k x k` matrix `M`.
pub fn congruence(l: &DMatrix<f64>, m: &DMatrix<f64>) -> DMatrix<f64> {
    l.transpose() * m * l
}

/// A symmetric matrix variable of size `k`: its `k (k + 1) / 2` scalars.
#[derive(Debug, Clone)]
pub struct SymVar {
    /// Size.
    pub k: usize,
    /// Variable index of entry (i, j), i <= j, in column order.
    pub vars: Vec<usize>,
}

impl SymVar {
    /// Declares the variable's scalars in `p`.
    pub fn new(p: &mut Problem, name: &str, k: usize) -> Self {
        let mut vars = Vec::new();
        for j in 0..k {
            for i in 0..=j {
                vars.push(p.var(format!("{name}[{i},{j}]")));
            }
        }
        Self { k, vars }
    }

    /// Variable index of entry (i, j).
    pub fn at(&self, i: usize, j: usize) -> usize {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        self.vars[j * (j + 1) / 2 + i]
    }

    /// The matrix itself as an expression (for `M >= 0`).
    pub fn expr(&self) -> SymExpr {
        let mut e = SymExpr::zeros(self.k);
        for j in 0..self.k {
            for i in 0..=j {
                let mut u = DMatrix::zeros(self.k, self.k);
                u[(i, j)] = 1.0;
                u[(j, i)] = 1.0;
                e.add_var(self.at(i, j), &u);
            }
        }
        e
    }

    /// Value at `x`.
    pub fn value(&self, x: &[f64]) -> DMatrix<f64> {
        DMatrix::from_fn(self.k, self.k, |i, j| x[self.at(i, j)])
    }
}

/// Adds `scale * L^T M L` to `e`, where `M` is a symmetric matrix variable.
pub fn add_quadratic(e: &mut SymExpr, l: &DMatrix<f64>, m: &SymVar, scale: f64) {
    for j in 0..m.k {
        for i in 0..=j {
            let mut u = DMatrix::zeros(m.k, m.k);
            u[(i, j)] = 1.0;
            u[(j, i)] = 1.0;
            e.add_var(m.at(i, j), &(congruence(l, &u) * scale));
        }
    }
}

/// Values of the variables named in `vars` at `x`.
pub fn values(vars: &[usize], x: &[f64]) -> Vec<f64> {
    vars.iter().map(|&v| x[v]).collect()
}

/// Evaluates `a . x` for a column vector of variable indices.
pub fn dvec(vars: &[usize], x: &[f64]) -> DVector<f64> {
    DVector::from_iterator(vars.len(), vars.iter().map(|&v| x[v]))
}

/// Puts OpenBLAS, under clarabel's dense kernels (the eigen-decompositions of the PSD blocks,
/// at most 37 × 37 here), on one thread, once per process. At these sizes its thread pool only
/// adds contention: with the four axes' margin searches on their own threads, `certify
/// --margins` took 115 s per axis with the pool and 6 s in all without it.
fn single_threaded_blas() {
    extern "C" {
        fn openblas_set_num_threads(threads: std::os::raw::c_int);
    }
    static ONCE: std::sync::Once = std::sync::Once::new();
    // SAFETY: OpenBLAS's documented setter, linked through openblas-src; it takes a thread
    // count and is called once, before this process's first solve.
    ONCE.call_once(|| unsafe { openblas_set_num_threads(1) });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svec_order_and_scaling_match_clarabel_example() {
        // clarabel's example_sdp.rs packs a 3x3 matrix as (0,0),(0,1),(1,1),(0,2),(1,2),(2,2)
        // with sqrt 2 on the off-diagonals.
        let m = DMatrix::from_row_slice(3, 3, &[1., 2., 4., 2., 3., 5., 4., 5., 6.]);
        let s2 = std::f64::consts::SQRT_2;
        assert_eq!(svec(&m), vec![1., 2. * s2, 3., 4. * s2, 5. * s2, 6.]);
        assert_eq!(smat(&svec(&m), 3), m);
    }

    #[test]
    fn packing_is_what_clarabel_reads_off_diagonal() {
        // min x s.t. [[x, 1], [1, 2]] >= 0  has x* = 1/2. A packing without the sqrt 2 would
        // make clarabel see an off-diagonal 1/sqrt 2 and return 1/4.
        let mut p = Problem::default();
        let x = p.var("x");
        let mut e = SymExpr::zeros(2);
        e.add_const(&DMatrix::from_row_slice(2, 2, &[0., 1., 1., 2.]));
        e.add_var(x, &DMatrix::from_row_slice(2, 2, &[1., 0., 0., 0.]));
        p.psd("M", e, 0.0);
        p.objective = vec![(x, 1.0)];
        let out = p.solve();
        assert_eq!(out.status, SolverStatus::Solved);
        assert!((out.x[0] - 0.5).abs() < 1e-6, "x = {}", out.x[0]);
    }

    #[test]
    fn largest_eigenvalue_by_sdp_matches_nalgebra() {
        // min t s.t. t I - A >= 0  gives t = lambda_max(A) for a dense 4x4 A.
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                2.0, -1.0, 0.5, 0.3, -1.0, 3.0, 0.2, -0.7, 0.5, 0.2, 1.0, 0.4, 0.3, -0.7, 0.4, -2.0,
            ],
        );
        let mut p = Problem::default();
        let t = p.var("t");
        let mut e = SymExpr::zeros(4);
        e.add_const(&(-&a));
        e.add_var(t, &DMatrix::identity(4, 4));
        p.psd("tI - A", e, 0.0);
        p.objective = vec![(t, 1.0)];
        let out = p.solve();
        assert_eq!(out.status, SolverStatus::Solved);
        let lmax = a.clone().symmetric_eigenvalues().max();
        assert!((out.x[0] - lmax).abs() < 1e-6, "{} vs {lmax}", out.x[0]);
        // The optimum sits on the boundary (margin 0): the re-check accepts a point just inside.
        p.recheck(&[out.x[0] + 1e-6]).unwrap();
        // A point below lambda_max fails the re-check.
        assert!(p.recheck(&[lmax - 1e-3]).is_err());
    }

    #[test]
    fn infeasible_problem_is_reported_as_such() {
        // x >= 1 and [[-x, 0], [0, 1]] >= 0 cannot both hold.
        let mut p = Problem::default();
        let x = p.var("x");
        let mut e = SymExpr::zeros(1);
        e.add_var(x, &DMatrix::from_element(1, 1, 1.0));
        e.add_const(&DMatrix::from_element(1, 1, -1.0));
        p.psd("x - 1", e, 0.0);
        let mut m = SymExpr::zeros(2);
        m.add_var(x, &DMatrix::from_row_slice(2, 2, &[-1., 0., 0., 0.]));
        m.add_const(&DMatrix::from_row_slice(2, 2, &[0., 0., 0., 1.]));
        p.psd("M", m, 0.0);
        let out = p.solve();
        assert_eq!(out.status, SolverStatus::PrimalInfeasible);
    }

    #[test]
    fn symvar_quadratic_form() {
        let mut p = Problem::default();
        let m = SymVar::new(&mut p, "M", 2);
        let l = DMatrix::from_row_slice(2, 3, &[1., 0., 2., 0., 1., -1.]);
        let mut e = SymExpr::zeros(3);
        add_quadratic(&mut e, &l, &m, 2.0);
        let x = vec![3.0, 0.5, 1.0]; // M = [[3, 0.5], [0.5, 1]]
        let mv = m.value(&x);
        let expect = l.transpose() * mv * &l * 2.0;
        assert!((e.eval(&x) - expect).norm() < 1e-12);
    }
}
