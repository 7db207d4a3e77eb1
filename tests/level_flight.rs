//! Level flight and the free surface (issue 11), flown in lockstep: the real `rov-sitl` vehicle
//! (quaternion plant with a free surface) and the real bridge endpoint joined by MAVLink frames.
//!
//! - the acceptance flight: default params, a (10, 8, +2) m target with half a turn of heading at
//!   the largest certified delay, reached with |roll| and |pitch| below 15 degrees all the way;
//! - a disarmed, positively buoyant vehicle rises at its terminal speed and floats for good;
//! - a target above the surface is refused, with a STATUSTEXT that says so;
//! - SURFACE rises to where the vehicle floats, not below it and not out of the water;
//! - and the acceptance flight again through the processes (`rovbridge sim --lockstep`, a ground
//!   station on UDP reading ATTITUDE).

use rovbridge_testkit as common;

use common::lockstep::Loop;
use common::*;
use nalgebra::Vector3;
use rovbridge::control::Target;
use rovbridge::params::{DelaySpec, Params};
use std::time::Duration;

fn params() -> Params {
    Params::load(default_params()).unwrap()
}

/// The default params with the vehicle starting `z` metres down, at rest, and a constant
/// one-way link delay of `ms` in each direction.
fn params_at(z: f64, ms: u32) -> Params {
    let mut p = params();
    p.sitl.initial_position = [0.0, 0.0, z];
    p.link.delay = format!("const:{ms}").parse::<DelaySpec>().unwrap();
    p.validate().unwrap();
    p
}

/// Largest |roll| and |pitch| (rad) of the plant so far, updated after every sample.
#[derive(Default)]
struct Tilt {
    roll: f64,
    pitch: f64,
}

impl Tilt {
    fn watch(&mut self, l: &Loop) {
        let e = l.sim.plant().eta();
        self.roll = self.roll.max(e[3].abs());
        self.pitch = self.pitch.max(e[4].abs());
    }
}

#[test]
fn oblique_target_with_a_half_turn_at_the_largest_delay_is_flown_level() {
    let p = params();
    // The largest round trip the run-time checks fly: the force in force must never be older
    // than d2, and it is held one state period h after it was computed, so d = d2 - h. Half of
    // it each way.
    let h = 1.0 / p.sitl.sample_hz;
    let largest = p.delay.d2 - h;
    let one_way = (largest * 1e3 / 2.0).round() as u32;
    let mut l = Loop::new(&params_at(p.sitl.initial_position[2], one_way));
    l.arm_guided();
    let goal = [10.0, 8.0, 2.0];
    let yaw = std::f64::consts::PI;
    l.bridge
        .propose_target(
            Target {
                position: Vector3::from(goal),
                yaw,
            },
            "test",
        )
        .unwrap();
    let mut tilt = Tilt::default();
    let start = l.now();
    l.run_until(start + 300.0, |l| {
        tilt.watch(l);
        let e = l.sim.plant().eta();
        let heading = rovbridge::model::wrap_angle(e[5] - yaw).abs();
        l.distance(goal) < 0.05 && heading < 0.02
    });
    let took = l.now() - start;
    let d = l.bridge.measured_delay().unwrap();
    println!(
        "reached in {took:.1} s at d = {d:.3} s; largest |roll| {:.2} deg, |pitch| {:.2} deg",
        tilt.roll.to_degrees(),
        tilt.pitch.to_degrees()
    );
    assert!((d - largest).abs() < 2e-3, "delay {d}");
    assert!(
        l.distance(goal) < 0.05,
        "not reached: {}",
        l.sim.plant().eta()
    );
    assert!(
        tilt.roll < 15f64.to_radians() && tilt.pitch < 15f64.to_radians(),
        "roll {:.1} deg, pitch {:.1} deg",
        tilt.roll.to_degrees(),
        tilt.pitch.to_degrees()
    );
}

