//! Closed loop in process, no sockets: the bridge's delayed saturated PD law ([`PdLaw`]) flies
//! the SITL plant ([`Plant`]) through a link of constant delay, 25 ms each way (50 ms round
//! trip), with state samples at `[sitl] sample_hz` and the gains of `params/bluerov2.toml`.
//!
//! The command computed from the sample taken at `t - 50 ms` takes effect at `t` and is held
//! until the next one. The tests check convergence to the target, that the allocation never
//! needed clipping (the saturation box is attainable), and that yaw takes the short way round.

use nalgebra::{DVector, Vector3};
use rov_sitl::linkmodel::LinkDirection;
use rov_sitl::plant::Plant;
use rovbridge::control::{PdLaw, StateSample, Target, ThrustCommand};
use rovbridge::model::{wrap_angle, VehicleModel};
use rovbridge::params::{DelaySpec, LinkDirectionName, Params};
use std::time::Duration;

/// One-way delay of each direction (s).
const ONE_WAY: f64 = 0.025;

fn params() -> Params {
    Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap()
}

/// What a run did.
struct Run {
    /// Final state.
    last: StateSample,
    /// Yaw (rad) at every millisecond.
    yaw: Vec<f64>,
    /// Largest thrust the PD law asked for, before any clamp, as a fraction of the limit in
    /// its direction.
    worst_demand: f64,
    /// Commands applied.
    applied: usize,
}

/// The thrusts the allocation asks for before clamping, as fractions of each thruster's limit
/// in the direction asked.
fn demand(model: &VehicleModel, cmd: &ThrustCommand) -> Vec<f64> {
    let raw = &model.allocation_pinv * DVector::from_column_slice(cmd.wrench.as_slice());
    raw.iter()
        .enumerate()
        .map(|(i, &f)| {
            if f >= 0.0 {
                f / model.max_forward[i]
            } else {
                -f / model.max_reverse[i]
            }
        })
        .collect()
}

/// Flies from rest at `start` (x, y, z, yaw) to `target` for `secs` simulated seconds.
fn fly(start: [f64; 4], target: &Target, secs: u64) -> Run {
    let mut p = params();
    p.sitl.initial_position = [start[0], start[1], start[2]];
    p.sitl.initial_attitude = [0.0, 0.0, start[3]];
    p.link.delay = DelaySpec::Const { ms: ONE_WAY * 1e3 };
    p.validate().unwrap();
    let model = p.model().unwrap();
    let law = PdLaw::new(&p, model.clone());
    let mut plant = Plant::new(&p).unwrap();
    let mut state_link = LinkDirection::new(&p.link.direction(LinkDirectionName::State), 1);
    let mut command_link = LinkDirection::new(&p.link.direction(LinkDirectionName::Command), 2);

    let sample_every_ms = (1e3 / p.sitl.sample_hz).round() as u64;
    assert_eq!(sample_every_ms, 20, "the test assumes 50 Hz samples");
    let mut states: Vec<(f64, StateSample)> = Vec::new();
    let mut commands: Vec<(f64, StateSample, ThrustCommand)> = Vec::new();
    let mut run = Run {
        last: plant.sample(),
        yaw: Vec::new(),
        worst_demand: 0.0,
        applied: 0,
    };
    for ms in 0..=secs * 1000 {
        let now = ms as f64 * 1e-3;
        let due = |at: f64| at <= now + 1e-9;
        if ms % sample_every_ms == 0 {
            let s = plant.sample();
            for at in state_link.schedule(now, &plant.position()) {
                states.push((at, s));
            }
        }
        // The bridge computes a command from each sample as it arrives.
        for (_, s) in states.iter().filter(|(at, _)| due(*at)) {
            let cmd = law.step(s, target);
            for d in demand(&model, &cmd) {
                run.worst_demand = run.worst_demand.max(d);
            }
            for i in 0..cmd.thrusts.len() {
                let f = cmd.thrusts[i];
                assert!(
                    f <= model.max_forward[i] && f >= -model.max_reverse[i],
                    "thruster {i} commanded {f} N at {now} s"
                );
            }
            for at in command_link.schedule(now, &plant.position()) {
                commands.push((at, *s, cmd.clone()));
            }
        }
        states.retain(|(at, _)| !due(*at));
        // The vehicle applies each command as it arrives and holds it.
        for (_, origin, cmd) in commands.iter().filter(|(at, _, _)| due(*at)) {
            let round_trip = now - origin.stamp.as_secs_f64();
            assert!(
                (round_trip - 2.0 * ONE_WAY).abs() < 1e-6,
                "round trip {round_trip} s at {now} s"
            );
            plant.set_thrusts(&cmd.thrusts);
            run.applied += 1;
        }
        commands.retain(|(at, _, _)| !due(*at));
        run.yaw.push(plant.eta()[5]);
        plant.advance(Duration::from_millis(1));
    }
    run.last = plant.sample();
    run
}

fn errors(run: &Run, target: &Target) -> (f64, f64) {
    let e = target.error(&run.last.eta);
    (
        Vector3::new(e[0], e[1], e[2]).norm(),
        e[3].abs().to_degrees(),
    )
}

#[test]
fn pd_law_reaches_the_target_through_a_50_ms_round_trip() {
    let target = Target {
        position: Vector3::new(2.0, 1.0, 0.5),
        yaw: 30f64.to_radians(),
    };
    let run = fly([0.0; 4], &target, 60);
    let (pos, yaw) = errors(&run, &target);
    assert!(
        pos < 0.05 && yaw < 1.0,
        "after 60 s: {pos:.4} m and {yaw:.3} deg off (eta {:?})",
        run.last.eta.as_slice()
    );
    // One command per sample, every 20 ms, from 50 ms on.
    assert_eq!(run.applied, (60_000 - 50) / 20 + 1);
    assert!(
        run.worst_demand <= 1.0 + 1e-9,
        "the allocation asked for {:.3} of a thruster's limit",
        run.worst_demand
    );
    // The vehicle is at rest, level, at the end.
    assert!(run.last.nu.norm() < 1e-3, "{}", run.last.nu);
}

#[test]
fn yaw_takes_the_short_way_across_the_wrap() {
    for (from, to) in [
        (170.0f64, -170.0f64),
        (-170.0, 170.0),
        (-135.0, 135.0),
        (45.0, -45.0),
    ] {
        // A pure turn (and a dive): translating, the Munk moment (Y_vdot - X_udot) u v pushes
        // yaw off by tens of degrees, which is the plant, not the wrap under test.
        let target = Target {
            position: Vector3::new(0.0, 0.0, 0.5),
            yaw: to.to_radians(),
        };
        let run = fly([0.0, 0.0, 0.0, from.to_radians()], &target, 60);
        let (pos, yaw) = errors(&run, &target);
        assert!(
            pos < 0.05 && yaw < 1.0,
            "{from} -> {to} deg: {pos:.4} m and {yaw:.3} deg off"
        );
        assert!(run.worst_demand <= 1.0 + 1e-9, "{}", run.worst_demand);
        // Every heading on the way lies on the short arc from `from` to `to` (1 degree of
        // overshoot allowed at either end).
        let arc = wrap_angle((to - from).to_radians());
        let slack = 1f64.to_radians();
        for (ms, &psi) in run.yaw.iter().enumerate() {
            let along = wrap_angle(psi - from.to_radians()) * arc.signum();
            assert!(
                along > -slack && along < arc.abs() + slack,
                "{from} -> {to} deg: heading {:.1} deg at {ms} ms is off the short arc",
                psi.to_degrees()
            );
        }
    }
}
