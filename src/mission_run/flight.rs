//! One mission flight on one simulated clock: the real simulated vehicle
//! ([`rov_sitl::sim::VehicleSim`], with its link model), the real bridge ([`Vehicle`]) and the
//! runner's ground station ([`Client`]), joined through real MAVLink frames (encode -> bytes ->
//! decode) in one thread. The bridge's clock, the ground station's and the vehicle's are the
//! same simulated time, so a flight is exactly repeatable given its seed; unpaced it runs as fast
//! as the machine allows, paced it follows the wall clock at a speed-up.
//!
//! The stepping is the bridge's in-process lockstep harness ([`Lockstep`]): everything the
//! vehicle delivers at one instant is handed to the bridge together and answered by one control
//! step, then the bridge ticks (streams, failsafes), as the runner does with the simulated
//! clock; the ground station then answers at the same instant. The flight ends when the mission completes, or at the first failure: a
//! refusal, a failsafe, the tilt or speed envelope broken, a waypoint not reached within its
//! time, or the time limit.

use super::client::{Client, ClientEvent, GCS_COMPONENT, GCS_SYSTEM};
use super::plan::Plan;
use super::report::{round, FailsafeReport, Failure, FailureKind, Report, WaypointReport};
use crate::link::{Encoder, FrameDecoder};
use crate::lockstep::Lockstep;
use crate::params::Params;
use crate::vehicle::geo::{alt_ref, Origin};
use crate::vehicle::{Completion, Request, TargetGate, Vehicle};
use mavlink::dialects::common::MavFrame;
use nalgebra::Vector3;
use rov_sitl::sim::VehicleSim;
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// Solves a certificate for candidate parameters (a PARAM_SET during the flight).
pub type Certifier = dyn Fn(&Params) -> Result<Box<dyn TargetGate>, String> + Sync;

/// The limits and pace of a flight.
#[derive(Debug, Clone)]
pub struct Limits {
    /// The whole mission must complete within this (simulated s).
    pub time_limit: f64,
    /// Each waypoint must be reached within this after it became current (simulated s); `None`:
    /// 60 s plus its hold time plus 10 s per metre of its leg (0.1 m/s on average).
    pub waypoint_timeout: Option<f64>,
    /// Largest tilt from vertical (rad).
    pub max_tilt: f64,
    /// Largest speed (m/s).
    pub max_speed: f64,
    /// Simulated seconds per wall second; `None`: as fast as the machine allows (lockstep).
    pub speedup: Option<f64>,
    /// Write a progress line on a terminal's stderr.
    pub progress: bool,
}

/// What a flight produced.
pub struct Flight {
    /// The report.
    pub report: Report,
    /// The plant's true state at each delivered state sample (`rovbridge plot`'s CSV).
    pub trajectory: String,
    /// Wall time the flight took.
    pub wall: Duration,
}

/// The positions of the plan's waypoints in the local frame of `origin`, with their sequence
/// numbers.
pub fn waypoints(plan: &Plan, origin: &Origin) -> Result<Vec<(u16, Vector3<f64>)>, String> {
    let mut out = Vec::new();
    for (seq, item) in plan.items.iter().enumerate().skip(1) {
        if !item.is_position() {
            continue;
        }
        let p = if item.frame == MavFrame::MAV_FRAME_LOCAL_NED {
            Vector3::new(item.x, item.y, f64::from(item.z))
        } else {
            let r = alt_ref(item.frame)
                .ok_or_else(|| format!("item {seq}: frame {:?} unsupported", item.frame))?;
            origin
                .to_local(item.x, item.y, f64::from(item.z), r)
                .map_err(|e| format!("item {seq}: {e}"))?
        };
        out.push((seq as u16, p));
    }
    Ok(out)
}

struct Waypoint {
    seq: u16,
    at: Vector3<f64>,
    hold: f64,
    reached_at: Option<f64>,
    closest: f64,
    decision: Option<String>,
    current_since: Option<f64>,
    leg: f64,
}

