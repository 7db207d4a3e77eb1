//! Closed-loop figures, printed as a table (a bench binary, not criterion):
//! 1. the lockstep real-time factor of rov-sitl + rovbridge as processes over loopback UDP for
//!    a 60 s flight;
//! 2. the settling time (in-process lockstep) for the paper's delay band, d in [27, 55] ms,
//!    against a 0 ms link.
//!
//! Run: `cargo build --release --workspace && cargo bench --bench closed_loop`.

use rovbridge_testkit::lockstep;

use rovbridge::control::Target;
use rovbridge::params::{DelaySpec, Params};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Instant;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Needed by the lockstep module.
pub fn default_params() -> PathBuf {
    root().join("params/bluerov2.toml")
}

/// A workspace binary of the profile this bench was built with (target/<profile>/NAME).
fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("bench executable path");
    // target/<profile>/deps/closed_loop-HASH -> target/<profile>/NAME
    exe.parent()
        .and_then(|deps| deps.parent())
        .map(|profile| profile.join(name))
        .unwrap_or_else(|| PathBuf::from(name))
}

fn rtf_60s() -> Option<(f64, PathBuf)> {
    let bridge = bin("rovbridge");
    let sitl = bin("rov-sitl");
    if !bridge.exists() || !sitl.exists() {
        eprintln!("binaries missing: run cargo build --workspace --release first");
        return None;
    }
    let mut b = Command::new(&bridge)
        .args([
            "run",
            "--gcs",
            "udpout:127.0.0.1:9",
            "--plant",
            "udpin:127.0.0.1:0",
        ])
        .arg("--params")
        .arg(default_params())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .ok()?;
    let mut out = std::io::BufReader::new(b.stdout.take()?);
    let mut line = String::new();
    use std::io::BufRead;
    while !line.contains(" ready ") {
        line.clear();
        if out.read_line(&mut line).ok()? == 0 {
            return None;
        }
    }
    let plant = line
        .split_whitespace()
        .find_map(|w| w.strip_prefix("plant="))?
        .to_string();
    let start = Instant::now();
    let status = Command::new(&sitl)
        .args(["--lockstep", "--duration", "60", "--link"])
        .arg(format!("udpout:{plant}"))
        .arg("--params")
        .arg(default_params())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .ok()?;
    let wall = start.elapsed().as_secs_f64();
    let _ = b.kill();
    status.success().then_some((60.0 / wall, bridge))
}

/// Seconds until the vehicle stays within 5 cm of the target (from rest, 2 m / 1 m / 0.5 m).
fn settling(delay: &str) -> f64 {
    let mut p = Params::load(default_params()).unwrap();
    p.link.delay = delay.parse::<DelaySpec>().unwrap();
    let mut l = lockstep::Loop::new(&p);
    l.arm_guided();
    let goal = [2.0, 1.0, 0.5];
    let t0 = l.now();
    l.bridge
        .propose_target(
            Target {
                position: nalgebra::Vector3::from(goal),
                yaw: 0.5,
            },
            "bench",
        )
        .unwrap();
    let mut last_outside = t0;
    let end = t0 + 60.0;
    while l.now() < end {
        let t = l.now() + 0.02;
        l.run_until(t, |_| false);
        if l.distance(goal) > 0.05 {
            last_outside = l.now();
        }
    }
    last_outside - t0
}

fn main() {
    // `cargo bench` passes --bench; nothing else to parse.
    println!("| figure | value |");
    println!("|---|---|");
    match rtf_60s() {
        Some((rtf, bin)) => println!(
            "| lockstep real-time factor, 60 s flight, processes over UDP ({}) | {rtf:.1}x |",
            bin.parent().unwrap().file_name().unwrap().to_string_lossy()
        ),
        None => println!("| lockstep real-time factor | (binaries missing) |"),
    }
    // One-way delays: the paper's round-trip band [27, 55] ms is 13.5..27.5 ms each way.
    let cases = [
        ("0 ms link", "const:0"),
        (
            "paper band, random walk 27-55 ms round trip",
            "walk:13.5..27.5:0.001",
        ),
        ("paper band, sinusoid 27-55 ms round trip", "sine:20.5:7:20"),
        ("constant 55 ms round trip (d2)", "const:27.5"),
    ];
    for (name, spec) in cases {
        println!(
            "| settling time to 5 cm, {name} | {:.2} s |",
            settling(spec)
        );
    }
}
