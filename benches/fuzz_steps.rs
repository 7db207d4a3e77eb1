//! Issue 13's fuzz extension as a measurement: `ROVBRIDGE_FUZZ_INPUTS` (default 1,000,000)
//! random inputs of `rovbridge_testkit::fuzz_inputs::Inputs` (mutated flights, clock ticks,
//! and whole datagrams of up to 64 KB on the ground-station and the plant link, signing on
//! and off on each) through the vehicle rig of `rovbridge_testkit::harness`: the link's own
//! datagram decoder and security layers into a fresh `Vehicle` per input, with the rig's
//! invariants checked after every message. An invariant violation or any other panic is a
//! crash: the input is written to `$TMPDIR/rovbridge-fuzz-crash-SEED-INDEX` and the run fails.
//!
//! It prints the slowest piece of the bridge's work the rig timed (decoding and admitting one
//! datagram, handling one message, one control step, one tick; see `Rig::slowest`) over all
//! inputs, its distribution per input, and how many were above 1 ms (the goal: none).
//!
//! Run: `cargo bench --bench fuzz_steps` (`ROVBRIDGE_FUZZ_SEED` picks the sequence, default 13).

use rovbridge_testkit::harness::{default_params, Inputs, Rig};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let n = env_u64("ROVBRIDGE_FUZZ_INPUTS", 1_000_000);
    let seed = env_u64("ROVBRIDGE_FUZZ_SEED", 13);
    let params = default_params(env!("CARGO_MANIFEST_DIR").as_ref());
    let start = Instant::now();
    let (mut bytes, mut handled, mut admitted) = (0u64, 0u64, 0u64);
    let mut slowest = Vec::with_capacity(n as usize);
    let mut worst = (Duration::ZERO, 0u64);
    for (i, input) in Inputs::new(seed).take(n as usize).enumerate() {
        bytes += input.len() as u64;
        let rig = match catch_unwind(AssertUnwindSafe(|| Rig::feed(&params, &input))) {
            Ok(rig) => rig,
            Err(panic) => {
                let path = std::env::temp_dir().join(format!("rovbridge-fuzz-crash-{seed}-{i}"));
                std::fs::write(&path, &input).expect("crash input written");
                eprintln!(
                    "crash on input {i} (seed {seed}), saved to {}",
                    path.display()
                );
                std::panic::resume_unwind(panic);
            }
        };
        handled += rig.handled;
        admitted += rig.admitted;
        if rig.slowest > worst.0 {
            worst = (rig.slowest, i as u64);
        }
        slowest.push(rig.slowest.as_nanos() as u64);
        if (i + 1) % 100_000 == 0 {
            eprintln!("  {} inputs, {:.0} s", i + 1, start.elapsed().as_secs_f64());
        }
    }
    slowest.sort_unstable();
    let pct = |p: f64| {
        let rank = ((p * slowest.len() as f64).ceil() as usize).clamp(1, slowest.len());
        slowest[rank - 1] as f64 / 1e3
    };
    let over = slowest.iter().filter(|&&ns| ns > 1_000_000).count();
    println!(
        "{n} inputs (seed {seed}), {:.1} MB, {handled} messages handled ({admitted} admitted on \
         the ground-station link), {:.0} s: no crash",
        bytes as f64 / 1e6,
        start.elapsed().as_secs_f64()
    );
    println!(
        "slowest piece of work per input (µs): p50 {:.1}, p99 {:.1}, p99.9 {:.1}, p99.99 {:.1}, \
         max {:.1} (input {}); {over} inputs above 1 ms",
        pct(0.5),
        pct(0.99),
        pct(0.999),
        pct(0.9999),
        worst.0.as_nanos() as f64 / 1e3,
        worst.1
    );
    println!(
        "{}: no piece of work above 1 ms",
        if over == 0 { "PASS" } else { "FAIL" }
    );
}
