//! Symmetry reduction of an SDP [`Problem`] (pure): the problem restricted to the decision
//! variables a symmetry group leaves fixed, each LMI block split into the diagonal blocks the
//! restriction makes it block-diagonal in, copies dropped.
//!
//! Soundness does not rest on the group argument: [`reduce`] *checks* on the substituted
//! expressions that every block really is block-diagonal in the given parts and that every
//! copy equals its representative (else it refuses), so a point of the reduced problem
//! satisfies every block of the full one exactly when it satisfies the kept parts. The caller
//! re-checks the expanded point against the full problem anyway ([`Reduction::expand`]).
//!
//! Exactness (no feasible point lost) is the group argument: when a finite group acts on the
//! variables and on the state of every block so that the set of LMIs (with their margins) is
//! mapped to itself, the group average of a feasible point is feasible and fixed by the group,
//! hence a point of the restricted problem (docs/certificate.md, "Solving the coupled problem").

use super::sdp::{Block, Problem, SymExpr};
use nalgebra::DMatrix;

/// How each variable of the full problem is expressed in the reduced ones.
#[derive(Debug, Clone)]
pub struct Reduction {
    /// Per full variable: `coeff * y[index]`, or `None` for a variable fixed at 0.
    pub map: Vec<Option<(usize, f64)>>,
    /// Names of the reduced variables.
    pub names: Vec<String>,
}

/// How one block of the full problem splits under the restriction.
#[derive(Debug, Clone, PartialEq)]
pub struct Split {
    /// Index sets of the diagonal blocks kept (each becomes a block of the reduced problem).
    pub keep: Vec<Vec<usize>>,
    /// Index sets that must equal a kept one (same order of indices): `(indices, kept part)`.
    pub copies: Vec<(Vec<usize>, usize)>,
}

impl Split {
    /// The block is kept whole.
    pub fn whole(n: usize) -> Self {
        Self {
            keep: vec![(0..n).collect()],
            copies: Vec::new(),
        }
    }
}

/// Why a reduction was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReduceError {
    /// The parts of a split do not cover the block's indices exactly once.
    #[error("block {0}: the parts do not partition its indices")]
    NotAPartition(String),
    /// Two different parts are coupled by a non-zero entry.
    #[error("block {block}: parts {a} and {b} are coupled ({size:.3e})")]
    Coupled {
        /// The block.
        block: String,
        /// One part.
        a: usize,
        /// The other part (copies numbered after the kept parts).
        b: usize,
        /// Largest coupling entry.
        size: f64,
    },
    /// A copy differs from its representative.
    #[error("block {block}: a copy differs from part {part} ({size:.3e})")]
    NotACopy {
        /// The block.
        block: String,
        /// The kept part it should equal.
        part: usize,
        /// Largest difference.
        size: f64,
    },
    /// The problem does not have the symmetry (e.g. the x and y axes differ).
    #[error("the problem does not have the symmetry")]
    Asymmetric,
    /// The problem has equalities (not needed so far, so not handled).
    #[error("equality constraints are not reduced")]
    Equalities,
}

impl Reduction {
    /// The full variable vector of a reduced point.
    pub fn expand(&self, y: &[f64]) -> Vec<f64> {
        self.map
            .iter()
            .map(|m| m.map_or(0.0, |(i, c)| c * y[i]))
            .collect()
    }

    /// The reduced point of a full one: each reduced variable the mean of the full variables
    /// that map to it (over a group orbit, this is the group average).
    pub fn restrict(&self, x: &[f64]) -> Vec<f64> {
        let mut sum = vec![0.0; self.names.len()];
        let mut count = vec![0usize; self.names.len()];
        for (v, m) in self.map.iter().enumerate() {
            if let Some((i, c)) = m {
                sum[*i] += x[v] / c;
                count[*i] += 1;
            }
        }
        sum.iter()
            .zip(&count)
            .map(|(s, &k)| s / k.max(1) as f64)
            .collect()
    }

