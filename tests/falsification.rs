//! Falsification of the `global` certificate of `params/bluerov2.toml`.
//!
//! 1. Per axis (what the theorem is about): 320 flights of the delayed saturated loop across
//!    the certified set (masses and damping at both ends of their ranges, initial speeds up to
//!    the bound, far targets, constant-worst, random and adversarial delay profiles inside the
//!    bounds), the functional V evaluated along every run: every run converges and V never
//!    increases beyond the quadrature tolerance.
//! 2. Positive controls: the same monitor flags runs outside the assumptions (delay above d2,
//!    mass below m1).
//! 3. The coupled 6-DOF plant (x-y-yaw coupling through the heading, Coriolis and the Munk
//!    moment, which the per-axis proof does not cover and the coupled extension does not
//!    certify for the BlueROV2): 300 flights from far targets at random headings, plant
//!    inertia and damping at the corners of the certified ranges, initial speeds the bridge
//!    would accept and delays inside the bounds, all converge (tested, not proved).
//! 4. The coupled certificate where it holds (a near-isotropic BlueROV2 variant): 100 full
//!    6-DOF flights with the coupled functional evaluated along each, which never rises, and
//!    positive controls with the delay above d2 that the same monitor flags.
//! 5. The same for the coupled-envelope file of the real BlueROV2 (`bluerov2-coupled.toml`):
//!    100 flights with heading changes, V never rising; positive controls flagged.

use nalgebra::{Matrix3, Vector3, Vector6};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rov_sitl::plant::Plant;
use rovbridge::certificate::global::{GlobalData, GlobalSolution};
use rovbridge::certificate::monitor::{coupled_functional, largest_increase, AxisSim, Run};
use rovbridge::certificate::{certify, Certificate, Formulation};
use rovbridge::control::{PdLaw, StateSample, Target};
use rovbridge::model::rotation;
use rovbridge::params::Params;
use std::collections::VecDeque;

/// Step of the per-axis simulations (s); d2 = 0.2 s is 100 steps.
const H: f64 = 2e-3;
/// V may rise by this fraction of V(0) between evaluations (quadrature and RK4 error).
const V_TOL: f64 = 1e-5;

fn bluerov2() -> (Params, Certificate) {
    let p = Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap();
    let c = certify(&p, Formulation::Global).unwrap();
    assert!(c.certified);
    (p, c)
}

/// A delay profile sampled on a grid of `H`, linearly interpolated.
struct Profile(Vec<f64>);

impl Profile {
    fn at(&self, t: f64) -> f64 {
        let s = (t / H).max(0.0);
        let i = (s.floor() as usize).min(self.0.len() - 2);
        let f = (s - i as f64).min(1.0);
        self.0[i] * (1.0 - f) + self.0[i + 1] * f
    }

    /// Rate-limited profile inside [lo, hi] with rates in [mu1, mu2]: `pick(t, d)` chooses the
    /// rate, clipped so that the bounds hold (a clipped rate is 0, inside [mu1, mu2]).
    fn build(
        seconds: f64,
        lo: f64,
        hi: f64,
        d0: f64,
        mut rate: impl FnMut(f64, f64) -> f64,
    ) -> Self {
        let n = (seconds / H) as usize + 4;
        let mut d = d0.clamp(lo, hi);
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            out.push(d);
            let r = rate(k as f64 * H, d);
            d = (d + r * H).clamp(lo, hi);
        }
        Self(out)
    }
}

fn check_profile(p: &Profile, lo: f64, hi: f64, mu1: f64, mu2: f64) {
    for w in p.0.windows(2) {
        let r = (w[1] - w[0]) / H;
        assert!(w[0] >= lo - 1e-12 && w[0] <= hi + 1e-12);
        assert!(r >= mu1 - 1e-9 && r <= mu2 + 1e-9, "rate {r}");
    }
}

struct Flight {
    converged: bool,
    increase: f64,
}

fn fly_axis(
    data: &GlobalData,
    sol: &GlobalSolution,
    sim: &AxisSim,
    e0: f64,
    v0: f64,
    seconds: f64,
    profile: &Profile,
) -> (Run, Flight) {
    let run = sim.run(e0, v0, seconds, H, data.d2.max(0.6), |t| profile.at(t));
    let (increase, _) = largest_increase(data, sol, sim.mass, &run, 5);
    let n = run.e.len();
    let tail = n - (2.0 / H) as usize;
    let settled = (tail..n).all(|i| run.e[i].abs() < 1e-2 && run.v[i].abs() < 1e-2);
    (
        run,
        Flight {
            converged: settled,
            increase,
        },
    )
}

