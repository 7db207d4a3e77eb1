//! Unit tests of the plant: energy, terminal speeds, the Munk moments, the free surface, the
//! quaternion attitude, RK4 order, thrust limits and the clock.

use super::*;
use rovbridge_core::axis::Axis;
use std::f64::consts::{FRAC_PI_2, TAU};

/// Depth (m) of the unit tests that are about the submerged vehicle: far from the surface.
const DEEP: f64 = 5.0;

fn params() -> Params {
    Params::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../params/bluerov2.toml"
    ))
    .unwrap()
}

/// The default file's vehicle, starting at rest `DEEP` metres down.
fn deep(mut p: Params) -> Params {
    p.sitl.initial_position = [0.0, 0.0, DEEP];
    p
}

/// The BlueROV2 made neutrally buoyant (W = B), still righted by its centre of gravity
/// below its centre of buoyancy.
fn neutral() -> Plant {
    let mut p = deep(params());
    p.vehicle.buoyancy = p.vehicle.weight;
    Plant::new(&p).unwrap()
}

/// The BlueROV2 with no hydrostatics at all (W = B, both acting at the origin): pure surge
/// is then decoupled from every other axis.
fn decoupled() -> Plant {
    Plant::new(&decoupled_params()).unwrap()
}

fn decoupled_params() -> Params {
    let mut p = deep(params());
    p.vehicle.buoyancy = p.vehicle.weight;
    p.vehicle.cog = [0.0; 3];
    p.vehicle.cob = [0.0; 3];
    p
}

/// Kinetic plus potential energy (J) of the neutral vehicle: the righting moment of weight
/// W at r_g below the centre of buoyancy derives from `W z_g (1 - cos(phi) cos(theta))`.
fn energy(plant: &Plant) -> f64 {
    let m = plant.model();
    let arm = m.r_g.z - m.r_b.z;
    let (phi, theta) = (plant.eta()[3], plant.eta()[4]);
    plant.kinetic_energy() + m.weight * arm * (1.0 - phi.cos() * theta.cos())
}

/// Thrusts that produce `wrench` on the controlled axes.
fn thrusts_for(plant: &Plant, wrench: Vector6<f64>) -> DVector<f64> {
    let f = plant.model().allocate(&wrench);
    let got = plant.model().wrench(&f);
    for i in Axis::ALL.map(Axis::dof) {
        assert!((got[i] - wrench[i]).abs() < 1e-9, "{got} vs {wrench}");
    }
    f
}

#[test]
fn unforced_neutral_vehicle_loses_energy_at_every_step() {
    let mut plant = neutral();
    assert!(plant.model().restoring(plant.eta()).norm() < 1e-12);
    plant.set_state(
        Vector6::new(0.0, 0.0, 5.0, 0.3, -0.2, 0.3),
        Vector6::new(0.8, -0.4, 0.3, 0.5, -0.4, 0.6),
    );
    let e0 = energy(&plant);
    let mut last = e0;
    for _ in 0..30_000 {
        plant.step(1e-3);
        let e = energy(&plant);
        assert!(e <= last + 1e-12, "energy grew from {last} to {e}");
        last = e;
    }
    assert!(last < 1e-3 * e0, "{last} of {e0} J left after 30 s");
    assert!(plant.nu().norm() < 0.02, "{}", plant.nu());
}

