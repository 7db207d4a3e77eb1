//! The control side: the [`Vehicle`], the plant link and the clock tick, on a thread of their
//! own with a runtime of their own ([`spawn`]), so that no ground-station traffic, garbage or
//! valid, is ever read, decoded, checked or answered on it.
//!
//! The ground-station side ([`super::gcs`]) hands over only admitted messages, each with the
//! station that sent it ([`Asked`]), through a bounded queue ([`FromGcs`]), and takes what the
//! vehicle says through two bounded queues ([`ToGcs`]): telemetry, for every station (what the
//! clock tick, the control steps and the completions produce: heartbeat, streams, status
//! texts) and answers, for the station that asked only (what its message produced; see
//! [`Audience`] for what of that every station hears). A
//! full queue drops and counts instead of waiting, so the control loop never waits on the
//! ground-station side, and a flood of requests can only crowd out its own answers, never the
//! heartbeat. The loop serves, in this order: the plant link (every sample already queued, then
//! one control step), the tick, completions, one ground-station message.

use super::step_log::StepLog;
use super::{stop_if_fatal, QueueCounters, REPLAY_SAVE_EVERY, TICK};
use crate::clock::BridgeClock;
use crate::link::security::Notice;
use crate::link::{Encoder, Inbound, Link, LinkError, LinkRx};
use crate::plant_protocol::{apply_events, hand_to_vehicle, PlantProtocol};
use crate::vehicle::{Completion, Dest, Effect, Request, Vehicle, PLANT_COMPONENT_ID, SYSTEM_ID};
use mavlink::dialects::common::{MavMessage, PARAM_SET_DATA};
use mavlink::{Message as _, MessageData as _};
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};
use tokio::sync::{mpsc, oneshot, watch};
use tokio::time::{Instant, MissedTickBehavior};

/// The station a message came from: its link (index) and its peer there ([`Sender::addr`]:
/// `None` on a serial link).
///
/// [`Sender::addr`]: crate::link::Sender::addr
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Asker {
    pub link: usize,
    pub addr: Option<std::net::SocketAddr>,
}

/// An admitted ground-station message and who sent it.
pub(super) struct Asked {
    pub inbound: Inbound,
    pub from: Asker,
}

/// An answer and the station it goes to.
pub(super) struct Answer {
    pub message: MavMessage,
    pub to: Asker,
}

/// Who hears what the vehicle says while handling a ground-station message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Audience {
    /// The station that asked only, as ArduPilot answers on the channel a request came in on
    /// (GCS_MAVLINK's handlers send on their own `chan`): the answers to a flood go to the
    /// flood.
    Asker,
    /// Every station on every link: a status text (ArduPilot's STATUSTEXT goes to every
    /// channel) and the PARAM_VALUE a PARAM_SET brings (AP_Param's notify goes through
    /// `GCS::send_parameter_value`, to all active channels), so that every station sees a
    /// parameter change.
    Everyone,
}

/// Who hears `said`, said while handling a message with id `request`.
fn audience(request: u32, said: &MavMessage) -> Audience {
    match said {
        MavMessage::STATUSTEXT(_) => Audience::Everyone,
        MavMessage::PARAM_VALUE(_) if request == PARAM_SET_DATA::ID => Audience::Everyone,
        _ => Audience::Asker,
    }
}

/// What the ground-station side hands the control side.
pub(super) struct FromGcs {
    /// Admitted ground-station messages.
    pub messages: mpsc::Receiver<Asked>,
    /// What the ground-station link's security layer has to say (key changes, refusals).
    pub notices: mpsc::UnboundedReceiver<Notice>,
}

/// Where the control side's ground-station messages go.
pub(super) struct ToGcs {
    /// Heartbeat, streams, status texts: what the ground station must keep hearing.
    pub telemetry: mpsc::Sender<MavMessage>,
    /// Answers to ground-station messages, each for the station that asked.
    pub answers: mpsc::Sender<Answer>,
}

/// What the control side needs besides its links.
pub(super) struct ControlServices {
    pub certifier: super::Certifier,
    pub params_file: Option<PathBuf>,
    pub step_log: Option<PathBuf>,
    pub allow_list: watch::Sender<Option<BTreeSet<u8>>>,
    pub armed: watch::Sender<bool>,
    pub counters: Arc<QueueCounters>,
    /// The translator for a vehicle that does not speak the contract (ArduSub).
    pub plant_protocol: Option<Box<dyn PlantProtocol>>,
    /// Which clock the vehicle is on.
    pub sim_clock: crate::clock::ClockSource,
}

/// Everything the control thread owns.
pub(super) struct ControlSide {
    pub vehicle: Vehicle,
    pub plant: Link,
    pub services: ControlServices,
    pub from_gcs: FromGcs,
    pub to_gcs: ToGcs,
    /// Set when the run ends.
    pub stop: watch::Receiver<bool>,
}