#[test]
fn per_axis_flights_across_the_certified_set_never_increase_v() {
    let (p, c) = bluerov2();
    let d = p.delay;
    let mut rng = SmallRng::seed_from_u64(0x5eed_ce27);
    let mut flights = 0;
    let mut worst: f64 = f64::NEG_INFINITY;
    for ax in &c.axes {
        let (data, sol) = ax.global.as_ref().unwrap();
        let pl = &ax.plant;
        let vb = ax.velocity_bound.unwrap();
        let far: f64 = if ax.axis == "yaw" { 12.0 } else { 25.0 };
        for &mass in &pl.mass {
            for corner in 0..2 {
                let sim = AxisSim {
                    mass,
                    lambda: pl.damping_linear[corner],
                    quad: pl.damping_quadratic[corner],
                    kp: pl.kp,
                    kd: pl.kd,
                    saturation: pl.saturation,
                };
                for profile_kind in 0..4 {
                    for init in 0..5 {
                        let (e0, v0): (f64, f64) = match init {
                            0 => (far, 0.0),
                            1 => (-far, vb * 0.999),
                            2 => (far * 0.3, -vb * 0.999),
                            3 => (rng.gen_range(-far..far), rng.gen_range(-vb..vb)),
                            _ => (rng.gen_range(-1.0..1.0), rng.gen_range(-vb..vb)),
                        };
                        let seconds = 2.0 * e0.abs() / ax.plant.terminal_speed.unwrap() + 25.0;
                        let seed: u64 = rng.gen();
                        let profile = match profile_kind {
                            // The worst constant delay.
                            0 => Profile::build(seconds, 0.0, d.d2, d.d2, |_, _| 0.0),
                            // Random rate-limited walk.
                            1 => {
                                let mut r = SmallRng::seed_from_u64(seed);
                                let mut rate = 0.0;
                                Profile::build(
                                    seconds,
                                    0.0,
                                    d.d2,
                                    r.gen_range(0.0..d.d2),
                                    move |_, _| {
                                        if r.gen_bool(0.02) {
                                            rate = r.gen_range(d.mu1..d.mu2);
                                        }
                                        rate
                                    },
                                )
                            }
                            // Adversarial: sweep the whole range as fast as allowed, both ways.
                            2 => {
                                let mut up = true;
                                Profile::build(seconds, 0.0, d.d2, 0.0, move |_, dd| {
                                    if dd >= d.d2 - 1e-9 {
                                        up = false;
                                    } else if dd <= 1e-9 {
                                        up = true;
                                    }
                                    if up {
                                        d.mu2
                                    } else {
                                        d.mu1
                                    }
                                })
                            }
                            // Adversarial: shrink the delay while the error is being corrected
                            // (delay largest at the start, then falling at the fastest rate).
                            _ => Profile::build(seconds, 0.0, d.d2, d.d2, |t, _| {
                                if t < 1.0 {
                                    0.0
                                } else {
                                    d.mu1
                                }
                            }),
                        };
                        check_profile(&profile, 0.0, d.d2, d.mu1, d.mu2);
                        let (_, f) = fly_axis(data, sol, &sim, e0, v0, seconds, &profile);
                        flights += 1;
                        worst = worst.max(f.increase);
                        assert!(
                            f.converged,
                            "{} m={mass} corner={corner} profile={profile_kind} e0={e0} v0={v0}: \
                             did not converge",
                            ax.axis
                        );
                        assert!(
                            f.increase <= V_TOL,
                            "{} m={mass} corner={corner} profile={profile_kind} e0={e0} v0={v0}: \
                             V rose by {:.3e} of V(0)",
                            ax.axis,
                            f.increase
                        );
                    }
                }
            }
        }
    }
    println!("{flights} per-axis flights, largest relative V increase {worst:.3e}");
    assert!(flights >= 300);
}