#[test]
fn constant_surge_thrust_reaches_the_damping_terminal_velocity() {
    let mut plant = decoupled();
    // The four horizontal thrusters pushing forward in pairs: the sway force and every
    // moment cancel exactly, so nothing perturbs the pure surge (open loop, the Munk
    // moments would amplify even rounding noise into pitch and yaw; see below).
    let a = 20.0 / (4.0 * plant.model().allocation[(0, 2)]);
    let f = DVector::from_vec(vec![-a, -a, a, a, 0.0, 0.0]);
    let w = plant.model().wrench(&f);
    assert!(w.iter().skip(1).all(|&x| x == 0.0), "{w}");
    let force = w[0];
    plant.set_thrusts(&f);
    plant.advance(Duration::from_secs(30));
    // lambda u + c u^2 = F, lambda = -X_u, c = -X_uu.
    let (lambda, c) = plant.model().axis_damping()[0];
    let expect = (-lambda + (lambda * lambda + 4.0 * c * force).sqrt()) / (2.0 * c);
    let u = plant.nu()[0];
    assert!((u - expect).abs() < 1e-9, "u = {u}, expected {expect}");
    assert!(
        plant.nu().iter().skip(1).all(|&x| x == 0.0),
        "{}",
        plant.nu()
    );
    assert!(plant.eta()[0] > 25.0, "{}", plant.eta());
}

/// Largest |pitch| (rad) over `secs` seconds of constant surge force `force` (N).
fn worst_pitch_under_surge(force: f64, secs: u64) -> f64 {
    let mut plant = neutral();
    let f = thrusts_for(&plant, Vector6::new(force, 0.0, 0.0, 0.0, 0.0, 0.0));
    plant.set_thrusts(&f);
    let mut worst = 0.0f64;
    for _ in 0..secs * 10 {
        plant.advance(Duration::from_millis(100));
        worst = worst.max(plant.eta()[4].abs());
    }
    worst
}

#[test]
fn pitch_diverges_above_the_munk_critical_speed() {
    // Moving forward, the added-mass Coriolis term gives the pitch moment
    // (Z_wdot - X_udot) u w (the Munk moment), against the righting moment W z_g sin(theta):
    // level flight is unstable above u_c = sqrt(W z_g / (|Z_wdot| - |X_udot|)), about
    // 0.5 m/s for this set. 5 N gives 0.43 m/s, 20 N would give 0.94 m/s.
    let m = neutral().model().clone();
    let u_c = m.munk_critical_speed().unwrap();
    let by_hand = (112.8f64 * 0.02 / (14.57 - 5.5)).sqrt();
    assert!(
        (u_c - by_hand).abs() < 1e-12 && (0.49..0.51).contains(&u_c),
        "{u_c}"
    );
    // The terminal speeds of the two forces bracket it.
    assert!(m.terminal_speed(0, 5.0) < u_c && m.terminal_speed(0, 20.0) > u_c);
    assert!(worst_pitch_under_surge(5.0, 10) < 0.05);
    assert!(worst_pitch_under_surge(20.0, 10) > 0.5);
}

#[test]
fn positively_buoyant_vehicle_rises_then_floats_at_the_surface_for_good() {
    let mut plant = Plant::new(&deep(params())).unwrap();
    let m = plant.model().clone();
    plant.advance(Duration::from_secs(20));
    // B - W = 2 N upwards against lambda w + c w^2 in heave: about 0.17 m/s.
    let rise = m.terminal_speed(2, m.buoyancy - m.weight);
    assert!((0.16..0.18).contains(&rise), "{rise}");
    assert!((plant.nu()[2] + rise).abs() < 1e-6, "w = {}", plant.nu()[2]);
    assert!(
        plant.eta()[2] < DEEP - 0.9 * rise * 20.0,
        "z = {}",
        plant.eta()[2]
    );
    // Afloat: the submerged part of the 0.254 m hull carries the weight, the origin (centre of
    // the hull) 0.12 m down and its top a few millimetres out of the water.
    let float = m.floating_depth().unwrap();
    let h = m.hull_height.unwrap();
    assert!((float - h * (m.weight / m.buoyancy - 0.5)).abs() < 1e-12);
    assert!(
        float > 0.0 && float - h / 2.0 < 0.0 && float - h / 2.0 > -0.01,
        "{float}"
    );
    plant.advance(Duration::from_secs(100));
    let mut highest = f64::INFINITY;
    let mut deepest = f64::NEG_INFINITY;
    for _ in 0..600 {
        plant.advance(Duration::from_millis(100));
        highest = highest.min(plant.eta()[2]);
        deepest = deepest.max(plant.eta()[2]);
    }
    assert!(
        (highest - float).abs() < 1e-3 && (deepest - float).abs() < 1e-3,
        "z in [{highest}, {deepest}] over a minute, floating depth {float}"
    );
    assert!(
        (plant.buoyancy() - m.weight).abs() < 0.05,
        "{}",
        plant.buoyancy()
    );
    assert!(plant.eta()[3].abs() < 1e-9 && plant.eta()[4].abs() < 1e-9);
}