/// Starts the control side on a thread of its own (`rovbridge-control`) with a single-threaded
/// runtime whose reactor serves only the plant socket and the tick; the result says how it
/// ended (a plant link that failed for good, or the stop).
pub(super) fn spawn(
    side: ControlSide,
) -> std::io::Result<oneshot::Receiver<Result<(), LinkError>>> {
    let (done_tx, done_rx) = oneshot::channel();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    std::thread::Builder::new()
        .name("rovbridge-control".into())
        .spawn(move || {
            let result = rt.block_on(run(side));
            let _ = done_tx.send(result);
        })?;
    Ok(done_rx)
}

/// The messages an outbox flush sends to the ground station go to this queue.
#[derive(Clone, Copy)]
enum Kind {
    Telemetry,
    /// Said while handling a message from this station (with this message id).
    Answer(Asker, u32),
}

async fn run(side: ControlSide) -> Result<(), LinkError> {
    let ControlSide {
        mut vehicle,
        mut plant,
        mut services,
        mut from_gcs,
        to_gcs,
        mut stop,
    } = side;
    // The plant socket's readiness wakes this thread, not the ground-station side's runtime.
    plant.rx.move_to_current_runtime()?;
    let mut clock = BridgeClock::start(services.sim_clock);
    let mut protocol = services.plant_protocol.take();
    if let Ok(unix) = SystemTime::now().duration_since(UNIX_EPOCH) {
        vehicle.set_unix_epoch(unix);
    }
    let (plant_sys, plant_comp) = protocol
        .as_ref()
        .map_or((SYSTEM_ID, PLANT_COMPONENT_ID), |p| p.ids());
    let mut enc_plant = Encoder::new(plant_sys, plant_comp);
    let mut tick = tokio::time::interval(TICK);
    tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let (done_tx, mut done_rx) = mpsc::unbounded_channel::<Completion>();
    let mut steps = services.step_log.as_ref().map(|_| {
        plant.rx.stamp_arrivals();
        StepLog::default()
    });
    let mut gcs_open = true;
    // A signed plant link's replay state, written back like the ground-station link's.
    let plant_security = plant.security().cloned();
    let mut replay_saved = Instant::now();
    let result = loop {
        // When the plant message handled in this iteration arrived (kernel) and was received.
        let mut from_plant = None;
        let kind = tokio::select! {
            biased;
            _ = stop.wait_for(|s| *s) => break Ok(()),
            m = plant.rx.recv() => match m {
                Ok(m) => {
                    if steps.is_some() {
                        from_plant = Some((plant.rx.arrival(), SystemTime::now()));
                    }
                    clock.observe_plant(&m.message);
                    hand_to_vehicle(&mut vehicle, &mut protocol, clock.now(), &m.header, &m.message);
                    // Everything already queued first: one command, from the newest sample.
                    if let Err(e) =
                        hand_over_queued(&mut vehicle, &mut protocol, &mut plant.rx, &mut clock).await
                    {
                        break Err(e);
                    }
                    vehicle.step(clock.now());
                    if clock.is_simulated() {
                        // Streams and timers on the simulated clock, sample by sample.
                        vehicle.tick(clock.now());
                    }
                    Kind::Telemetry
                }
                Err(e) => match stop_if_fatal(e) {
                    Ok(()) => Kind::Telemetry,
                    Err(e) => break Err(e),
                },
            },
            _ = tick.tick() => {
                while let Ok(notice) = from_gcs.notices.try_recv() {
                    vehicle.say(notice.severity, &notice.text);
                }
                vehicle.tick(clock.now());
                if let Some(p) = protocol.as_mut() {
                    for m in p.tick(clock.now()) {
                        plant.tx.send_frame(&enc_plant.encode(&m));
                    }
                    apply_events(&mut vehicle, p.as_mut());
                }
                if let Some(sec) = plant_security.as_ref().filter(|_| replay_saved.elapsed() >= REPLAY_SAVE_EVERY) {
                    replay_saved = Instant::now();
                    let sec = sec.clone();
                    tokio::task::spawn_blocking(move || super::gcs::save_replay_state(&sec));
                }
                Kind::Telemetry
            }
            Some(done) = done_rx.recv() => {
                vehicle.complete(done);
                Kind::Telemetry
            }
            m = from_gcs.messages.recv(), if gcs_open => match m {
                Some(Asked { inbound: m, from }) => {
                    vehicle.handle_gcs(clock.now(), &m.header, &m.message);
                    Kind::Answer(from, m.message.message_id())
                }
                // The ground-station side ended: the run is ending.
                None => {
                    gcs_open = false;
                    Kind::Telemetry
                }
            },
        };
        for (dest, msg) in vehicle.drain() {
            match dest {
                Dest::Gcs => {
                    let sent = match kind {
                        Kind::Answer(to, request) if audience(request, &msg) == Audience::Asker => {
                            to_gcs
                                .answers
                                .try_send(Answer { message: msg, to })
                                .map_err(|_| &services.counters.answers_dropped)
                        }
                        _ => to_gcs
                            .telemetry
                            .try_send(msg)
                            .map_err(|_| &services.counters.telemetry_dropped),
                    };
                    if let Err(dropped) = sent {
                        dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Dest::Plant => {
                    match protocol.as_mut() {
                        None => {
                            plant.tx.send_frame(&enc_plant.encode(&msg));
                        }
                        Some(p) => {
                            for m in p.on_bridge(clock.now(), &msg) {
                                plant.tx.send_frame(&enc_plant.encode(&m));
                            }
                        }
                    }
                    if let (
                        Some(log),
                        Some((arrived, received)),
                        MavMessage::HIL_ACTUATOR_CONTROLS(_),
                    ) = (&mut steps, from_plant, &msg)
                    {
                        log.record(arrived, received, SystemTime::now());
                    }
                }
            }
        }
        for req in vehicle.take_requests() {
            spawn_request(req, &services, done_tx.clone());
        }
        for effect in vehicle.take_effects() {
            match effect {
                Effect::AllowList(ids) => {
                    services.allow_list.send_replace(ids);
                }
                Effect::Armed(armed) => {
                    services.armed.send_replace(armed);
                }
            }
        }
    };
    if let Some(sec) = &plant_security {
        super::gcs::save_replay_state(sec);
    }
    if let (Some(steps), Some(path)) = (steps, &services.step_log) {
        if let Err(e) = steps.write(path) {
            tracing::warn!(cause = %e, path = %path.display(), "step log not written");
        }
    }
    result
}

/// Runs one request on the blocking pool; its completion goes to `done`.
fn spawn_request(
    req: Request,
    services: &ControlServices,
    done: mpsc::UnboundedSender<Completion>,
) {
    match req {
        Request::Certify { id, params } => {
            let certifier = services.certifier.clone();
            tokio::task::spawn_blocking(move || {
                let result = certifier(&params);
                let _ = done.send(Completion::Certified { id, result });
            });
        }
        Request::Save { id, params } => {
            let file = services.params_file.clone();
            tokio::task::spawn_blocking(move || {
                let result = match file {
                    Some(f) => super::save(&f, &params),
                    None => Err("no parameter file to save into".into()),
                };
                let _ = done.send(Completion::Saved { id, result });
            });
        }
    }
}

/// Most plant messages handed over before one control step (a flooding vehicle must not hold
/// up the tick for ever).
const MAX_QUEUED: usize = 1024;

/// Hands `vehicle` every plant message already received, without waiting for more, so that
/// its next control step answers only the newest sample. A receive that is not ready may only
/// mean that the link's or tokio's fairness budget is spent: after one yield to the runtime
/// (which renews both) a second one that is not ready means the queue is empty.
async fn hand_over_queued(
    vehicle: &mut Vehicle,
    protocol: &mut Option<Box<dyn PlantProtocol>>,
    rx: &mut LinkRx,
    clock: &mut BridgeClock,
) -> Result<(), LinkError> {
    let mut yielded = false;
    for _ in 0..MAX_QUEUED {
        tokio::select! {
            biased;
            m = rx.recv() => {
                yielded = false;
                match m {
                    Ok(m) => {
                        clock.observe_plant(&m.message);
                        hand_to_vehicle(vehicle, protocol, clock.now(), &m.header, &m.message)
                    }
                    Err(e) => stop_if_fatal(e)?,
                }
            }
            () = std::future::ready(()) => {
                if yielded {
                    return Ok(());
                }
                yielded = true;
                tokio::task::yield_now().await;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{
        COMMAND_ACK_DATA, PARAM_REQUEST_READ_DATA, PARAM_VALUE_DATA, STATUSTEXT_DATA,
    };

    #[test]
    fn answers_go_to_the_asker_and_texts_and_set_parameters_to_everyone() {
        let value = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA::default());
        let read = PARAM_REQUEST_READ_DATA::ID;
        assert_eq!(audience(read, &value), Audience::Asker);
        assert_eq!(audience(PARAM_SET_DATA::ID, &value), Audience::Everyone);
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA::default());
        assert_eq!(audience(PARAM_SET_DATA::ID, &ack), Audience::Asker);
        let text = MavMessage::STATUSTEXT(STATUSTEXT_DATA::default());
        assert_eq!(audience(read, &text), Audience::Everyone);
    }
}