#[test]
fn positive_controls_are_flagged_by_the_same_monitor() {
    let (_, c) = bluerov2();
    let ax = &c.axes[0];
    let (data, sol) = ax.global.as_ref().unwrap();
    let pl = &ax.plant;
    let base = AxisSim {
        mass: pl.mass[0],
        lambda: pl.damping_linear[0],
        quad: pl.damping_quadratic[0],
        kp: pl.kp,
        kd: pl.kd,
        saturation: pl.saturation,
    };
    // Delay three times d2 (constant): outside the certificate.
    let long = Profile::build(40.0, 0.0, 1.0, 3.0 * data.d2, |_, _| 0.0);
    let (_, f) = fly_axis(data, sol, &base, 5.0, 0.0, 40.0, &long);
    println!("delay 3 d2: V rose by {:.3e} of V(0)", f.increase);
    assert!(
        f.increase > 10.0 * V_TOL,
        "delay above d2 not flagged: {:.3e}",
        f.increase
    );
    // Mass a tenth of m1 at the certified worst delay.
    let light = AxisSim {
        mass: 0.1 * pl.mass[0],
        ..base
    };
    let worst = Profile::build(40.0, 0.0, data.d2, data.d2, |_, _| 0.0);
    let (_, f) = fly_axis(data, sol, &light, 5.0, 0.0, 40.0, &worst);
    println!("mass m1/10: V rose by {:.3e} of V(0)", f.increase);
    assert!(
        f.increase > 10.0 * V_TOL,
        "mass below m1 not flagged: {:.3e}",
        f.increase
    );
    // And the same runs inside the assumptions are not flagged.
    let (_, f) = fly_axis(data, sol, &base, 5.0, 0.0, 40.0, &worst);
    assert!(f.increase <= V_TOL && f.converged);
}

/// The full 6-DOF plant `plant_params` flown by the delayed PD law of `law_params`: the bridge's
/// state samples at `[sitl] sample_hz`, each command computed from the latest sample at least
/// d(t) old. Stops early once within 1 cm / 0.01 rad and nearly at rest for 2 s. Returns the
/// final error on x, y, z, yaw and the largest |roll| or |pitch| (rad) on the way.
fn fly_6dof(
    law_params: &Params,
    plant_params: &Params,
    eta0: Vector6<f64>,
    nu0: Vector6<f64>,
    target: Target,
    seconds: f64,
    profile: &Profile,
) -> ([f64; 4], f64) {
    let law = PdLaw::new(law_params, law_params.model().unwrap());
    let mut plant = Plant::new(plant_params).unwrap();
    plant.set_state(eta0, nu0);
    let dt = plant.physics_dt();
    let sample_dt = 1.0 / law_params.sitl.sample_hz;
    let mut hist: VecDeque<(f64, StateSample)> = VecDeque::new();
    hist.push_back((0.0, plant.sample()));
    let mut used = f64::NAN;
    let (mut t, mut next_sample, mut settled) = (0.0, sample_dt, 0.0);
    let mut cmd = law.step(&hist[0].1, &target);
    let mut tilt = 0.0f64;
    while t < seconds && settled < 2.0 {
        let want = t - profile.at(t);
        while hist.len() > 1 && hist[1].0 <= want + 1e-12 {
            hist.pop_front();
        }
        if hist[0].0 != used {
            used = hist[0].0;
            cmd = law.step(&hist[0].1, &target);
        }
        plant.set_thrusts(&cmd.thrusts);
        plant.step(dt);
        t += dt;
        if t >= next_sample - 1e-12 {
            hist.push_back((t, plant.sample()));
            next_sample += sample_dt;
            let e = target.error(plant.eta());
            tilt = tilt.max(plant.eta()[3].abs()).max(plant.eta()[4].abs());
            let still = plant.nu().iter().all(|v| v.abs() < 0.01);
            let close = e[..3].iter().all(|x| x.abs() < 0.01) && e[3].abs() < 0.01;
            settled = if still && close {
                settled + sample_dt
            } else {
                0.0
            };
        }
    }
    (target.error(plant.eta()), tilt)
}

/// The plant at one corner of the certified ranges: added mass (and inertia) times
/// `added`, linear and quadratic damping times `damping` (0.85 / 1.15 and 0.9 / 1.1 keep every
/// axis inside the per-axis ranges widened by the 10 % plant margin).
fn corner(p: &Params, added: f64, damping: f64) -> Params {
    let mut q = p.clone();
    for i in 0..6 {
        q.vehicle.added_mass[i] *= added;
        q.vehicle.linear_damping[i] *= damping;
        q.vehicle.quadratic_damping[i] *= damping;
    }
    q
}