#[test]
fn disarmed_buoyant_vehicle_rises_and_then_floats_at_the_surface_for_good() {
    let mut l = Loop::new(&params_at(5.0, 0));
    let model = l.sim.plant().model().clone();
    let float = model.floating_depth().unwrap();
    l.run_until(10.0, |_| false);
    // B - W = 2 N against the heave damping: about 0.17 m/s upwards.
    let w = l.sim.plant().nu()[2];
    assert!((-0.18..-0.16).contains(&w), "rise speed {w}");
    l.run_until(120.0, |_| false);
    let mut range = (f64::INFINITY, f64::NEG_INFINITY);
    l.run_until(180.0, |l| {
        let z = l.sim.plant().eta()[2];
        range = (range.0.min(z), range.1.max(z));
        false
    });
    println!(
        "afloat: z in [{:.4}, {:.4}] m, floating depth {float:.4} m",
        range.0, range.1
    );
    assert!(
        (range.0 - float).abs() < 2e-3 && (range.1 - float).abs() < 2e-3,
        "z in {range:?}, floating depth {float}"
    );
    assert!(!l.bridge.is_armed());
}

#[test]
fn target_above_the_surface_is_refused_and_says_so() {
    let mut l = Loop::new(&params_at(2.0, 0));
    l.arm_guided();
    let before = l.bridge.target();
    let refusal = l
        .bridge
        .propose_target(
            Target {
                position: Vector3::new(1.0, 1.0, -0.5),
                yaw: 0.0,
            },
            "test",
        )
        .unwrap_err();
    assert!(
        refusal.to_string().contains("above the surface"),
        "{refusal}"
    );
    l.run_until(l.now() + 0.1, |_| false);
    assert!(
        l.texts
            .iter()
            .any(|t| t.contains("Target refused") && t.contains("above the surface")),
        "{:?}",
        l.texts
    );
    assert_eq!(l.bridge.target(), before);
}

#[test]
fn surface_mode_rises_to_where_the_vehicle_floats() {
    let mut l = Loop::new(&params_at(3.0, 0));
    let float = l.sim.plant().model().floating_depth().unwrap();
    l.arm_guided();
    l.bridge.set_mode_number(9).expect("SURFACE");
    let target = l.bridge.target().unwrap();
    assert!((target.position.z - float).abs() < 1e-12, "{target:?}");
    let mut range = (f64::INFINITY, f64::NEG_INFINITY);
    l.run_until(l.now() + 90.0, |l| {
        let z = l.sim.plant().eta()[2];
        range = (range.0.min(z), range.1.max(z));
        false
    });
    let z = l.sim.plant().eta()[2];
    println!(
        "SURFACE: z in [{:.4}, {:.4}], ends at {z:.4}, floats at {float:.4}",
        range.0, range.1
    );
    // Up, never deeper than where it started and never out of the water beyond its float line.
    assert!(range.1 <= 3.0 + 1e-3, "{range:?}");
    assert!(range.0 > float - 0.05, "{range:?}");
    assert!((z - float).abs() < 0.01, "ends at {z}, floats at {float}");
}