/// Kinetic plus potential energy (J) of the vehicle whose centre of buoyancy is its origin:
/// `F(z) - W (z + (R r_g)_z)` (z down), `F' = B clamp(z / h + 1/2, 0, 1)` (the free surface).
fn energy_with_surface(plant: &Plant) -> f64 {
    let m = plant.model();
    let (b, h) = (m.buoyancy, m.hull_height.unwrap());
    let z = plant.position().z;
    let lift = if z < -h / 2.0 {
        -b * h / 2.0
    } else if z < h / 2.0 {
        b * (z + h / 2.0).powi(2) / (2.0 * h) - b * h / 2.0
    } else {
        b * z - b * h / 2.0
    };
    let zg = (plant.attitude() * m.r_g).z;
    plant.kinetic_energy() - m.weight * (z + zg) + lift
}

#[test]
fn unforced_vehicle_crossing_the_surface_loses_energy_at_every_step() {
    let mut plant = Plant::new(&params()).unwrap();
    assert_eq!(plant.model().r_b, Vector3::zeros());
    plant.set_state(
        Vector6::new(0.0, 0.0, 0.6, 0.4, -0.3, 1.0),
        Vector6::new(0.3, -0.2, -0.9, 0.6, -0.5, 0.4),
    );
    let e0 = energy_with_surface(&plant);
    let mut last = e0;
    let mut shallowest = f64::INFINITY;
    for _ in 0..20_000 {
        plant.step(1e-3);
        let e = energy_with_surface(&plant);
        assert!(
            e <= last + 1e-9,
            "energy grew from {last} to {e} at z = {}",
            plant.position().z
        );
        last = e;
        shallowest = shallowest.min(plant.position().z);
    }
    // It broke the surface on the way (the hull's top 5 cm or more out of the water).
    let h = plant.model().hull_height.unwrap();
    assert!(shallowest - h / 2.0 < -0.05, "{shallowest}");
}

