//! Unit tests of [`super`]: the bounds, the hand-computed Psi, and the BlueROV2 verdicts.

use super::*;

#[test]
fn cubic_helpers_solve_their_equations() {
    let (a, b, c) = (4.0, 12.0, 56.0);
    let m = cubic_min(a, b, c);
    let f = |s: f64| a * s * s + b * s * s * s - c * s;
    for k in 0..1000 {
        assert!(f(k as f64 * 0.005) >= m - 1e-12);
    }
    let s = cubic_level(a, b, c, 3.0);
    assert!((f(s) - 3.0).abs() < 1e-6 && f(s * 1.001) > 3.0);
}

fn bluerov2() -> Params {
    Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap()
}

fn data_for(params: &Params) -> CoupledData {
    let plants = crate::certificate::axis_plants(params).unwrap();
    let pl = CoupledPlant::from_params(params).unwrap().unwrap();
    CoupledData::new(
        [&plants[0], &plants[1], &plants[3]],
        pl,
        &params.delay,
        &params.certificate,
    )
}

/// The per-axis ranges of `params/bluerov2.toml` with the coupling gains scaled.
fn per_axis_ranges(scale: f64) -> CoupledData {
    let p = bluerov2();
    let plants = crate::certificate::axis_plants(&p).unwrap();
    let mut d = data_for(&p);
    d.plant.xy_damping = plants[0].damping;
    d.plant.yaw_damping = plants[3].damping;
    d.coupling_scale = scale;
    d
}

#[test]
fn bluerov2_bounds_follow_from_the_energy_argument() {
    let p = bluerov2();
    let d = data_for(&p);
    let pl = &d.plant;
    // m_u = 17.0, m_v = 24.2 (Wu 2018), widened by 10 %.
    assert!((pl.inertia_gap - (24.2 * 1.1 - 17.0 * 0.9)).abs() < 1e-9);
    assert!((pl.xy_mass[0] - 15.3).abs() < 1e-9 && (pl.xy_mass[1] - 26.62).abs() < 1e-9);
    // The energy bound covers a vehicle at the largest sustained speed in any direction:
    // sqrt2 T = l v + c v^2 along a body axis with the weakest damping.
    // (T: the file's x-y box, 2.5 N since the level-flight envelope.)
    let t = p.control.saturation.unwrap()[0];
    let v_sust = terminal_speed(pl.xy_damping[0], 18.18 * 0.9, 2f64.sqrt() * t).unwrap();
    assert!(pl.kinetic_energy(v_sust, 0.0) <= pl.energy_bound);
    assert!((pl.speed_bound - (2.0 * pl.energy_bound / pl.xy_mass[0]).sqrt()).abs() < 1e-9);
    assert!((pl.coriolis_gain - pl.inertia_gap * pl.yaw_rate_bound).abs() < 1e-9);
    assert!((pl.munk_gain - pl.inertia_gap * pl.speed_bound / 2.0).abs() < 1e-9);
    // The yaw rate is bounded by the Munk moment at s_b, not by the energy alone.
    assert!(pl.yaw_rate_bound < (2.0 * pl.energy_bound / pl.yaw_inertia[0]).sqrt());
}

/// Evaluates the terms the coupled problem adds to the per-axis ones by hand.
#[test]
fn psi_block_matches_hand_computed_quadratic_form() {
    let d = per_axis_ranges(1.0);
    let (_, vars) = build(&d);
    let nvar = vars.s[3] + 1;
    let xs: Vec<f64> = (0..nvar)
        .map(|i| 0.05 + 0.31 * ((i * 13 % 17) as f64) - 2.0)
        .collect();
    let (iz, dy, dd) = (0.27, 1.3, -0.05);
    let lay = CoupledLayout {
        axis: Layout { nb: 1 },
    };
    let n = lay.dim();
    let xi: Vec<f64> = (0..n).map(|i| ((i * 7 % 19) as f64) * 0.1 - 0.9).collect();
    let xiv = nalgebra::DVector::from_row_slice(&xi);
    let quad = |m: &DMatrix<f64>| (xiv.transpose() * m * &xiv)[(0, 0)];
    let got = quad(&psi_expr(&d, &vars, iz, dy, dd).eval(&xs));
    let mut hand = 0.0;
    for l in 0..3 {
        let axis = axis_terms(&d.axes[l], lay.axis, &vars.axes[l], dd).eval(&xs);
        let xl = xiv.rows(lay.off(l), lay.axis.dim());
        hand += (xl.transpose() * axis * xl)[(0, 0)];
    }
    let x = |i: usize| xi[i];
    let val = |i: usize| xs[i];
    let v = |l: usize| x(lay.off(l) + Layout::V);
    let a = |l: usize| x(lay.off(l) + Layout::A);
    let pd = |l: usize| x(lay.off(l) + lay.axis.phi_d());
    let (fm, fd, fc) = (lay.f_m(), lay.f_d(), lay.f_c());
    let pl = &d.plant;
    hand += 2.0 * val(vars.p0_xy) * (v(0) * a(0) + v(1) * a(1));
    hand += 2.0 * val(vars.p0_yaw) * v(2) * a(2);
    let vv = v(0) * v(0) + v(1) * v(1);
    hand += 2.0
        * val(vars.p1)
        * (-(v(0) * pd(0) + v(1) * pd(1) + v(2) * pd(2))
            - pl.xy_damping[0] * vv
            - v(0) * x(fd)
            - v(1) * x(fd + 1)
            - dy * v(2) * v(2));
    let g = [
        pl.xy_mass[0] * a(0) + x(fm) + x(fc) + pl.xy_damping[0] * v(0) + x(fd) + pd(0),
        pl.xy_mass[0] * a(1) + x(fm + 1) + x(fc + 1) + pl.xy_damping[0] * v(1) + x(fd + 1) + pd(1),
        iz * a(2) + x(fc + 2) + dy * v(2) + pd(2),
    ];
    for (i, cols) in vars.n.iter().enumerate() {
        for (j, &var) in cols.iter().enumerate() {
            hand += 2.0 * val(var) * x(i) * g[j];
        }
    }
    let dm = pl.xy_mass[1] - pl.xy_mass[0];
    let ddmp = pl.xy_damping[1] - pl.xy_damping[0];
    hand +=
        2.0 * val(vars.s[0]) * (x(fm) * (dm * a(0) - x(fm)) + x(fm + 1) * (dm * a(1) - x(fm + 1)));
    hand += 2.0
        * val(vars.s[1])
        * (x(fd) * (ddmp * v(0) - x(fd)) + x(fd + 1) * (ddmp * v(1) - x(fd + 1)));
    hand += val(vars.s[2]) * (pl.coriolis_gain.powi(2) * vv - x(fc).powi(2) - x(fc + 1).powi(2));
    hand += val(vars.s[3]) * (pl.munk_gain.powi(2) * vv - x(fc + 2).powi(2));
    assert!(
        (got - hand).abs() < 1e-9 * (1.0 + hand.abs()),
        "{got} vs {hand}"
    );
}