#[tokio::test]
async fn rovbridge_sim_flies_the_acceptance_target_level_near_d2() {
    let p = params();
    // In real time the processes add scheduling jitter to the injected round trip (10 ms
    // measured on an idle machine), which would trip the force-age check at the largest
    // delay, d2 less one state period: 40 ms below that, for a loaded machine (the largest
    // delay itself is flown in lockstep above).
    let round_trip_ms = (p.delay.d2 - 1.0 / p.sitl.sample_hz) * 1e3 - 40.0;
    let one_way = format!("const:{}", round_trip_ms / 2.0);
    let mut gcs = Gcs::bind().await;
    // Real time: under `--speedup N` every millisecond the bridge's scheduler adds counts N
    // times on the vehicle's clock, and the force-age check (rightly) holds the vehicle.
    let sim = start_sim(&gcs, &["--link-delay", &one_way]).await;
    gcs.wait_heartbeat().await;
    gcs.wait_delay_measured().await;
    // This flight is about attitude in the real processes; on a loaded machine a scheduling
    // hiccup can age the force in force past d2, and the delay failsafe (tested on its own in
    // tests/guarantee.rs) would hold the vehicle where it is. Here it only warns.
    assert_eq!(gcs.param_set("FS_DLY_ENABLE", 1.0).await, 1.0);
    gcs.arm_guided().await;
    let (goal, yaw) = ([10.0f32, 8.0, 2.0], std::f32::consts::PI);
    gcs.target_until_accepted(goal, yaw).await;
    let (mut roll, mut pitch, mut heading) = (0.0f32, 0.0f32, f32::NAN);
    let (mut delay_ms, mut samples) = (0.0f32, 0u32);
    gcs.wait_for(Duration::from_secs(240), "level arrival", |m| match m {
        mavlink::dialects::common::MavMessage::ATTITUDE(a) => {
            roll = roll.max(a.roll.abs());
            pitch = pitch.max(a.pitch.abs());
            heading = a.yaw;
            samples += 1;
            None
        }
        mavlink::dialects::common::MavMessage::NAMED_VALUE_FLOAT(v)
            if v.name.starts_with(b"DELAY_MS") =>
        {
            delay_ms = delay_ms.max(v.value);
            None
        }
        mavlink::dialects::common::MavMessage::LOCAL_POSITION_NED(q) => {
            let d = ((q.x - goal[0]).powi(2) + (q.y - goal[1]).powi(2) + (q.z - goal[2]).powi(2))
                .sqrt();
            let turned = (heading.abs() - yaw).abs() < 0.05;
            (d < 0.05 && turned).then_some(())
        }
        _ => None,
    })
    .await;
    println!(
        "rovbridge sim: reached; largest |roll| {:.2} deg, |pitch| {:.2} deg over {samples} \
         ATTITUDE; largest DELAY_MS {delay_ms:.1}",
        roll.to_degrees(),
        pitch.to_degrees()
    );
    assert!(delay_ms >= round_trip_ms as f32 - 1.0, "{delay_ms}");
    assert!(roll < 15f32.to_radians() && pitch < 15f32.to_radians());
    drop(sim);
}

/// The Heavy (issue 11: "full-thrust surge on the Heavy stays within 10 degrees"), through the
/// bridge: its certificate holds (sway, roll and yaw linear damping from Wu 2018 where von
/// Benzon give 0, see the file), its derived box is full thrust, and the stabiliser holds roll
/// and pitch on the way. (Surging, swaying and heaving at once: the next test.)
#[test]
fn heavy_is_certified_and_flies_level_at_full_thrust_through_the_bridge() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/bluerov2-heavy.toml");
    let mut p = Params::load(path).unwrap();
    p.sitl.initial_position = [0.0, 0.0, 2.0];
    p.link.delay = "const:90".parse::<DelaySpec>().unwrap();
    let model = p.model().unwrap();
    let sat = p.control.saturation_box(&model);
    println!("Heavy box {sat:?}");
    assert!(sat[0] > 25.0, "full thrust box {sat:?}");
    let mut l = Loop::new(&p);
    l.arm_guided();
    let goal = [12.0, 0.0, 2.0];
    l.bridge
        .propose_target(
            Target {
                position: Vector3::from(goal),
                yaw: 0.0,
            },
            "test",
        )
        .unwrap_or_else(|r| panic!("refused: {r}"));
    let mut tilt = Tilt::default();
    let mut fastest = 0.0f64;
    let start = l.now();
    l.run_until(start + 120.0, |l| {
        tilt.watch(l);
        fastest = fastest.max(l.sim.plant().nu()[0].hypot(l.sim.plant().nu()[1]));
        l.distance(goal) < 0.05
    });
    println!(
        "Heavy: reached in {:.1} s, fastest {fastest:.2} m/s, largest |roll| {:.2} deg, |pitch| \
         {:.2} deg",
        l.now() - start,
        tilt.roll.to_degrees(),
        tilt.pitch.to_degrees()
    );
    assert!(l.distance(goal) < 0.05, "{}", l.sim.plant().eta());
    assert!(fastest > 0.3, "did not cruise at full thrust: {fastest}");
    assert!(tilt.roll < 10f64.to_radians() && tilt.pitch < 10f64.to_radians());
}