    fn substitute(&self, e: &SymExpr) -> SymExpr {
        let mut out = SymExpr::zeros(e.n);
        out.constant = e.constant.clone();
        for (v, f) in &e.terms {
            if let Some((i, c)) = self.map[*v] {
                out.add_var(i, &(f * c));
            }
        }
        out
    }
}

fn sub(m: &DMatrix<f64>, rows: &[usize], cols: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), cols.len(), |i, j| m[(rows[i], cols[j])])
}

/// Every matrix of an expression (constant first, then the terms).
fn matrices(e: &SymExpr) -> impl Iterator<Item = &DMatrix<f64>> {
    std::iter::once(&e.constant).chain(e.terms.iter().map(|(_, f)| f))
}

fn part_expr(e: &SymExpr, idx: &[usize]) -> SymExpr {
    SymExpr {
        n: idx.len(),
        constant: sub(&e.constant, idx, idx),
        terms: e
            .terms
            .iter()
            .map(|(v, f)| (*v, sub(f, idx, idx)))
            .filter(|(_, f)| f.iter().any(|x| *x != 0.0))
            .collect(),
    }
}

/// Largest entry of `|a - b|` over the constant and every variable's matrix.
fn distance(a: &SymExpr, b: &SymExpr) -> f64 {
    let mut d = (&a.constant - &b.constant).amax();
    for (v, f) in &a.terms {
        let other = b.terms.iter().find(|(w, _)| w == v).map(|(_, g)| g);
        d = d.max(other.map_or(f.amax(), |g| (f - g).amax()));
    }
    for (v, g) in &b.terms {
        if !a.terms.iter().any(|(w, _)| w == v) {
            d = d.max(g.amax());
        }
    }
    d
}

/// Scale of an expression's entries (for relative tolerances).
fn scale(e: &SymExpr) -> f64 {
    matrices(e).fold(1.0, |s, m| s.max(m.amax()))
}

/// Relative size below which an entry counts as zero in the checks (the substituted matrices
/// are sums of a few products of the same floating-point numbers).
const CHECK_TOL: f64 = 1e-12;

