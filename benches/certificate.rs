//! Criterion benchmarks of the certificate: solving all four axes of `params/bluerov2.toml`
//! with each formulation (compare with `tests/python/crosscheck_cvxpy.py`, which times the cvxpy
//! build of the same `global` problems), the coupled x-y-yaw solve of the coupled-envelope file
//! (`params/bluerov2-coupled.toml`, certified) and of the default file (not certified), and the
//! acceptance decision per target.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rovbridge::certificate::{
    axis_plants, certify, certify_coupled, AcceptanceInput, AxisState, Formulation,
};
use rovbridge::params::Params;

fn params() -> Params {
    Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap()
}

fn certify_all_axes(c: &mut Criterion) {
    let p = params();
    let mut g = c.benchmark_group("certify_bluerov2_4_axes");
    g.sample_size(10);
    for f in [Formulation::Global, Formulation::Theorem1] {
        g.bench_function(f.as_str(), |b| {
            b.iter(|| certify(black_box(&p), f).unwrap())
        });
    }
    g.finish();
}

fn coupled_solve(c: &mut Criterion) {
    let mut g = c.benchmark_group("certify_coupled");
    g.sample_size(10);
    for file in ["bluerov2-coupled", "bluerov2"] {
        let p = Params::load(format!("{}/params/{file}.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let plants = axis_plants(&p).unwrap();
        g.bench_function(file, |b| {
            b.iter(|| certify_coupled(black_box(&p), black_box(&plants)).unwrap())
        });
    }
    g.finish();
}

fn decide(c: &mut Criterion) {
    let p = params();
    let cert = certify(&p, Formulation::Global).unwrap();
    assert!(cert.certified);
    let mut input = AcceptanceInput {
        axes: [AxisState {
            error: 12.0,
            velocity: 0.3,
        }; 4],
        delay: 0.12,
        delay_rate: 0.01,
        heading: 0.0,
    };
    input.axes[3].error = 1.2;
    c.bench_function("certificate_decide_per_target", |b| {
        b.iter(|| black_box(&cert).decide(black_box(&input)))
    });
}

criterion_group!(benches, certify_all_axes, coupled_solve, decide);
criterion_main!(benches);