/// Flight time of the far 6-DOF targets (s): up to 28 m at the level-flight envelope's speeds
/// (0.2-0.3 m/s with the 2 N x-y box) takes up to about 140 s, 5 m of depth at 0.075 m/s 70 s.
const FAR_SECS: f64 = 180.0;

#[test]
fn coupled_6dof_flights_converge_across_headings_masses_and_delays() {
    let (p, c) = bluerov2();
    let d = p.delay;
    // The plant corners stay inside what the per-axis certificate was solved for.
    let corners = [(0.85, 0.9), (0.85, 1.1), (1.15, 0.9), (1.15, 1.1)];
    let plants: Vec<Params> = corners.iter().map(|&(a, b)| corner(&p, a, b)).collect();
    for q in &plants {
        let m = q.model().unwrap();
        for (ax, (inertia, (lin, quad))) in c
            .axes
            .iter()
            .zip(m.axis_inertia().into_iter().zip(m.axis_damping()))
        {
            let pl = &ax.plant;
            assert!(
                inertia >= pl.mass[0] && inertia <= pl.mass[1],
                "{}",
                ax.axis
            );
            assert!(lin >= pl.damping_linear[0] && lin <= pl.damping_linear[1]);
            assert!(quad >= pl.damping_quadratic[0] && quad <= pl.damping_quadratic[1]);
        }
    }
    let mut rng = SmallRng::seed_from_u64(7);
    let n = 300;
    let mut worst = [0.0f64; 4];
    let mut max_tilt = [0.0f64; 2];
    let model = p.model().unwrap();
    let level = p
        .control
        .level_flight(&model, &p.control.saturation_box(&model));
    assert!(level.is_level(), "{}", level.describe());
    for k in 0..n {
        let plant = &plants[k % plants.len()];
        let psi0 = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
        let eta0 = Vector6::new(0.0, 0.0, 5.0, 0.0, 0.0, psi0);
        let tgt = Target {
            position: Vector3::new(
                rng.gen_range(-20.0..20.0),
                rng.gen_range(-20.0..20.0),
                // At least 0.5 m down: above z = 0.127 m the hull of the free-surface plant
                // breaks the surface, where the vehicle floats instead of holding its depth.
                rng.gen_range(0.5..10.0),
            ),
            yaw: rng.gen_range(-3.1..3.1),
        };
        // An initial velocity the bridge would accept: each world axis within 0.7 of its
        // certified bound, the yaw rate too.
        let bound = |i: usize| c.axes[i].velocity_bound.unwrap() * 0.7;
        let vw = Vector3::new(
            rng.gen_range(-bound(0)..bound(0)),
            rng.gen_range(-bound(1)..bound(1)),
            rng.gen_range(-bound(2)..bound(2)),
        );
        let vbody = rotation(0.0, 0.0, psi0).transpose() * vw;
        let r0 = rng.gen_range(-bound(3)..bound(3));
        let nu0 = Vector6::new(vbody.x, vbody.y, vbody.z, 0.0, 0.0, r0);
        let seed: u64 = rng.gen();
        let mut r = SmallRng::seed_from_u64(seed);
        let mut rate = 0.0;
        // Even flights: a random rate-limited walk over [0, d2]; odd: constant d2.
        let profile = if k % 2 == 0 {
            Profile::build(FAR_SECS, 0.0, d.d2, r.gen_range(0.0..d.d2), move |_, _| {
                if r.gen_bool(0.01) {
                    rate = r.gen_range(d.mu1..d.mu2);
                }
                rate
            })
        } else {
            Profile::build(FAR_SECS, 0.0, d.d2, d.d2, |_, _| 0.0)
        };
        check_profile(&profile, 0.0, d.d2, d.mu1, d.mu2);
        let (e, tilt) = fly_6dof(&p, plant, eta0, nu0, tgt, FAR_SECS, &profile);
        // Started inside the level-flight envelope (horizontal and vertical speeds at most the
        // box's terminal surge and heave speeds), or faster (the bridge accepts up to the
        // certified bound, twice the terminal speed).
        let inside = vw.xy().norm() <= level.surge_speed && vw.z.abs() <= level.heave_speed;
        let i = usize::from(!inside);
        max_tilt[i] = max_tilt[i].max(tilt);
        for (w, x) in worst.iter_mut().zip(e) {
            *w = w.max(x.abs());
        }
        assert!(
            e[..3].iter().all(|x| x.abs() < 0.02) && e[3].abs() < 0.02,
            "flight {k} (corner {:?}, heading {psi0:.2}, target {tgt:?}, nu0 {nu0:?}): final \
             error {e:?}",
            corners[k % corners.len()]
        );
    }
    println!(
        "{n} coupled 6-DOF flights converged; largest final error {worst:?}; largest |roll| or \
         |pitch| {:.1} deg from inside the level envelope, {:.1} deg from faster starts",
        max_tilt[0].to_degrees(),
        max_tilt[1].to_degrees()
    );
    // Level flight (docs/level-flight.md): the envelope bounds the steady tilt of surging and
    // heaving at once (the former [2.5, 2.5, 20, 3] box: 24.6 deg from inside the envelope,
    // 29.6 from faster starts). From inside it, every flight stays within the 15 degrees of
    // issue 11; a faster start (up to 0.7 of the certified bound, 1.4 times the terminal
    // speeds) is reported and held to 20.
    assert!(max_tilt[0] < 15f64.to_radians(), "{max_tilt:?}");
    assert!(max_tilt[1] < 20f64.to_radians(), "{max_tilt:?}");
}

