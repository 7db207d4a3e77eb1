//! Criterion: one control cycle of the endpoint (state datagram bytes in -> decode -> PD law ->
//! allocation -> encoded command out, no sockets), and the delay measurement and monitor alone.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use mavlink::dialects::common::MavMessage;
use nalgebra::Vector6;
use rovbridge::contract::{self, Echo};
use rovbridge::control::{DelayMonitor, Stamp, StateSample, Target};
use rovbridge::link::{Encoder, FrameDecoder};
use rovbridge::params::Params;
use rovbridge::vehicle::{CertificateGate, Dest, Vehicle};
use std::path::Path;
use std::time::Duration;

fn params_path() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml"))
}

fn datagram(enc: &mut Encoder, k: u64) -> Vec<u8> {
    let t = k * 20_000;
    let echo = Echo {
        origin: Stamp(t.saturating_sub(20_000) + 1),
        applied: Stamp(t.saturating_sub(20_000) + 50_001),
    };
    let s = StateSample {
        stamp: Stamp(t + 1),
        eta: Vector6::new(0.1, -0.2, 0.3, 0.01, -0.02, 0.4),
        nu: Vector6::new(0.2, 0.1, -0.05, 0.0, 0.0, 0.05),
    };
    let mut b = enc.encode(&contract::echo_message(&echo, 1, 191));
    b.extend(enc.encode(&contract::state_message(&s)));
    b
}

fn control_cycle(c: &mut Criterion) {
    let params = Params::load(params_path()).unwrap();
    let gate = CertificateGate::for_params(&params, params_path());
    let mut v = Vehicle::new(params, Box::new(gate)).unwrap();
    let mut venc = Encoder::new(1, 1);
    let mut benc = Encoder::new(1, 191);
    let mut dec = FrameDecoder::default();
    // Warm up: enough samples for the delay and its rate, then armed in GUIDED with a target.
    let mut k = 1u64;
    for _ in 0..100 {
        let bytes = datagram(&mut venc, k);
        for f in dec.decode_all(&bytes) {
            v.handle_plant(
                Duration::from_micros(k * 20_000),
                &f.inbound.header,
                &f.inbound.message,
            );
        }
        v.step(Duration::from_micros(k * 20_000));
        v.drain().for_each(drop);
        k += 1;
    }
    v.set_mode_number(4).unwrap();
    v.set_armed(true).unwrap();
    let _ = v.propose_target(
        Target {
            position: nalgebra::Vector3::new(2.0, 1.0, 0.5),
            yaw: 0.5,
        },
        "bench",
    );
    v.drain().for_each(drop);
    c.bench_function("control_cycle_bytes_in_command_out", |b| {
        b.iter(|| {
            let bytes = datagram(&mut venc, k);
            k += 1;
            let now = Duration::from_micros(k * 20_000);
            for f in dec.decode_all(&bytes) {
                v.handle_plant(now, &f.inbound.header, &f.inbound.message);
            }
            v.step(now);
            let mut out = 0usize;
            for (dest, m) in v.drain() {
                if dest == Dest::Plant && matches!(m, MavMessage::HIL_ACTUATOR_CONTROLS(_)) {
                    out += benc.encode(&m).len();
                }
            }
            black_box(out)
        })
    });
    let bounds = Params::load(params_path()).unwrap().delay;
    let mut mon = DelayMonitor::new(bounds, rovbridge::control::RATE_WINDOW_S);
    let mut n = 1u64;
    c.bench_function("delay_measure_and_monitor", |b| {
        b.iter(|| {
            n += 1;
            let e = Echo {
                origin: Stamp(n * 20_000),
                applied: Stamp(n * 20_000 + 40_000 + (n % 7) * 100),
            };
            mon.observe(black_box(&e));
            black_box(mon.violation())
        })
    });
}

criterion_group!(benches, control_cycle);
criterion_main!(benches);