/// The reduced problem: `full` with its variables replaced as `reduction` says and each block
/// split as `split(block)` says, identical reduced blocks kept once.
pub fn reduce(
    full: &Problem,
    reduction: &Reduction,
    split: impl Fn(&Block) -> Split,
) -> Result<Problem, ReduceError> {
    if !full.equalities.is_empty() {
        return Err(ReduceError::Equalities);
    }
    let mut out = Problem {
        names: reduction.names.clone(),
        supernodal: full.supernodal,
        ..Problem::default()
    };
    for &(v, c) in &full.objective {
        if let Some((i, k)) = reduction.map[v] {
            out.objective.push((i, c * k));
        }
    }
    for blk in &full.blocks {
        let e = reduction.substitute(&blk.expr);
        let s = split(blk);
        let parts: Vec<&Vec<usize>> = s.keep.iter().chain(s.copies.iter().map(|c| &c.0)).collect();
        let mut seen = vec![0usize; e.n];
        parts.iter().flat_map(|p| p.iter()).for_each(|&i| {
            if i < e.n {
                seen[i] += 1
            }
        });
        if seen.iter().any(|&k| k != 1) || parts.iter().flat_map(|p| p.iter()).any(|&i| i >= e.n) {
            return Err(ReduceError::NotAPartition(blk.name.clone()));
        }
        let tol = CHECK_TOL * scale(&e);
        let margin_tol = CHECK_TOL * blk.margin.amax().max(1e-300);
        for a in 0..parts.len() {
            for b in (a + 1)..parts.len() {
                let size = matrices(&e)
                    .map(|m| sub(m, parts[a], parts[b]).amax())
                    .fold(0.0, f64::max);
                let msize = sub(&blk.margin, parts[a], parts[b]).amax();
                if size > tol || msize > margin_tol {
                    return Err(ReduceError::Coupled {
                        block: blk.name.clone(),
                        a,
                        b,
                        size: size.max(msize),
                    });
                }
            }
        }
        for (idx, part) in &s.copies {
            let kept = &s.keep[*part];
            let size = distance(&part_expr(&e, idx), &part_expr(&e, kept));
            let msize = (sub(&blk.margin, idx, idx) - sub(&blk.margin, kept, kept)).amax();
            if idx.len() != kept.len() || size > tol || msize > margin_tol {
                return Err(ReduceError::NotACopy {
                    block: blk.name.clone(),
                    part: *part,
                    size: size.max(msize),
                });
            }
        }
        for (k, idx) in s.keep.iter().enumerate() {
            let candidate = Block {
                name: if s.keep.len() == 1 {
                    blk.name.clone()
                } else {
                    format!("{} [part {k}]", blk.name)
                },
                expr: part_expr(&e, idx),
                margin: sub(&blk.margin, idx, idx),
                recheck_tol: blk.recheck_tol,
            };
            let duplicate = out.blocks.iter().any(|b| {
                b.expr.n == candidate.expr.n
                    && b.recheck_tol == candidate.recheck_tol
                    && b.margin == candidate.margin
                    && distance(&b.expr, &candidate.expr) == 0.0
            });
            if !duplicate {
                out.blocks.push(candidate);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `[[x, y], [y, x]] >= 0` and `x - 1 >= 0` under `y = 0`: two equal 1x1 parts.
    fn toy() -> (Problem, Reduction) {
        let mut p = Problem::default();
        let x = p.var("x");
        let y = p.var("y");
        let mut e = SymExpr::zeros(2);
        e.add_var(x, &DMatrix::identity(2, 2));
        e.add_var(y, &DMatrix::from_row_slice(2, 2, &[0., 1., 1., 0.]));
        p.psd("M", e, 0.0);
        let mut f = SymExpr::zeros(1);
        f.add_var(x, &DMatrix::from_element(1, 1, 1.0));
        f.add_const(&DMatrix::from_element(1, 1, -1.0));
        p.psd("x - 1", f, 0.0);
        let r = Reduction {
            map: vec![Some((0, 1.0)), None],
            names: vec!["x".into()],
        };
        (p, r)
    }

    #[test]
    fn a_block_diagonal_block_keeps_one_part_and_the_point_expands() {
        let (p, r) = toy();
        let split = |b: &Block| {
            if b.expr.n == 2 {
                Split {
                    keep: vec![vec![0]],
                    copies: vec![(vec![1], 0)],
                }
            } else {
                Split::whole(1)
            }
        };
        let red = reduce(&p, &r, split).unwrap();
        assert_eq!(red.blocks.len(), 2);
        assert!(red.blocks.iter().all(|b| b.expr.n == 1));
        let out = red.solve();
        let x = r.expand(&out.x);
        assert_eq!(x[1], 0.0);
        p.recheck(&x).unwrap();
    }

    #[test]
    fn a_coupling_left_by_the_substitution_is_refused() {
        let (p, mut r) = toy();
        // y kept as a variable: the off-diagonal entry couples the two parts.
        r.map[1] = Some((1, 1.0));
        r.names.push("y".into());
        let split = |b: &Block| Split {
            keep: (0..b.expr.n).map(|i| vec![i]).collect(),
            copies: Vec::new(),
        };
        assert!(matches!(
            reduce(&p, &r, split),
            Err(ReduceError::Coupled { .. })
        ));
    }

    #[test]
    fn a_copy_that_differs_is_refused() {
        let (mut p, r) = toy();
        p.blocks[0]
            .expr
            .add_const(&DMatrix::from_row_slice(2, 2, &[0., 0., 0., 1.]));
        let split = |b: &Block| {
            if b.expr.n == 2 {
                Split {
                    keep: vec![vec![0]],
                    copies: vec![(vec![1], 0)],
                }
            } else {
                Split::whole(1)
            }
        };
        assert!(matches!(
            reduce(&p, &r, split),
            Err(ReduceError::NotACopy { .. })
        ));
    }
}
