//! rov-sitl: the simulated ROV as a process. It talks MAVLink to the bridge over UDP or serial,
//! in real time (optionally sped up) or in lockstep with the bridge.
//!
//! Lockstep: the simulator owns time. It runs the physics to the next event; when a state
//! sample is delivered it waits (in wall time, simulated time frozen) for the bridge's command
//! for that sample, so the bridge's compute time costs no simulated time and runs repeat.
//! `--speedup N` caps a lockstep run at N simulated seconds per wall second (as ArduPilot's
//! SITL runs lockstep with its physics waiting on the autopilot and `--speedup` capping the
//! pace, SIM_Aircraft.cpp `sync_frame_time`): a ground station on the wall clock can follow it.
//! Without `--speedup` lockstep runs as fast as the bridge answers.

use anyhow::Context;
use clap::Parser;
use rov_sitl::sim::{LogEvent, Nanos, VehicleSim};
use rovbridge_core::contract;
use rovbridge_core::link::{Link, LinkAddr, OnlyFrom};
use rovbridge_core::params::{
    parse_directed_delay, parse_directed_probability, DelaySpec, Directed, Params,
};
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;
use tokio::time::Instant;

/// Simulated BlueROV-class vehicle for rovbridge.
#[derive(Debug, Parser)]
#[command(name = "rov-sitl", version)]
struct Args {
    /// Parameter file (vehicle, thrusters, [sitl], [link]).
    #[arg(long, default_value = "params/bluerov2.toml")]
    params: PathBuf,
    /// Link to the bridge: udpin:HOST:PORT, udpout:HOST:PORT or serial:PORT:BAUD.
    #[arg(long)]
    link: LinkAddr,
    /// Lockstep with the bridge instead of real time.
    #[arg(long)]
    lockstep: bool,
    /// Real-time speed-up factor (default 1); in lockstep the largest pace (default: none, as
    /// fast as the bridge answers).
    #[arg(long)]
    speedup: Option<f64>,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// In lockstep, how long to wait for the bridge's command for a sample (ms, wall time).
    #[arg(long, default_value_t = 500)]
    lockstep_timeout_ms: u64,
    /// One-way delay profile, both directions unless prefixed with `state=` or `command=`.
    #[arg(long = "link-delay", value_parser = parse_directed_delay)]
    link_delay: Vec<Directed<DelaySpec>>,
    /// Loss probability, both directions unless prefixed with `state=` or `command=`.
    #[arg(long = "link-loss", value_parser = parse_directed_probability)]
    link_loss: Vec<Directed<f64>>,
    /// Seed of the link model.
    #[arg(long = "link-seed")]
    link_seed: Option<u64>,
    /// Write vehicle-side events (commands applied, stale commands, timeouts) as JSON lines.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Write the plant's true state as CSV (t,x,y,z,roll,pitch,yaw,u,v,w,p,q,r), one line each
    /// time a state sample is delivered to the bridge (input of `rovbridge plot`).
    #[arg(long, value_name = "FILE")]
    trajectory: Option<PathBuf>,
    /// What the vehicle speaks: rovbridge's plant-link contract (docs/vehicle-contract.md), or
    /// ArduSub 4.x as a stock BlueROV2 does (MANUAL_CONTROL in, ATTITUDE etc. out).
    #[arg(long, value_enum, default_value_t = VehicleKind::Contract)]
    vehicle: VehicleKind,
    /// ArduSub's SYSID_MYGCS: the only system whose MANUAL_CONTROL it obeys.
    #[arg(long = "ardusub-mygcs", default_value_t = 255)]
    ardusub_mygcs: u8,
    /// ArduSub without a position source (no DVL): no LOCAL_POSITION_NED.
    #[arg(long = "no-dvl")]
    no_dvl: bool,
    /// MAVLink 2 signing key file shared with the bridge (its `--plant-signing-key`): every
    /// frame sent is signed, and commands without a valid signature are refused.
    #[arg(long = "signing-key", value_name = "FILE")]
    signing_key: Option<PathBuf>,
}

/// The vehicle's protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum VehicleKind {
    /// The plant-link contract.
    Contract,
    /// ArduSub 4.x.
    Ardusub,
}