/// Without coupling (an isotropic vehicle, m_u = m_v) and with the per-axis ranges, the
/// coupled problem is feasible: the extension is not vacuous.
#[test]
fn without_coupling_the_per_axis_ranges_are_certified_jointly() {
    let c = certify(per_axis_ranges(0.0));
    assert!(c.certified, "{:?}", c.status);
    let (p, _) = build(&c.data);
    p.recheck(c.raw.as_ref().unwrap()).unwrap();
}

/// The BlueROV2's own coupling (surge 17.0 vs sway 24.2 kg) is far outside what the
/// delayed PD gains tolerate: no coupled certificate.
#[test]
fn bluerov2_coupling_is_not_certified() {
    let c = certify(data_for(&bluerov2()));
    assert!(!c.certified && c.raw.is_none(), "{:?}", c.status);
}

fn coupled_file() -> Params {
    Params::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/params/bluerov2-coupled.toml"
    ))
    .unwrap()
}

/// The x-y symmetry of the BlueROV2's coupled problem: 8 blocks of 37 x 37 become 2 of the
/// x part (13 x 13) and 8 of the yaw part (11 x 11), 181 variables 73.
#[test]
fn coupled_problem_of_the_bluerov2_reduces_by_its_x_y_symmetry() {
    let d = data_for(&coupled_file());
    let (full, vars) = build(&d);
    let (red, _) = crate::certificate::coupled_symmetry::reduced(&d, &full, &vars).unwrap();
    assert_eq!((full.nvar(), red.nvar()), (181, 73));
    let sizes = |p: &crate::certificate::sdp::Problem, n: usize| {
        p.blocks.iter().filter(|b| b.expr.n == n).count()
    };
    assert_eq!(sizes(&full, 37), 8);
    assert_eq!(
        (sizes(&red, 37), sizes(&red, 13), sizes(&red, 11)),
        (0, 2, 8)
    );
    assert!(red.blocks.iter().all(|b| b.expr.n <= 13));
    // Different x and y gains break the symmetry: the problem is solved whole.
    let mut asym = d.clone();
    asym.axes[1].kd *= 1.01;
    let (full, vars) = build(&asym);
    assert!(crate::certificate::coupled_symmetry::reduced(&asym, &full, &vars).is_err());
}

/// The reduction loses nothing and is sound, checked on the coupled-envelope file: the full
/// 37 x 37 problem and the reduced one are both feasible; the reduced point, expanded, passes
/// every block of the full problem; and the group average of the full problem's own solution
/// (the argument of `coupled_symmetry`) is a feasible point of the reduced problem.
#[test]
fn coupled_reduction_agrees_with_the_full_problem() {
    let d = data_for(&coupled_file());
    let (full, vars) = build(&d);
    let (red, reduction) = crate::certificate::coupled_symmetry::reduced(&d, &full, &vars).unwrap();
    let x_full = solve_checked(&full).expect("the full problem holds");
    let y = solve_checked(&red).expect("the reduced problem holds");
    full.recheck(&reduction.expand(&y)).unwrap();
    red.recheck(&reduction.restrict(&x_full)).unwrap();
    // And the certificate itself goes through the reduction.
    let c = certify(d);
    assert!(c.certified, "{:?}", c.status);
}
