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
//! Run: `cargo bench --bench fuzz_steps` (`ROVBRIDGE_FUZZ_SEED` picks the sequence, default 13;
//! `ROVBRIDGE_FUZZ_FROM` skips to an input of it, e.g. to replay one that was slow). Every input
//! above 1 ms is fed again at the end, to tell the machine's hiccups from the bridge's work: the
//! goal holds when none is above 1 ms again.

use rovbridge_testkit::harness::{default_params, Inputs, Rig};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

/// The goal for every unbroken piece of the bridge's work (issue 13).
const GOAL: Duration = Duration::from_millis(1);
/// How many times an input above the goal is fed again at the end.
const REPLAYS: usize = 5;
/// At most this many inputs above the goal are kept to be fed again.
const MAX_KEPT: usize = 100;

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
    let from = env_u64("ROVBRIDGE_FUZZ_FROM", 0);
    let mut worst = (Duration::ZERO, from);
    // Inputs whose slowest piece was above the goal, kept to be fed again (at most MAX_KEPT).
    let mut over_goal: Vec<(u64, Vec<u8>)> = Vec::new();
    let inputs = Inputs::new(seed).enumerate().skip(from as usize);
    for (i, input) in inputs.take(n as usize) {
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
        if rig.slowest > GOAL && over_goal.len() < MAX_KEPT {
            over_goal.push((i as u64, input));
        }
        slowest.push(rig.slowest.as_nanos() as u64);
        if (i as u64 + 1 - from).is_multiple_of(100_000) {
            eprintln!("  {} inputs, {:.0} s", i + 1, start.elapsed().as_secs_f64());
        }
    }
    slowest.sort_unstable();
    let pct = |p: f64| {
        let rank = ((p * slowest.len() as f64).ceil() as usize).clamp(1, slowest.len());
        slowest[rank - 1] as f64 / 1e3
    };
    let over = slowest
        .iter()
        .filter(|&&ns| ns > GOAL.as_nanos() as u64)
        .count();
    // Each input above the goal fed again, afresh, REPLAYS times; its best time is what the
    // bridge's work costs. A time that does not come back was the machine (a page fault, the
    // thread descheduled inside a system call on a loaded core).
    let replayed: Vec<(u64, Duration)> = over_goal
        .iter()
        .map(|(i, input)| {
            let best = (0..REPLAYS)
                .map(|_| Rig::feed(&params, input).slowest)
                .min()
                .unwrap_or_default();
            (*i, best)
        })
        .collect();
    let repeatable = replayed.iter().filter(|(_, best)| *best > GOAL).count();
    println!(
        "{n} inputs (seed {seed}), {:.1} MB, {handled} messages handled ({admitted} admitted on \
         the ground-station link), {:.0} s: no crash",
        bytes as f64 / 1e6,
        start.elapsed().as_secs_f64()
    );
    println!(
        "slowest piece of work per input (µs): p50 {:.1}, p99 {:.1}, p99.9 {:.1}, p99.99 {:.1}, \
         max {:.1} (input {}); {over} inputs above 1 ms on the first feed",
        pct(0.5),
        pct(0.99),
        pct(0.999),
        pct(0.9999),
        worst.0.as_nanos() as f64 / 1e3,
        worst.1
    );
    for (i, best) in &replayed {
        println!(
            "  input {i} fed again {REPLAYS} times: slowest piece at best {:.1} µs",
            best.as_nanos() as f64 / 1e3
        );
    }
    let unchecked = over - replayed.len();
    println!(
        "{}: {repeatable} inputs above 1 ms when fed again ({over} on the first feed{})",
        if repeatable == 0 && unchecked == 0 {
            "PASS"
        } else {
            "FAIL"
        },
        if unchecked > 0 {
            format!(", {unchecked} of them not fed again")
        } else {
            String::new()
        }
    );
}