#[test]
fn quaternion_attitude_goes_through_a_full_loop_in_pitch() {
    // No hydrostatics and no rotational damping, and the BlueROV2's rotational inertia is
    // isotropic (0.28 kg m^2 on each axis with added mass): a free rotation at a constant body
    // rate, so the attitude is exactly q0 (x) exp(omega t / 2). About an axis 45 degrees
    // between forward and down, the nose goes straight down once per turn, where the Euler
    // rates (1/cos(pitch)) are singular while roll and yaw change.
    let mut p = decoupled_params();
    for i in 3..6 {
        p.vehicle.linear_damping[i] = 0.0;
        p.vehicle.quadratic_damping[i] = 0.0;
    }
    let mut plant = Plant::new(&p).unwrap();
    let m = plant.model().m;
    assert!((m[(3, 3)] - m[(4, 4)]).abs() < 1e-12 && (m[(4, 4)] - m[(5, 5)]).abs() < 1e-12);
    let rate = 1.0;
    let axis = Vector3::new(1.0, 0.0, 1.0).normalize();
    let omega = axis * rate;
    let nu = Vector6::new(0.0, 0.0, 0.0, omega.x, omega.y, omega.z);
    plant.set_state(Vector6::new(0.0, 0.0, DEEP, 0.0, 0.0, 0.0), nu);
    let q0 = plant.attitude();
    let period = TAU / rate;
    let steps = 2000;
    let mut steepest = 0.0f64;
    for _ in 0..steps {
        plant.advance(Duration::from_secs_f64(period / steps as f64));
        // The plant's own clock: Duration rounds each step to whole nanoseconds.
        let t = plant.time();
        let expected = q0 * UnitQuaternion::from_scaled_axis(omega * t);
        let (a, b) = (
            plant.attitude().into_inner().coords,
            expected.into_inner().coords,
        );
        let err = (a - b).norm().min((a + b).norm());
        assert!(err < 1e-8, "at t = {t}: {err} off");
        // The Euler angles reported are finite and describe the same attitude, and so does
        // the ODOMETRY the vehicle sends (ATTITUDE is built from it).
        let e = plant.eta();
        assert!(e.iter().all(|x| x.is_finite()), "{e}");
        let from_euler = UnitQuaternion::from_euler_angles(e[3], e[4], e[5]);
        assert!(from_euler.angle_to(&plant.attitude()) < 1e-6);
        let sent = rovbridge_core::contract::state_message(&plant.sample());
        let mavlink::dialects::common::MavMessage::ODOMETRY(o) = sent else {
            unreachable!()
        };
        let got = rovbridge_core::contract::parse_state(&o).unwrap();
        let back = UnitQuaternion::from_euler_angles(got.eta[3], got.eta[4], got.eta[5]);
        assert!(back.angle_to(&plant.attitude()) < 1e-5, "at t = {t}");
        steepest = steepest.max(e[4].abs());
    }
    assert!(steepest > FRAC_PI_2 - 0.01, "{steepest}");
    assert!((plant.time() - period).abs() < 1e-5);
    let end = q0 * UnitQuaternion::from_scaled_axis(omega * (plant.time() - period));
    let (a, b) = (
        plant.attitude().into_inner().coords,
        end.into_inner().coords,
    );
    assert!((a - b).norm().min((a + b).norm()) < 1e-8);
    assert!((plant.nu() - nu).norm() < 1e-12);
}

#[test]
fn surge_follows_the_heading_in_the_world() {
    for (psi, dir) in [
        (FRAC_PI_2, Vector3::new(0.0, 1.0, 0.0)),
        (std::f64::consts::PI, Vector3::new(-1.0, 0.0, 0.0)),
        (-FRAC_PI_2 / 2.0, Vector3::new(1.0, -1.0, 0.0).normalize()),
    ] {
        let mut plant = neutral();
        plant.set_state(
            Vector6::new(0.0, 0.0, DEEP, 0.0, 0.0, psi),
            Vector6::zeros(),
        );
        let f = thrusts_for(&plant, Vector6::new(5.0, 0.0, 0.0, 0.0, 0.0, 0.0));
        plant.set_thrusts(&f);
        plant.advance(Duration::from_secs(5));
        let p = plant.position() - Vector3::new(0.0, 0.0, DEEP);
        let horizontal = Vector3::new(p.x, p.y, 0.0);
        assert!(horizontal.norm() > 1.0, "{p}");
        assert!(
            (horizontal.normalize() - dir).norm() < 1e-6,
            "yaw {psi}: moved {p}"
        );
        // Only the pitch transient (thrust above the centre of gravity) moves it in z.
        assert!(p.z.abs() < 0.05, "{p}");
        let turned = rovbridge_core::model::wrap_angle(plant.eta()[5] - psi);
        assert!(turned.abs() < 1e-9, "yaw {} for {psi}", plant.eta()[5]);
    }
}