fn main() -> anyhow::Result<()> {
    rovbridge_core::process::init_tracing();
    let args = Args::parse();
    let mut params = Params::load(&args.params)?;
    params
        .link
        .apply_cli(args.link_seed, &args.link_delay, &args.link_loss);
    params
        .validate()
        .context("parameters after command-line overrides")?;
    if args.speedup.is_some_and(|s| !(s > 0.0 && s.is_finite())) {
        anyhow::bail!("--speedup must be > 0");
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(run(args, params))
}

async fn run(args: Args, params: Params) -> anyhow::Result<()> {
    let shutdown = rovbridge_core::process::shutdown_signal();
    let model = params.model()?;
    let ardusub = args.vehicle == VehicleKind::Ardusub;
    let mut sim = if ardusub {
        VehicleSim::with_ardusub(
            &params,
            rov_sitl::ardusub::ArduSubSetup {
                my_gcs: args.ardusub_mygcs,
                dvl: !args.no_dvl,
            },
        )?
    } else {
        VehicleSim::new(&params)?
    };
    let mut link = Link::open(&args.link).await?;
    // Commands only from the bridge: its address (udpout), or the first that speaks (udpin).
    link.only_from(
        link.fixed_peer()
            .map_or(OnlyFrom::FirstHeard, OnlyFrom::Addr),
    );
    if let Some(file) = &args.signing_key {
        // The replay state in memory: the bridge keeps the file beside the key.
        let security = rovbridge_core::link::security::plant_security(file, None)
            .with_context(|| format!("signing key {}", file.display()))?;
        link.secure(std::sync::Arc::new(security));
    }
    println!(
        "rov-sitl ready link={} local={} pid={}",
        args.link,
        link.local,
        std::process::id()
    );
    let mut log = match &args.log {
        Some(p) => Some(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => None,
    };
    let mut traj = match &args.trajectory {
        Some(p) => {
            let mut w = std::io::BufWriter::new(
                std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
            );
            writeln!(w, "{}", rovbridge_core::trajectory::CSV_HEADER)?;
            Some(w)
        }
        None => None,
    };
    let end: Option<Nanos> = args.duration.map(|s| (s * 1e9) as Nanos);
    let wall0 = Instant::now();
    let speedup = args.speedup.unwrap_or(1.0);
    let sim_now_wall =
        |w: Instant| -> Nanos { (w.duration_since(wall0).as_secs_f64() * speedup * 1e9) as Nanos };
    let mut pace = args
        .speedup
        .filter(|_| args.lockstep)
        .map(|s| Pace::new(s, Instant::now()));
    tokio::pin!(shutdown);
    loop {
        if end.is_some_and(|e| sim.now() >= e) {
            break;
        }
        let next = end.map_or(sim.next_event(), |e| sim.next_event().min(e));
        if args.lockstep {
            if let Some(pace) = &mut pace {
                tokio::select! {
                    _ = &mut shutdown => break,
                    _ = pace.wait_for(next) => {}
                }
            }
            for d in sim.advance_to(next) {
                link.tx.send_frame(&d.bytes);
                record(&sim, &d, &mut traj)?;
                if let Some(stamp) = d.sample {
                    let deadline = Instant::now() + Duration::from_millis(args.lockstep_timeout_ms);
                    // Simulated time stands still until the bridge answers this sample.
                    loop {
                        tokio::select! {
                            _ = &mut shutdown => return finish(&mut sim, &mut log),
                            r = tokio::time::timeout_at(deadline, link.rx.recv()) => match r {
                                Err(_) => break,
                                Ok(Err(e)) => {
                                    tracing::warn!(cause = %e, "link error");
                                    break;
                                }
                                Ok(Ok(m)) if ardusub => {
                                    // ArduSub's pilot input carries no stamp: a MANUAL_CONTROL
                                    // is the bridge's answer to the newest sample.
                                    let answered = matches!(m.message, mavlink::dialects::common::MavMessage::MANUAL_CONTROL(_));
                                    sim.on_message(m.header.system_id as u8, m.message);
                                    if answered {
                                        break;
                                    }
                                }
                                Ok(Ok(m)) => {
                                    if let mavlink::dialects::common::MavMessage::HIL_ACTUATOR_CONTROLS(c) = &m.message {
                                        let cmd = contract::parse_command(c, &model);
                                        let answered = cmd.origin == stamp;
                                        sim.on_command(cmd);
                                        if answered {
                                            break;
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
            }
        } else {
            let wake = wall0 + Duration::from_secs_f64(next as f64 * 1e-9 / speedup);
            tokio::select! {
                _ = &mut shutdown => break,
                _ = tokio::time::sleep_until(wake) => {
                    for d in sim.advance_to(next) {
                        link.tx.send_frame(&d.bytes);
                        record(&sim, &d, &mut traj)?;
                    }
                }
                r = link.rx.recv() => match r {
                    Ok(m) if ardusub => {
                        let t = sim_now_wall(Instant::now()).max(sim.now());
                        for d in sim.advance_to(t) {
                            link.tx.send_frame(&d.bytes);
                            record(&sim, &d, &mut traj)?;
                        }
                        sim.on_message(m.header.system_id as u8, m.message);
                    }
                    Ok(m) => {
                        if let mavlink::dialects::common::MavMessage::HIL_ACTUATOR_CONTROLS(c) = &m.message {
                            let t = sim_now_wall(Instant::now()).max(sim.now());
                            for d in sim.advance_to(t) {
                                link.tx.send_frame(&d.bytes);
                                record(&sim, &d, &mut traj)?;
                            }
                            sim.on_command(contract::parse_command(c, &model));
                        }
                    }
                    Err(e) => tracing::warn!(cause = %e, "link error"),
                },
            }
        }
        write_log(&mut sim, &mut log)?;
    }
    if let Some(w) = &mut traj {
        w.flush()?;
    }
    finish(&mut sim, &mut log)
}

/// The cap on a lockstep run's pace: simulated time never runs ahead of `speedup` times the
/// wall clock. A lag behind that pace (the simulator waited for the bridge) is made up while
/// it stays under [`Pace::MAX_LAG`]; a longer one moves the anchor instead, so that the run does
/// not catch up in a burst a ground station on the wall clock could not follow.
struct Pace {
    speedup: f64,
    /// Simulated time (ns) at a wall instant.
    anchor: (Nanos, Instant),
}

impl Pace {
    /// The largest lag (wall time) made up by running faster than the cap.
    const MAX_LAG: Duration = Duration::from_millis(100);

    fn new(speedup: f64, start: Instant) -> Self {
        Self {
            speedup,
            anchor: (0, start),
        }
    }

    /// Sleeps until simulated time `t` (ns) is due; moves the anchor to now if it is overdue by
    /// more than [`Pace::MAX_LAG`].
    async fn wait_for(&mut self, t: Nanos) {
        let (sim, at) = self.anchor;
        let wake = at + Duration::from_secs_f64(t.saturating_sub(sim) as f64 * 1e-9 / self.speedup);
        let now = Instant::now();
        if wake > now {
            tokio::time::sleep_until(wake).await;
        } else if now - wake > Self::MAX_LAG {
            self.anchor = (t, now);
        }
    }
}

/// Appends the plant's state to the trajectory CSV when `d` carries a state sample.
fn record(
    sim: &VehicleSim,
    d: &rov_sitl::sim::Datagram,
    traj: &mut Option<std::io::BufWriter<std::fs::File>>,
) -> anyhow::Result<()> {
    if let (Some(w), Some(_)) = (traj, d.sample) {
        let t = sim.now() as f64 * 1e-9;
        writeln!(
            w,
            "{}",
            rovbridge_core::trajectory::csv_line(t, &sim.plant().sample())
        )?;
    }
    Ok(())
}

fn write_log(
    sim: &mut VehicleSim,
    log: &mut Option<std::io::BufWriter<std::fs::File>>,
) -> anyhow::Result<()> {
    let events: Vec<LogEvent> = sim.drain_log();
    if let Some(w) = log {
        for e in events {
            serde_json::to_writer(&mut *w, &e)?;
            w.write_all(b"\n")?;
        }
    }
    Ok(())
}

fn finish(
    sim: &mut VehicleSim,
    log: &mut Option<std::io::BufWriter<std::fs::File>>,
) -> anyhow::Result<()> {
    write_log(sim, log)?;
    if let Some(w) = log {
        w.flush()?;
    }
    let s = sim.plant().sample();
    // Whoever started us may have stopped reading stdout: a closed pipe is not an error here.
    let _ = writeln!(
        std::io::stdout(),
        "rov-sitl done t={:.3}s eta=[{:.3}, {:.3}, {:.3}, {:.3}, {:.3}, {:.3}]",
        sim.now() as f64 * 1e-9,
        s.eta[0],
        s.eta[1],
        s.eta[2],
        s.eta[3],
        s.eta[4],
        s.eta[5]
    );
    Ok(())
}
