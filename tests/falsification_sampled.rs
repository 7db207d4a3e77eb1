//! Per-axis falsification of the sampled implementation (issue 12): the 50 Hz zero-order hold
//! and the bridge's assumption monitor in the loop.
//!
//! Every 20 ms the vehicle samples the state; the command computed from sample k takes effect
//! d_k later and is held until a newer one takes effect (an older one arriving late is refused,
//! as rov-sitl does), so the age of the force in force, tau(t) = t - origin(t), is a sawtooth with
//! slope 1. The bridge's real `AssumptionMonitor` sees what the bridge would: every echo (origin,
//! applied) through a `DelayMonitor`, the sampled state, the law in force. Along every run the
//! sampled-loop functional (`certificate::sampled`: d_dot = 1, Q2 = 0) is evaluated on tau:
//!
//! - inside the monitor's envelope (per-command delays in [0, d2 - h], changing by at most
//!   mu2 h per command, speeds up to 0.999 v_b): the monitor never fires, every run converges and
//!   V never rises beyond the quadrature tolerance;
//! - per-command delays jumping anywhere in [0, d2 - h] from one command to the next: the
//!   monitor fires on the rate (it checks the continuous-time certificate's mu2 too), and the
//!   sampled functional still never rises — the sampled proof does not need the rate;
//! - positive controls: per-command delays at d2 (the force then ages to d2 + h): the monitor
//!   fires on the age of the force; a mass of m1 / 10: the sampled functional rises.

use nalgebra::Vector6;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rovbridge::axis::Axis;
use rovbridge::certificate::monitor::{largest_increase, AxisSim, Run};
use rovbridge::certificate::{certify, sampled, Formulation};
use rovbridge::contract::Echo;
use rovbridge::control::{DelayMonitor, PdLaw, Stamp, StateSample, RATE_WINDOW_S};
use rovbridge::params::Params;
use rovbridge::vehicle::monitor::{AssumptionMonitor, Observation};

/// Simulation step (s).
const H: f64 = 2e-3;
/// Zero-order hold: one state sample and one command every 20 ms (10 steps).
const HOLD_STEPS: usize = 10;
/// V may rise by this fraction of V(0) between evaluations (quadrature and RK4 error).
const V_TOL: f64 = 1e-5;

/// The commands of a run: sample k at k h, applied at k h + d_k (d_k in whole steps).
struct Commands {
    applied_steps: Vec<usize>,
}

impl Commands {
    fn new(delays: &[usize]) -> Self {
        Self {
            applied_steps: delays
                .iter()
                .enumerate()
                .map(|(k, d)| k * HOLD_STEPS + d)
                .collect(),
        }
    }

    /// tau at step i: i minus the origin (in steps) of the newest command applied by then.
    fn tau_steps(&self, i: usize) -> usize {
        let mut origin = 0;
        for (k, &a) in self.applied_steps.iter().enumerate() {
            if a <= i {
                origin = origin.max(k * HOLD_STEPS);
            }
            if k * HOLD_STEPS > i {
                break;
            }
        }
        i - origin
    }
}

/// What the monitor saw on a run: whether it fired, and on what.
fn monitor_run(
    monitor: &AssumptionMonitor,
    law: &PdLaw,
    params: &Params,
    axis: Axis,
    run: &Run,
    cmds: &Commands,
) -> Option<String> {
    let mut delay = DelayMonitor::new(params.delay, RATE_WINDOW_S);
    let mut events: Vec<(usize, usize)> = cmds
        .applied_steps
        .iter()
        .enumerate()
        .map(|(k, &a)| (a, k * HOLD_STEPS))
        .collect();
    events.sort();
    let stamp = |steps: usize| Stamp(((steps as f64 * H + 100.0) * 1e6).round() as u64);
    let mut next = 0;
    let samples = (run.e.len() - run.n0) / HOLD_STEPS;
    for k in 0..samples {
        let i = k * HOLD_STEPS;
        // Every echo that reached the bridge by this sample (the vehicle echoes the command in
        // force with each sample).
        while next < events.len() && events[next].0 <= i {
            let (a, o) = events[next];
            delay.observe(&Echo {
                origin: stamp(o),
                applied: stamp(a),
            });
            next += 1;
        }
        let mut nu = Vector6::zeros();
        nu[axis.dof()] = run.v[run.n0 + i];
        let mut eta = Vector6::new(0.0, 0.0, 5.0, 0.0, 0.0, 0.0);
        eta[axis.dof()] += run.e[run.n0 + i];
        let s = StateSample {
            stamp: stamp(i),
            eta,
            nu,
        };
        let status = monitor.evaluate(&Observation {
            delay: &delay,
            clock: None,
            state: Some(&s),
            flown: [true; 4],
            law,
        });
        if let Some(b) = status.breach {
            return Some(b.to_string());
        }
    }
    None
}