/// A BlueROV2 whose sway added mass equals its surge added mass (m_u = m_v = 20.6 kg), bounds
/// widened by 2 %, and a gentler x-y box of 10 N: the `coupled` certificate holds for it (for the
/// real BlueROV2 it does not). With the 40 N box the SITL plant (Wu's 2 cm metacentric height)
/// tilts beyond 85 degrees in many flights, far outside the level assumption, and its Euler
/// yaw rate is singular there; at 10 N it stays within about 60 degrees.
fn near_isotropic() -> Params {
    let mut p = Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap();
    p.vehicle.added_mass[1] = p.vehicle.added_mass[0];
    p.certificate.plant_margin = 0.02;
    p.control.saturation = Some([10.0, 10.0, 40.0, 3.0]);
    p
}

/// A recorded 6-DOF flight: world-frame x, y, yaw runs, the world-frame horizontal inertia at
/// each sample, the largest |roll| and |pitch|, and the final error.
struct Recorded {
    runs: [Run; 3],
    m_bar: Vec<Matrix3<f64>>,
    tilt: f64,
    error: [f64; 4],
}

/// One flight of the full 6-DOF plant with the command recomputed at every physics step from
/// the state d(t) old (the continuous-delay setting of the theorem), recorded for the coupled
/// functional; stops once within 1 cm / 0.01 rad and nearly at rest for 2 s.
fn fly_6dof_recorded(
    p: &Params,
    eta0: Vector6<f64>,
    nu0: Vector6<f64>,
    target: Target,
    seconds: f64,
    profile: &Profile,
) -> Recorded {
    let model = p.model().unwrap();
    let inertia = model.axis_inertia();
    let law = PdLaw::new(p, model);
    let mut plant = Plant::new(p).unwrap();
    plant.set_state(eta0, nu0);
    let dt = plant.physics_dt();
    let run = || Run {
        h: dt,
        n0: 0,
        e: Vec::new(),
        v: Vec::new(),
        a: Vec::new(),
        d: Vec::new(),
    };
    let mut rec = Recorded {
        runs: [run(), run(), run()],
        m_bar: Vec::new(),
        tilt: 0.0,
        error: [0.0; 4],
    };
    let record = |rec: &mut Recorded, s: &StateSample, t: f64| {
        let e = target.error(&s.eta);
        let ed = s.eta_dot();
        for (run, (err, vel)) in
            rec.runs
                .iter_mut()
                .zip([(e[0], ed[0]), (e[1], ed[1]), (e[3], ed[5])])
        {
            // a[i] drives v from sample i to i + 1 (forward difference, as in the per-axis runs).
            if let Some(&last) = run.v.last() {
                run.a.push((vel - last) / dt);
            }
            run.e.push(err);
            run.v.push(vel);
            run.d.push(profile.at(t));
        }
        rec.tilt = rec.tilt.max(s.eta[3].abs()).max(s.eta[4].abs());
        let j = rotation(0.0, 0.0, s.eta[5]);
        let mut m =
            j * Matrix3::from_diagonal(&Vector3::new(inertia[0], inertia[1], 0.0)) * j.transpose();
        m[(2, 2)] = inertia[3];
        rec.m_bar.push(m);
    };
    let mut hist: VecDeque<(f64, StateSample)> = VecDeque::new();
    hist.push_back((0.0, plant.sample()));
    record(&mut rec, &hist[0].1, 0.0);
    let (mut t, mut settled) = (0.0, 0.0);
    while t < seconds && settled < 2.0 {
        let want = t - profile.at(t);
        while hist.len() > 1 && hist[1].0 <= want + 1e-12 {
            hist.pop_front();
        }
        let cmd = law.step(&hist[0].1, &target);
        plant.set_thrusts(&cmd.thrusts);
        plant.step(dt);
        t += dt;
        let s = plant.sample();
        let e = target.error(&s.eta);
        let close = e[..3].iter().all(|x| x.abs() < 0.01) && e[3].abs() < 0.01;
        let still = s.nu.iter().all(|v| v.abs() < 0.01);
        settled = if close && still { settled + dt } else { 0.0 };
        record(&mut rec, &s, t);
        hist.push_back((t, s));
    }
    for run in &mut rec.runs {
        let last = *run.a.last().unwrap();
        run.a.push(last);
    }
    rec.error = target.error(plant.eta());
    rec
}

