//! Criterion benchmarks of the two inner loops: one RK4 step of the plant at 1 kHz, and one
//! step of the PD law (state sample in, thruster command out).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{DVector, Vector3, Vector6};
use rov_sitl::plant::Plant;
use rovbridge::control::{PdLaw, Stamp, StateSample, Target};
use rovbridge::params::Params;

fn params() -> Params {
    Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap()
}

fn plant_step(c: &mut Criterion) {
    let mut plant = Plant::new(&params()).unwrap();
    plant.set_state(
        Vector6::new(1.0, -2.0, 3.0, 0.05, -0.03, 2.0),
        Vector6::new(0.3, 0.1, -0.1, 0.02, 0.01, 0.2),
    );
    plant.set_thrusts(&DVector::from_vec(vec![10.0, -8.0, 12.0, -5.0, 6.0, 6.0]));
    let dt = plant.physics_dt();
    c.bench_function("plant_rk4_step_1khz", |b| {
        b.iter(|| plant.step(black_box(dt)))
    });
}

fn pd_step(c: &mut Criterion) {
    let p = params();
    let law = PdLaw::new(&p, p.model().unwrap());
    let sample = StateSample {
        stamp: Stamp(1_000_000),
        eta: Vector6::new(1.0, -2.0, 3.0, 0.05, -0.03, 2.0),
        nu: Vector6::new(0.3, 0.1, -0.1, 0.02, 0.01, 0.2),
    };
    let target = Target {
        position: Vector3::new(2.0, 1.0, 0.5),
        yaw: 0.5,
    };
    c.bench_function("pd_law_step", |b| {
        b.iter(|| law.step(black_box(&sample), black_box(&target)))
    });
}

criterion_group!(benches, plant_step, pd_step);
criterion_main!(benches);