#[test]
fn yaw_moment_turns_the_vehicle_and_the_forward_axis_with_it() {
    let mut plant = neutral();
    let moment = 0.5;
    let f = thrusts_for(&plant, Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, moment));
    plant.set_thrusts(&f);
    plant.advance(Duration::from_secs(2));
    // Positive N turns clockwise seen from above (FRD / NED): yaw grows, and the rate
    // settles where lambda r + c r^2 = N.
    let (lambda, c) = plant.model().axis_damping()[3];
    let r = (-lambda + (lambda * lambda + 4.0 * c * moment).sqrt()) / (2.0 * c);
    assert!((plant.nu()[5] - r).abs() < 1e-3, "r = {}", plant.nu()[5]);
    assert!(plant.eta()[5] > 0.8, "yaw {}", plant.eta()[5]);
    // Coast until the turn has nearly stopped, then push forward with no moment: the
    // vehicle moves along its new heading, not along north.
    plant.set_thrusts(&DVector::zeros(f.len()));
    plant.advance(Duration::from_secs(10));
    let psi0 = plant.eta()[5];
    let f = thrusts_for(&plant, Vector6::new(5.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    plant.set_thrusts(&f);
    let start = plant.position();
    plant.advance(Duration::from_secs(2));
    let moved = plant.position() - start;
    let course = moved.y.atan2(moved.x);
    let psi1 = plant.eta()[5];
    assert!(moved.norm() > 0.3, "{moved}");
    assert!(
        course > psi0.min(psi1) - 0.01 && course < psi0.max(psi1) + 0.01,
        "course {course}, heading from {psi0} to {psi1}"
    );
}

#[test]
fn surging_vehicle_is_directionally_unstable_in_yaw() {
    // The Munk moment (Y_vdot - X_udot) u v beats the tiny yaw damping N_r at any useful
    // speed: open loop, a heading error of 1 mrad grows while the vehicle surges.
    let mut plant = neutral();
    plant.set_state(
        Vector6::zeros(),
        Vector6::new(0.4, 0.0, 0.0, 0.0, 0.0, 1e-3),
    );
    let f = thrusts_for(&plant, Vector6::new(5.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    plant.set_thrusts(&f);
    plant.advance(Duration::from_secs(5));
    assert!(plant.eta()[5].abs() > 0.1, "yaw {}", plant.eta()[5]);
}

/// The state after 4 s of a manoeuvre on every axis, integrated at `dt`; `smooth` drops the
/// quadratic damping, whose `|nu|` is not differentiable where a velocity changes sign.
fn manoeuvre(dt: f64, smooth: bool) -> (Vector6<f64>, Vector6<f64>) {
    let mut p = params();
    if smooth {
        p.vehicle.quadratic_damping = [0.0; 6];
    }
    let mut plant = Plant::new(&p).unwrap();
    plant.set_state(
        Vector6::new(1.0, -2.0, 3.0, 0.2, -0.1, 2.5),
        Vector6::new(0.5, 0.3, -0.2, 0.4, 0.3, -0.5),
    );
    let f = thrusts_for(&plant, Vector6::new(15.0, -10.0, 8.0, 0.0, 0.0, 1.0));
    plant.set_thrusts(&f);
    let n = (4.0 / dt).round() as usize;
    for _ in 0..n {
        plant.step(dt);
    }
    (*plant.eta(), *plant.nu())
}

#[test]
fn rk4_converges_as_the_step_is_halved() {
    let (e1, n1) = manoeuvre(1e-3, false);
    let (e2, n2) = manoeuvre(5e-4, false);
    let diff = (e1 - e2).norm() + (n1 - n2).norm();
    assert!(diff < 1e-9, "halving 1 ms changed the state by {diff}");
    // Fourth order on the smooth model: halving the step divides the error by about 16.
    let (er, nr) = manoeuvre(1e-4, true);
    let err = |(e, n): (Vector6<f64>, Vector6<f64>)| (e - er).norm() + (n - nr).norm();
    let coarse = err(manoeuvre(2.5e-3, true));
    let fine = err(manoeuvre(1.25e-3, true));
    let ratio = coarse / fine;
    assert!(
        (12.0..20.0).contains(&ratio),
        "error {coarse} at 2.5 ms, {fine} at 1.25 ms (ratio {ratio}): not fourth order"
    );
}

#[test]
fn thrusts_are_clamped_and_sanitised() {
    let mut plant = neutral();
    let n = plant.model().thruster_count();
    let mut f = DVector::from_element(n, 1000.0);
    f[1] = -1000.0;
    f[2] = f64::NAN;
    plant.set_thrusts(&f);
    let t = plant.thrusts();
    assert_eq!(t[0], plant.model().max_forward[0]);
    assert_eq!(t[1], -plant.model().max_reverse[1]);
    assert_eq!(t[2], 0.0);
    assert_eq!(*plant.wrench(), plant.model().wrench(t));
}

#[test]
fn advance_lands_on_the_duration_and_stamps_in_microseconds() {
    let mut plant = neutral();
    plant.advance(Duration::from_micros(2_500_250));
    assert!((plant.time() - 2.50025).abs() < 1e-12);
    assert_eq!(plant.sample().stamp, Stamp(2_500_250));
}

fn heavy() -> Params {
    let p = Params::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../params/bluerov2-heavy.toml"
    ))
    .unwrap();
    deep(p)
}

/// Flies `p` from rest `DEEP` down, heading north with `[roll, pitch]`, towards `north` metres
/// ahead at the same depth, with the bridge's PD law and stabiliser, the command computed from
/// the state 0.2 s (d2) old; returns the largest tilt from level (rad) and the plant at the end.
fn fly_with_law(p: &Params, tilt0: [f64; 2], north: f64, secs: f64) -> (f64, Plant) {
    let delay = p.delay.d2;
    let eta0 = Vector6::new(0.0, 0.0, DEEP, tilt0[0], tilt0[1], 0.0);
    let target = rovbridge_core::control::Target {
        position: Vector3::new(north, 0.0, DEEP),
        yaw: 0.0,
    };
    let law = rovbridge_core::control::PdLaw::new(p, p.model().unwrap());
    let mut plant = Plant::new(p).unwrap();
    plant.set_state(eta0, Vector6::zeros());
    let dt = plant.physics_dt();
    let lag = (delay / dt).round() as usize;
    let mut history: std::collections::VecDeque<_> =
        std::iter::repeat_n(plant.sample(), lag + 1).collect();
    let mut tilt = 0.0f64;
    for _ in 0..(secs / dt) as usize {
        let old = history.pop_front().unwrap();
        plant.set_thrusts(&law.step(&old, &target).thrusts);
        plant.step(dt);
        history.push_back(plant.sample());
        tilt = tilt.max(
            plant
                .attitude()
                .angle_to(&UnitQuaternion::from_euler_angles(0.0, 0.0, plant.eta()[5])),
        );
    }
    (tilt, plant)
}

#[test]
fn heavy_holds_roll_and_pitch_and_surges_level_at_full_thrust() {
    let p = heavy();
    let m = p.model().unwrap();
    assert_eq!(m.stabilised(), [true, true]);
    // Its pitch is held, so the Munk envelope does not cut its box: full thrust.
    let b = p.control.saturation_box(&m);
    let full = m.attainable_box(&p.control.attitude.limit);
    assert!((b[0] - 0.9 * full[0]).abs() < 1e-9 && b[0] > 20.0, "{b:?}");
    let (tilt, plant) = fly_with_law(&p, [0.0; 2], 30.0, 20.0);
    println!(
        "Heavy, full-thrust surge ({:.1} N): {:.2} m/s, largest tilt {:.2} deg",
        b[0],
        plant.nu()[0],
        tilt.to_degrees()
    );
    // Saturated all the way: at the terminal speed of the full box (von Benzon's damping keeps
    // that below the Heavy's own critical Munk speed, 0.73 m/s; its stabiliser holds pitch).
    let terminal = m.terminal_speed(0, b[0]);
    let u = plant.nu()[0];
    assert!((u - terminal).abs() < 0.02 * terminal, "{u} vs {terminal}");
    assert!(tilt < 10f64.to_radians(), "{} deg", tilt.to_degrees());
    // A step of 0.3 rad in roll and in pitch at a hold: back within 1 degree.
    let (_, plant) = fly_with_law(&p, [0.3, 0.3], 0.0, 10.0);
    let e = plant.eta();
    assert!(
        e[3].abs() < 1f64.to_radians() && e[4].abs() < 1f64.to_radians(),
        "{e}"
    );
}