/// What [`falsify_coupled`] found.
struct CoupledFalsification {
    /// Largest rise of V between evaluations, as a fraction of V(0), over the flights inside
    /// the assumptions.
    worst_rise: f64,
    /// Largest |roll| or |pitch| (rad) over those flights.
    tilt: f64,
    /// Largest final error (m or rad) over those flights.
    error: f64,
    /// Positive controls (delay 3 d2) whose V rose by more than 1e-4 of V(0).
    flagged: usize,
}

/// Flies `n` full 6-DOF flights of `p`'s vehicle under its coupled certificate (which must
/// hold) and `controls` flights with the delay at 3 d2, the coupled functional V evaluated
/// every 10 ms along each (the vehicle's true world-frame inertia). Targets up to `reach` m
/// away at random headings and yaw targets, initial speed and yaw rate inside the
/// certificate's energy and yaw-rate bounds, constant-worst and random delays inside the bounds,
/// at most `seconds` each. Asserts that every flight inside the assumptions converges, stays
/// below 85 degrees of tilt and that V never rises by more than `tol` of V(0).
fn falsify_coupled(
    p: &Params,
    seed: u64,
    (n, controls): (usize, usize),
    reach: f64,
    seconds: f64,
    tol: f64,
) -> CoupledFalsification {
    let plants = rovbridge::certificate::axis_plants(p).unwrap();
    let cert = rovbridge::certificate::certify_coupled(p, &plants)
        .unwrap()
        .expect("a vehicle model");
    assert!(cert.certified, "{:?}", cert.status);
    let data = &cert.data;
    let sol = rovbridge::certificate::coupled::extract(data, cert.raw.as_ref().unwrap());
    let pl = &data.plant;
    let d = p.delay;
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut out = CoupledFalsification {
        worst_rise: f64::NEG_INFINITY,
        tilt: 0.0,
        error: 0.0,
        flagged: 0,
    };
    for k in 0..n + controls {
        let psi0 = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
        let eta0 = Vector6::new(0.0, 0.0, 5.0, 0.0, 0.0, psi0);
        let tgt = Target {
            position: Vector3::new(
                rng.gen_range(-reach..reach),
                rng.gen_range(-reach..reach),
                5.0,
            ),
            yaw: rng.gen_range(-3.0..3.0),
        };
        // H(0) <= H* and |r(0)| <= r_b, with room to spare.
        let r0 = rng.gen_range(-0.15..0.15) * pl.yaw_rate_bound;
        let room = (pl.energy_bound - pl.kinetic_energy(0.0, r0)).max(0.0);
        let s0 = (2.0 * room / pl.xy_mass[1]).sqrt() * rng.gen_range(0.0..0.3);
        let dir: f64 = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
        let vb = rotation(0.0, 0.0, psi0).transpose()
            * Vector3::new(s0 * dir.cos(), s0 * dir.sin(), 0.0);
        let nu0 = Vector6::new(vb.x, vb.y, 0.0, 0.0, 0.0, r0);
        let seed: u64 = rng.gen();
        let mut r = SmallRng::seed_from_u64(seed);
        let mut rate = 0.0;
        let control = k >= n;
        let profile = if control {
            Profile::build(seconds, 0.0, 3.0 * d.d2, 3.0 * d.d2, |_, _| 0.0)
        } else if k % 2 == 0 {
            Profile::build(seconds, 0.0, d.d2, d.d2, move |_, _| {
                if r.gen_bool(0.01) {
                    rate = r.gen_range(d.mu1..d.mu2);
                }
                rate
            })
        } else {
            Profile::build(seconds, 0.0, d.d2, d.d2, |_, _| 0.0)
        };
        let rec = fly_6dof_recorded(p, eta0, nu0, tgt, seconds, &profile);
        let runs = &rec.runs;
        let n2 = (3.0 * d.d2 / runs[0].h).round() as usize;
        let v_at = |i: usize| {
            coupled_functional(data, &sol, [&runs[0], &runs[1], &runs[2]], i, &rec.m_bar[i])
        };
        let v0 = v_at(n2);
        let (mut prev, mut rise) = (v0, f64::NEG_INFINITY);
        let mut i = n2 + 10;
        while i < runs[0].e.len() - 1 {
            let vi = v_at(i);
            rise = rise.max((vi - prev) / v0);
            prev = vi;
            i += 10;
        }
        if control {
            out.flagged += usize::from(rise > 1e-4);
            continue;
        }
        check_profile(&profile, 0.0, d.d2, d.mu1, d.mu2);
        let error = rec.error.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(error < 0.02, "flight {k}: final error {:?}", rec.error);
        assert!(
            rec.tilt < 85f64.to_radians(),
            "flight {k} tilted {:.1} deg: outside the level assumption",
            rec.tilt.to_degrees()
        );
        assert!(rise <= tol, "flight {k}: V rose by {rise:.3e} of V(0)");
        out.worst_rise = out.worst_rise.max(rise);
        out.tilt = out.tilt.max(rec.tilt);
        out.error = out.error.max(error);
    }
    out
}