#[test]
fn per_axis_sampled_flights_with_the_monitor_in_the_loop() {
    let p = Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap();
    let c = certify(&p, Formulation::Global).unwrap();
    let law = PdLaw::new(&p, p.model().unwrap());
    let monitor = AssumptionMonitor::new(c.assumptions.clone(), &p.delay);
    let d2_steps = (p.delay.d2 / H).round() as usize;
    let max_d = d2_steps - HOLD_STEPS;
    // Largest change of the per-command delay that keeps the rate inside mu2 (whole steps).
    let max_step = (p.delay.mu2 * HOLD_STEPS as f64).floor() as usize;
    let mut rng = SmallRng::seed_from_u64(0x5a3b_1ed0);
    let (mut flights, mut worst, mut rate_fired) = (0, f64::NEG_INFINITY, 0);
    for (ax, axis) in c.axes.iter().zip(Axis::ALL) {
        let pl = &ax.plant;
        let data = sampled::data(pl, p.delay.d2, &p.certificate);
        let sol = sampled::solve(&data).expect("sampled loop certified");
        let vb = ax.velocity_bound.unwrap();
        let far: f64 = if axis == Axis::Yaw { 3.0 } else { 4.0 };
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
                for profile in 0..3 {
                    let (e0, v0) = match (profile + corner) % 3 {
                        0 => (far, 0.0),
                        1 => (-far, 0.999 * vb),
                        _ => (rng.gen_range(-far..far), rng.gen_range(-vb..vb)),
                    };
                    let seconds = 2.0 * e0.abs() / pl.terminal_speed.unwrap() + 20.0;
                    let n = (seconds / (H * HOLD_STEPS as f64)) as usize + 2;
                    let delays: Vec<usize> = match profile {
                        // The largest per-command delay the hold allows.
                        0 => vec![max_d; n],
                        // A walk inside [0, d2 - h] at rates within mu2.
                        1 => {
                            let mut d = rng.gen_range(0..=max_d);
                            (0..n)
                                .map(|_| {
                                    let step = rng.gen_range(0..=max_step);
                                    d = if rng.gen_bool(0.5) {
                                        (d + step).min(max_d)
                                    } else {
                                        d.saturating_sub(step)
                                    };
                                    d
                                })
                                .collect()
                        }
                        // Jumping anywhere inside [0, d2 - h] from one command to the next.
                        _ => (0..n).map(|_| rng.gen_range(0..=max_d)).collect(),
                    };
                    let cmds = Commands::new(&delays);
                    let run = sim.run(e0, v0, seconds, H, 0.6, |t| {
                        let i = (t / H + 1e-9).floor() as usize;
                        cmds.tau_steps(i) as f64 * H
                    });
                    assert!(
                        run.d.iter().all(|&d| d <= p.delay.d2 + 1e-12),
                        "tau above d2"
                    );
                    let (increase, _) = largest_increase(&data, &sol, mass, &run, 5);
                    let tail = run.e.len() - (2.0 / H) as usize;
                    let converged =
                        (tail..run.e.len()).all(|i| run.e[i].abs() < 1e-2 && run.v[i].abs() < 1e-2);
                    let fired = monitor_run(&monitor, &law, &p, axis, &run, &cmds);
                    let what = format!(
                        "{axis} m={mass} corner={corner} profile={profile} e0={e0:.2} v0={v0:.3}"
                    );
                    flights += 1;
                    worst = worst.max(increase);
                    assert!(converged, "{what}: did not converge");
                    assert!(
                        increase <= V_TOL,
                        "{what}: V rose by {increase:.3e} of V(0)"
                    );
                    match profile {
                        2 => {
                            let why = fired.unwrap_or_default();
                            assert!(why.contains("delay rate"), "{what}: {why}");
                            rate_fired += 1;
                        }
                        _ => assert_eq!(fired, None, "{what}: the monitor fired"),
                    }
                }
            }
        }
    }
    println!(
        "{flights} sampled per-axis flights, largest relative V increase {worst:.3e}; \
         jumping delays fired the rate check {rate_fired} times"
    );
    assert_eq!(flights, 48);
}

#[test]
fn a_per_command_delay_at_d2_ages_the_held_force_beyond_it_and_the_monitor_fires() {
    let p = Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap();
    let c = certify(&p, Formulation::Global).unwrap();
    let law = PdLaw::new(&p, p.model().unwrap());
    let monitor = AssumptionMonitor::new(c.assumptions.clone(), &p.delay);
    let pl = &c.axes[0].plant;
    let sim = AxisSim {
        mass: pl.mass[0],
        lambda: pl.damping_linear[0],
        quad: pl.damping_quadratic[0],
        kp: pl.kp,
        kd: pl.kd,
        saturation: pl.saturation,
    };
    let d2_steps = (p.delay.d2 / H).round() as usize;
    let cmds = Commands::new(&vec![d2_steps; 200]);
    let run = sim.run(1.0, 0.0, 3.0, H, 0.6, |t| {
        cmds.tau_steps((t / H + 1e-9).floor() as usize) as f64 * H
    });
    let largest = run.d.iter().cloned().fold(0.0, f64::max);
    assert!(largest > p.delay.d2 + 0.01, "{largest}");
    let fired = monitor_run(&monitor, &law, &p, Axis::X, &run, &cmds).expect("fired");
    assert!(fired.contains("force age"), "{fired}");
    // And the sampled functional flags a plant outside its ranges (mass m1 / 10) in the same
    // sampled loop: the V check can fail.
    let data = sampled::data(pl, p.delay.d2, &p.certificate);
    let sol = sampled::solve(&data).unwrap();
    let light = AxisSim {
        mass: 0.1 * pl.mass[0],
        ..sim
    };
    let max_d = d2_steps - HOLD_STEPS;
    let cmds = Commands::new(&vec![max_d; 2000]);
    let run = light.run(5.0, 0.0, 30.0, H, 0.6, |t| {
        cmds.tau_steps((t / H + 1e-9).floor() as usize) as f64 * H
    });
    let (increase, _) = largest_increase(&data, &sol, light.mass, &run, 5);
    println!("mass m1/10 in the sampled loop: V rose by {increase:.3e} of V(0)");
    assert!(increase > 10.0 * V_TOL, "{increase:.3e}");
}
