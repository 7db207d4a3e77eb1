//! The symmetry of the coupled x-y-yaw problem (pure), used to solve it in a fraction of the
//! time ([`super::reduce`] does the reduction and checks it).
//!
//! When the x and y axes have the same gains, box, delay and slopes, the coupled LMIs are
//! mapped to themselves by the dihedral group of the square acting on the world x-y plane: the
//! swap x <-> y and the sign flips of x and of y, applied to every x-y pair of the state
//! (`xi_x, xi_y`, `f_M`, `f_D`, `f_c,xy`) and, on the variables, swapping the x and y axes'
//! functional variables and permuting / negating the descriptor multiplier `N`. The yaw part,
//! the kinetic term, the sectors and the coupling bounds only see `|v_xy|^2`-like sums, and the
//! vertices (I_z, D_yaw, d_dot) are not moved. Averaging a feasible point over the group gives
//! a feasible point with
//! - the x and y axes' functional variables equal;
//! - `N[x_k, 0] = N[y_k, 1]` (one value per x-y pair `k`), `N[w, 2]` free on the yaw part, every
//!   other entry of `N` zero.
//!
//! There every `-Psi` is block-diagonal: the x part (13 x 13 with one virtual slope), an equal
//! y part, and the yaw part (11 x 11), and the x part does not depend on I_z or D_yaw. So the
//! 8 blocks of 37 x 37 become 2 of 13 x 13 and 8 of 11 x 11, and 181 variables 73, with no
//! feasible point lost.

use super::coupled::{CoupledData, CoupledLayout, CoupledVars};
use super::global::{AxisVars, GlobalData, Layout};
use super::reduce::{reduce, ReduceError, Reduction, Split};
use super::sdp::Problem;

/// Whether two axes enter the coupled LMIs identically (the fields the LMIs read).
fn same_axis(a: &GlobalData, b: &GlobalData) -> bool {
    a.kp == b.kp
        && a.kd == b.kd
        && a.saturation == b.saturation
        && a.d2 == b.d2
        && a.mu == b.mu
        && a.betas == b.betas
        && a.eps == b.eps
}

/// One axis's functional and slope variables, in a fixed order.
fn axis_list(a: &AxisVars) -> Vec<usize> {
    let mut out = vec![a.q_a];
    out.extend(&a.q);
    out.extend(&a.r.vars);
    out.extend(a.x);
    out.extend(&a.q3.vars);
    out.extend(&a.q2.vars);
    out.extend(a.lambda.iter().map(|&(_, v)| v));
    out
}

/// The x part, the y part (index by index the mirror of the x part) and the yaw part of xi.
pub fn parts(lay: CoupledLayout) -> [Vec<usize>; 3] {
    let axis = |l: usize| (0..lay.axis.dim()).map(move |i| lay.off(l) + i);
    let mut x: Vec<usize> = axis(0).collect();
    x.extend([lay.f_m(), lay.f_d(), lay.f_c()]);
    let mut y: Vec<usize> = axis(1).collect();
    y.extend([lay.f_m() + 1, lay.f_d() + 1, lay.f_c() + 1]);
    let mut w: Vec<usize> = axis(2).collect();
    w.push(lay.f_c() + 2);
    [x, y, w]
}

/// The restriction to the group-fixed variables described in the module doc.
fn fixed_point_map(full: &Problem, vars: &CoupledVars, lay: CoupledLayout) -> Reduction {
    let mut map = vec![None; full.nvar()];
    let mut names = Vec::new();
    let own = |names: &mut Vec<String>, name: String| {
        names.push(name);
        Some((names.len() - 1, 1.0))
    };
    for (vx, vy) in axis_list(&vars.axes[0])
        .into_iter()
        .zip(axis_list(&vars.axes[1]))
    {
        let name = full.names[vx].trim_start_matches("x.");
        let m = own(&mut names, format!("xy.{name}"));
        map[vx] = m;
        map[vy] = m;
    }
    let rest = axis_list(&vars.axes[2])
        .into_iter()
        .chain([vars.p0_xy, vars.p0_yaw, vars.p1])
        .chain(vars.s);
    for v in rest {
        map[v] = own(&mut names, full.names[v].clone());
    }
    let [x, y, w] = parts(lay);
    for (k, (&ix, &iy)) in x.iter().zip(&y).enumerate() {
        let m = own(&mut names, format!("N_xy[{k}]"));
        map[vars.n[ix][0]] = m;
        map[vars.n[iy][1]] = m;
    }
    for &iw in &w {
        map[vars.n[iw][2]] = own(&mut names, full.names[vars.n[iw][2]].clone());
    }
    Reduction { map, names }
}

/// The coupled problem restricted to its symmetric points, or why not (the x and y axes
/// differ, or a check of [`reduce`] failed).
pub fn reduced(
    data: &CoupledData,
    full: &Problem,
    vars: &CoupledVars,
) -> Result<(Problem, Reduction), ReduceError> {
    if !same_axis(&data.axes[0], &data.axes[1]) {
        return Err(ReduceError::Asymmetric);
    }
    let lay = CoupledLayout {
        axis: Layout {
            nb: data.axes[0].betas.len(),
        },
    };
    let n = lay.dim();
    let reduction = fixed_point_map(full, vars, lay);
    let [x, y, w] = parts(lay);
    let problem = reduce(full, &reduction, |blk| {
        if blk.expr.n == n {
            Split {
                keep: vec![x.clone(), w.clone()],
                copies: vec![(y.clone(), 0)],
            }
        } else {
            Split::whole(blk.expr.n)
        }
    })?;
    Ok((problem, reduction))
}