/// The `coupled` certificate of the near-isotropic vehicle, falsified on the full 6-DOF SITL
/// plant: 100 flights to targets up to 3 m away and 5 positive controls ([`falsify_coupled`]).
#[test]
fn coupled_certificate_holds_on_the_6dof_sitl_for_a_near_isotropic_vehicle() {
    let out = falsify_coupled(&near_isotropic(), 11, (100, 5), 3.0, 30.0, 1e-6);
    println!(
        "100 coupled 6-DOF flights converged, largest rise of V {:.3e} of V(0); delay 3 d2: \
         {} of 5 flagged",
        out.worst_rise, out.flagged
    );
    assert!(out.flagged > 0, "no positive control flagged");
}

/// The coupled-envelope file (`params/bluerov2-coupled.toml`: the real BlueROV2, m_u = 17.0
/// and m_v = 24.2 kg, with the x-y-yaw box `certify --coupled --envelope` finds, and the
/// attitude stabiliser on roll), falsified on the full 6-DOF SITL plant: 100 flights to targets
/// up to 2 m away with heading changes up to 3 rad, delays inside the bounds, the coupled V
/// evaluated along each never rising by more than 1e-6 of V(0); 5 positive controls at 3 d2,
/// flagged by the same monitor.
#[test]
fn coupled_envelope_file_flights_never_raise_the_coupled_functional() {
    let p = Params::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/params/bluerov2-coupled.toml"
    ))
    .unwrap();
    let out = falsify_coupled(&p, 12, (100, 5), 2.0, 60.0, 1e-6);
    println!(
        "100 flights of bluerov2-coupled.toml converged (largest final error {:.4}), largest \
         |roll|/|pitch| {:.2} deg, largest rise of V {:.3e} of V(0); delay 3 d2: {} of 5 \
         flagged",
        out.error,
        out.tilt.to_degrees(),
        out.worst_rise,
        out.flagged
    );
    assert!(
        out.tilt < 15f64.to_radians(),
        "{:.1} deg",
        out.tilt.to_degrees()
    );
    assert!(out.flagged > 0, "no positive control flagged");
}