/// The coupled-envelope file (`certify --coupled --envelope` on the default vehicle, issue 11
/// section 4): its coupled x-y-yaw certificate holds, it is required, and the vehicle flies an
/// oblique target with a turn decided by it.
#[test]
fn coupled_envelope_file_is_certified_and_flies() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/bluerov2-coupled.toml");
    let p = Params::load(&path).unwrap();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params");
    let (cert, _) =
        rovbridge::certificate::load_or_solve(&p, p.certificate.formulation, &dir).unwrap();
    assert!(cert.coupled_required);
    let coupled = cert.coupled.as_ref().expect("coupled solved");
    assert!(coupled.certified, "{:?}", coupled.status);
    assert!(cert.certified);
    let mut l = Loop::new(&p);
    l.arm_guided();
    let z0 = p.sitl.initial_position[2];
    let goal = [3.0, 2.0, z0 + 0.5];
    l.bridge
        .propose_target(
            Target {
                position: Vector3::from(goal),
                yaw: 1.0,
            },
            "test",
        )
        .unwrap_or_else(|r| panic!("refused: {r}"));
    let mut tilt = Tilt::default();
    let start = l.now();
    l.run_until(start + 150.0, |l| {
        tilt.watch(l);
        l.distance(goal) < 0.05
    });
    println!(
        "coupled envelope: reached in {:.1} s; largest |roll| {:.2} deg, |pitch| {:.2} deg",
        l.now() - start,
        tilt.roll.to_degrees(),
        tilt.pitch.to_degrees()
    );
    assert!(l.distance(goal) < 0.05, "{}", l.sim.plant().eta());
    assert!(tilt.roll < 15f64.to_radians() && tilt.pitch < 15f64.to_radians());
}

/// The Heavy at full thrust in every direction (issue 11: "the Heavy file flies level at full
/// thrust"): surging, swaying and heaving at once with turns, which the Munk roll and pitch
/// moments of sway-heave and surge-heave work against. Each flight is reached with |roll| and
/// |pitch| below 10 degrees all the way. (With the former stabiliser, 1 N m/rad and 3 N m
/// reserved, the first manoeuvre rolled to 18 degrees, the assumption monitor held the vehicle
/// at the 15.5 degree level bound and the target was never reached.)
#[test]
fn heavy_flies_level_at_full_thrust_in_every_direction_with_turns() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/bluerov2-heavy.toml");
    let mut p = Params::load(path).unwrap();
    p.sitl.initial_position = [0.0, 0.0, 2.0];
    p.link.delay = "const:90".parse::<DelaySpec>().unwrap();
    let manoeuvres = [
        ([12.0, -4.0, 3.0], 1.0),
        ([-6.0, 10.0, 0.8], -2.0),
        ([4.0, 6.0, 5.0], 3.0),
        ([-10.0, -8.0, 4.0], -1.0),
    ];
    let mut worst = (0.0f64, 0.0f64);
    for (goal, yaw) in manoeuvres {
        let mut l = Loop::new(&p);
        l.arm_guided();
        l.bridge
            .propose_target(
                Target {
                    position: Vector3::from(goal),
                    yaw,
                },
                "test",
            )
            .unwrap_or_else(|r| panic!("refused: {r}"));
        let mut tilt = Tilt::default();
        let start = l.now();
        l.run_until(start + 150.0, |l| {
            tilt.watch(l);
            l.distance(goal) < 0.05
        });
        println!(
            "Heavy to {goal:?} turning to {yaw} rad: reached in {:.1} s, |roll| {:.2} deg, \
             |pitch| {:.2} deg",
            l.now() - start,
            tilt.roll.to_degrees(),
            tilt.pitch.to_degrees()
        );
        assert!(
            l.distance(goal) < 0.05,
            "{}; bridge said {:?}",
            l.sim.plant().eta(),
            l.texts
        );
        worst = (worst.0.max(tilt.roll), worst.1.max(tilt.pitch));
    }
    assert!(
        worst.0 < 10f64.to_radians() && worst.1 < 10f64.to_radians(),
        "roll {:.1} deg, pitch {:.1} deg",
        worst.0.to_degrees(),
        worst.1.to_degrees()
    );
}