/// Flies `plan` from `origin` (the vehicle starts at the local origin). `sim_params` carry the
/// link model (seed, delays, losses); the bridge runs on `bridge_params` with `gate`.
#[allow(clippy::too_many_arguments)]
pub fn fly(
    mission_name: &str,
    plan: &Plan,
    origin: Origin,
    bridge_params: &Params,
    gate: Box<dyn TargetGate>,
    certifier: &Certifier,
    sim_params: &Params,
    limits: &Limits,
) -> anyhow::Result<Flight> {
    let wall0 = Instant::now();
    let mut ls = Lockstep::new(
        VehicleSim::new(sim_params)?,
        Vehicle::new(bridge_params.clone(), gate)?,
        None,
    )?;
    let mut client = Client::new(plan, [origin.lat, origin.lon, origin.alt]);
    let mut wps: Vec<Waypoint> = {
        let mut prev = Vector3::new(0.0, 0.0, sim_params.sitl.initial_position[2]);
        waypoints(plan, &origin)
            .map_err(anyhow::Error::msg)?
            .into_iter()
            .map(|(seq, at)| {
                let leg = (at - prev).norm();
                prev = at;
                Waypoint {
                    seq,
                    at,
                    hold: f64::from(plan.items[usize::from(seq)].params[0]).max(0.0),
                    reached_at: None,
                    closest: f64::INFINITY,
                    decision: None,
                    current_since: None,
                    leg,
                }
            })
            .collect()
    };
    let mut client_enc = Encoder::new(GCS_SYSTEM, GCS_COMPONENT);
    let mut dec_client = FrameDecoder::default();
    let mut trajectory = format!("{}\n", crate::trajectory::CSV_HEADER);
    let mut failure: Option<Failure> = None;
    let mut failsafes = Vec::new();
    let mut complete = false;
    let (mut max_delay, mut max_tilt, mut max_speed) = (None::<f64>, 0.0f64, 0.0f64);
    let end = Duration::from_secs_f64(limits.time_limit);
    let progress = limits.progress && std::io::stderr().is_terminal();
    let mut progress_at = Instant::now();
    let fail = |failure: &mut Option<Failure>, kind, reason: String, t: f64| {
        if failure.is_none() {
            *failure = Some(Failure {
                kind,
                reason,
                at_s: round(t, 3),
            });
        }
    };
    while failure.is_none() && !complete {
        let next = ls.sim.next_event();
        if let Some(speedup) = limits.speedup {
            let wake = wall0 + Duration::from_secs_f64(next as f64 * 1e-9 / speedup);
            if let Some(wait) = wake.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let mut envelope = Vec::new();
        let now = ls.advance(next, |sim, bridge, _| {
            let t = sim.now() as f64 * 1e-9;
            let s = sim.plant().sample();
            trajectory.push_str(&crate::trajectory::csv_line(t, &s));
            trajectory.push('\n');
            let here = Vector3::new(s.eta[0], s.eta[1], s.eta[2]);
            for w in &mut wps {
                w.closest = w.closest.min((here - w.at).norm());
            }
            let tilt = (s.eta[3].cos() * s.eta[4].cos()).clamp(-1.0, 1.0).acos();
            let speed = Vector3::new(s.nu[0], s.nu[1], s.nu[2]).norm();
            max_tilt = max_tilt.max(tilt);
            max_speed = max_speed.max(speed);
            if let Some(d) = bridge.measured_delay() {
                max_delay = Some(max_delay.map_or(d, |m: f64| m.max(d)));
            }
            if tilt > limits.max_tilt {
                envelope.push(format!(
                    "tilt {:.1} deg > {:.1} deg",
                    tilt.to_degrees(),
                    limits.max_tilt.to_degrees()
                ));
            }
            if speed > limits.max_speed {
                envelope.push(format!(
                    "speed {speed:.2} m/s > {:.2} m/s",
                    limits.max_speed
                ));
            }
        });
        let t = now.as_secs_f64();
        for r in envelope {
            fail(&mut failure, FailureKind::Envelope, r, t);
        }
        client.tick(now);
        // Bridge and ground station answer each other at this instant until both are quiet.
        for _ in 0..64 {
            let mut quiet = true;
            ls.flush();
            for m in ls.take_gcs() {
                quiet = false;
                client.handle(now, &m);
            }
            for req in ls.bridge.take_requests() {
                quiet = false;
                ls.bridge.complete(complete_request(req, certifier));
            }
            ls.bridge.take_effects();
            for m in client.drain() {
                quiet = false;
                ls.from_gcs(&mut client_enc, &mut dec_client, &m);
            }
            if quiet {
                break;
            }
        }
        for e in client.take_events() {
            match e {
                ClientEvent::Started => {}
                ClientEvent::Current(seq) => {
                    if let Some(w) = wps.iter_mut().find(|w| w.seq == seq) {
                        w.current_since.get_or_insert(t);
                    }
                }
                ClientEvent::Reached(seq) => {
                    if let Some(w) = wps.iter_mut().find(|w| w.seq == seq) {
                        w.reached_at.get_or_insert(round(t, 3));
                    }
                }
                ClientEvent::Accepted(seq, d) => {
                    if let Some(w) = wps.iter_mut().find(|w| w.seq == seq) {
                        w.decision = Some(d);
                    }
                }
                ClientEvent::Complete => complete = true,
                ClientEvent::Refused(seq, why) => {
                    let w = seq.and_then(|s| wps.iter_mut().find(|w| w.seq == s));
                    let reason = match w {
                        Some(w) => {
                            w.decision = Some(why.clone());
                            format!("item {}: {why}", w.seq)
                        }
                        None => why,
                    };
                    fail(&mut failure, FailureKind::Refused, reason, t);
                }
                ClientEvent::Failsafe(text) => {
                    failsafes.push(FailsafeReport {
                        at_s: round(t, 3),
                        text: text.clone(),
                    });
                    fail(&mut failure, FailureKind::Failsafe, text, t);
                }
                ClientEvent::NoAnswer(why) => fail(&mut failure, FailureKind::Timeout, why, t),
            }
        }
        for w in &wps {
            let (Some(since), None) = (w.current_since, w.reached_at) else {
                continue;
            };
            let within = limits
                .waypoint_timeout
                .unwrap_or(60.0 + w.hold + 10.0 * w.leg);
            if t - since > within {
                let r = format!(
                    "waypoint {} not reached within {within:.0} s (closest approach {:.2} m)",
                    w.seq, w.closest
                );
                fail(&mut failure, FailureKind::Timeout, r, t);
            }
        }
        if now >= end && !complete {
            let r = format!("time limit {:.0} s reached", limits.time_limit);
            fail(&mut failure, FailureKind::Timeout, r, t);
        }
        if progress && progress_at.elapsed() > Duration::from_secs(1) {
            progress_at = Instant::now();
            let reached = wps.iter().filter(|w| w.reached_at.is_some()).count();
            let rate = t / wall0.elapsed().as_secs_f64();
            eprint!(
                "\r{t:8.1} s simulated, {reached}/{} waypoints, {rate:.0}x real time ",
                wps.len()
            );
        }
    }
    if progress {
        eprintln!();
    }
    if complete && failure.is_none() {
        if let Some(w) = wps.iter().find(|w| w.reached_at.is_none()) {
            let r = format!("mission complete but waypoint {} never reached", w.seq);
            let t = ls.sim.now() as f64 * 1e-9;
            fail(&mut failure, FailureKind::Timeout, r, t);
        }
    }
    let report = Report {
        mission: mission_name.to_string(),
        seed: sim_params.link.seed,
        passed: failure.is_none(),
        exit_code: failure.as_ref().map_or(0, |f| f.kind.exit_code()),
        failure,
        sim_time_s: round(ls.sim.now() as f64 * 1e-9, 3),
        start: [round(origin.lat, 7), round(origin.lon, 7)],
        waypoints: wps
            .iter()
            .map(|w| WaypointReport {
                seq: w.seq,
                command: format!("{:?}", plan.items[usize::from(w.seq)].command),
                local_ned: [round(w.at[0], 3), round(w.at[1], 3), round(w.at[2], 3)],
                reached: w.reached_at.is_some(),
                reached_at_s: w.reached_at,
                closest_approach_m: round(w.closest, 3),
                decision: w.decision.clone(),
            })
            .collect(),
        max_delay_ms: max_delay.map(|d| round(d * 1e3, 3)),
        max_tilt_deg: round(max_tilt.to_degrees(), 3),
        max_speed_mps: round(max_speed, 4),
        failsafes,
        plant: None,
    };
    Ok(Flight {
        report,
        trajectory,
        wall: wall0.elapsed(),
    })
}

/// A request of the bridge, carried out at once (the simulated clock waits for it, as lockstep
/// waits for the bridge): a certificate is solved; the params file is not written by a mission
/// run, which says so.
fn complete_request(req: Request, certifier: &Certifier) -> Completion {
    match req {
        Request::Certify { id, params } => Completion::Certified {
            id,
            result: certifier(&params),
        },
        Request::Save { id, .. } => Completion::Saved {
            id,
            result: Err("a mission run does not write the params file".into()),
        },
    }
}
