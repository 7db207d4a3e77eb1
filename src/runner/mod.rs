//! I/O: runs a [`Vehicle`] on its two links until shutdown, in two parts that share no task,
//! thread or socket, so that nothing on the ground-station link delays a control step:
//!
//! - the **control side** ([`control`]): the vehicle, the plant link and the clock tick, on a
//!   thread of its own with a runtime of its own. A state sample is handed to the vehicle at
//!   once, after every plant message already queued, and answered by one control step
//!   ([`Vehicle::step`]) from the newest sample, sent in the same wake-up;
//! - the **ground-station side** ([`gcs`]): the ground-station links ([`GcsEndpoint`], any
//!   number, routed between as ArduPilot does) on the caller's runtime. It
//!   reads, decodes and admits (security layer) every datagram, passes only admitted messages
//!   for the vehicle on through a bounded queue ([`GCS_INBOUND_QUEUE`]), and encodes, signs and sends what the
//!   vehicle says, telemetry before answers, each in a bounded queue of its own
//!   ([`TELEMETRY_QUEUE`], [`ANSWER_QUEUE`]); an answer goes to the station that asked only
//!   (its link and peer), telemetry and status texts to every peer of every link. Each sender
//!   hands the control side at most [`limiter::PER_SENDER`] messages and one list of each
//!   kind a second (the unproven senders of a link share one such share). Full queues and
//!   senders over their share drop and count ([`QueueCounters`]) instead of waiting.
//!
//! What the vehicle asks for that takes longer than a control cycle ([`Request`](crate::vehicle::Request): solving a
//! certificate, writing the parameter file) runs on the blocking pool; its outcome comes back
//! through a channel as a [`Completion`](crate::vehicle::Completion), so the control loop never waits on it. The vehicle's
//! [`Effect`](crate::vehicle::Effect)s are carried out on the control side: the ground-station allow-list and the
//! armed state are published to the links' security layers ([`Services::allow_list`],
//! [`Services::armed`]). What the ground-station link's security layer has to tell (key
//! changes, SETUP_SIGNING refusals) is said by the vehicle as STATUSTEXT, and its replay state
//! is written back every [`REPLAY_SAVE_EVERY`] (off both loops) and at shutdown. The
//! ground-station link can be recorded to a tlog ([`Services::tlog`]).

mod control;
mod gcs;
pub mod limiter;
mod step_log;

pub use gcs::GcsEndpoint;
pub use step_log::StepLog;

use crate::certificate::certify;
use crate::link::security::ArmedState;
use crate::link::tlog::Tlog;
use crate::link::{AllowList, Link, LinkError};
use crate::params::Params;
use crate::plant_protocol::PlantProtocol;
use crate::registry;
use crate::vehicle::{cache_dir, CertificateGate, TargetGate, Vehicle};
use std::collections::BTreeSet;
use std::future::Future;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{mpsc, watch};

/// Period of the vehicle's clock tick (streams, failsafes).
const TICK: Duration = Duration::from_millis(10);

/// How often a lost ground-station link is opened again ([`Services::gcs_reopen`]).
pub const REOPEN_EVERY: Duration = Duration::from_secs(1);

/// How often the signing replay state is written back while it changes.
pub const REPLAY_SAVE_EVERY: Duration = Duration::from_secs(5);

/// Solves a certificate for candidate parameters (blocking: seconds of SDP solving).
pub type Certifier = Arc<dyn Fn(&Params) -> Result<Box<dyn TargetGate>, String> + Send + Sync>;

/// What the runner offers the vehicle besides its links.
pub struct Services {
    /// Certifies the candidate of a PARAM_SET.
    pub certifier: Certifier,
    /// The parameter file that MAV_CMD_PREFLIGHT_STORAGE writes back into.
    pub params_file: Option<PathBuf>,
    /// Records the ground-station link.
    pub tlog: Option<Tlog>,
    /// Writes each control step's latency here at shutdown ([`StepLog`]).
    pub step_log: Option<PathBuf>,
    /// The ground-station allow-list in force, for the links' security layers
    /// ([`Services::allow_list_of`]); the runner publishes every [`Effect::AllowList`] here.
    pub allow_list: watch::Sender<Option<BTreeSet<u8>>>,
    /// Whether the vehicle is armed, for the links' security layers
    /// ([`SecurityConfig::armed`]); the runner publishes every [`Effect::Armed`] here.
    ///
    /// [`SecurityConfig::armed`]: crate::link::SecurityConfig::armed
    pub armed: watch::Sender<bool>,
    /// Where to reopen the ground-station link when it is lost for good (a serial device
    /// unplugged): the run goes on without it, the GCS failsafe runs, and the device is opened
    /// again every [`REOPEN_EVERY`] until it is back. `None`: such a loss ends the run. For
    /// [`run_with`]'s one link; [`run_endpoints`] takes it per link ([`GcsEndpoint::reopen`]).
    pub gcs_reopen: Option<crate::link::LinkAddr>,
    /// The translator for a vehicle that does not speak the plant-link contract (ArduSub);
    /// `None`: the contract.
    pub plant_protocol: Option<Box<dyn PlantProtocol>>,
    /// The vehicle's clock: the monotonic wall clock (`rovbridge run`), or the simulator's, in
    /// real time or sped up, or in lockstep (`rovbridge sim`; [`BridgeClock`]).
    ///
    /// [`BridgeClock`]: crate::clock::BridgeClock
    pub sim_clock: crate::clock::ClockSource,
}

impl Default for Services {
    /// Certifies without a cache, saves nowhere, logs nothing.
    fn default() -> Self {
        Self {
            certifier: Arc::new(|p: &Params| {
                let cert = certify(p, p.certificate.formulation)
                    .map_err(|e| format!("no certificate: {e}"))?;
                if cert.certified {
                    Ok(Box::new(CertificateGate::new(cert)) as Box<dyn TargetGate>)
                } else {
                    Err(format!("no certificate ({})", cert.formulation))
                }
            }),
            params_file: None,
            tlog: None,
            step_log: None,
            allow_list: watch::Sender::new(None),
            armed: watch::Sender::new(false),
            gcs_reopen: None,
            plant_protocol: None,
            sim_clock: crate::clock::ClockSource::Wall,
        }
    }
}

impl Services {
    /// Certificates cached beside `path`, saves into `path`.
    pub fn for_params_file(path: &Path) -> Self {
        let dir = cache_dir(path);
        Self {
            certifier: Arc::new(move |p: &Params| {
                CertificateGate::solve(p, &dir).map(|g| Box::new(g) as Box<dyn TargetGate>)
            }),
            params_file: Some(path.to_path_buf()),
            ..Self::default()
        }
    }

    /// Publishes `vehicle`'s allow-list in force and returns it for a link's
    /// [`SecurityConfig::allowed_gcs`]; it follows the vehicle's changes while the runner runs.
    ///
    /// [`SecurityConfig::allowed_gcs`]: crate::link::SecurityConfig::allowed_gcs
    pub fn allow_list_of(&self, vehicle: &Vehicle) -> AllowList {
        self.allow_list.send_replace(vehicle.allowed_gcs().cloned());
        self.allow_list.subscribe()
    }

    /// Publishes whether `vehicle` is armed and returns it for a link's
    /// [`SecurityConfig::armed`]; it follows the vehicle while the runner runs.
    ///
    /// [`SecurityConfig::armed`]: crate::link::SecurityConfig::armed
    pub fn armed_of(&self, vehicle: &Vehicle) -> ArmedState {
        self.armed.send_replace(vehicle.is_armed());
        self.armed.subscribe()
    }
}

/// Runs until `shutdown` completes or a link fails for good, with [`Services::default`].
pub async fn run(
    vehicle: Vehicle,
    gcs: Link,
    plant: Link,
    shutdown: impl Future<Output = ()>,
) -> Result<(), LinkError> {
    run_with(vehicle, gcs, plant, Services::default(), shutdown).await
}

/// Runs until `shutdown` completes or a link fails for good (a serial device that vanished,
/// unless [`Services::gcs_reopen`] says where to open the ground-station link again; the plant
/// link failing).
///
/// The control side (vehicle, plant link, tick) runs on a thread of its own; the
/// ground-station side on the caller's runtime (see the module docs).
pub async fn run_with(
    vehicle: Vehicle,
    gcs: Link,
    plant: Link,
    mut services: Services,
    shutdown: impl Future<Output = ()>,
) -> Result<(), LinkError> {
    let gcs = GcsEndpoint {
        link: gcs,
        reopen: services.gcs_reopen.take(),
    };
    run_endpoints(vehicle, vec![gcs], plant, services, shutdown).await
}

/// Runs as [`run_with`] on several ground-station links, each reopened when lost as its
/// [`GcsEndpoint::reopen`] says ([`Services::gcs_reopen`] is not used).
pub async fn run_endpoints(
    vehicle: Vehicle,
    gcs: Vec<GcsEndpoint>,
    plant: Link,
    services: Services,
    shutdown: impl Future<Output = ()>,
) -> Result<(), LinkError> {
    if gcs.is_empty() {
        return Err(LinkError::BadAddress("no ground-station link".into()));
    }
    let Services {
        certifier,
        params_file,
        tlog,
        step_log,
        allow_list,
        armed,
        gcs_reopen: _,
        plant_protocol,
        sim_clock,
    } = services;
    allow_list.send_replace(vehicle.allowed_gcs().cloned());
    armed.send_replace(vehicle.is_armed());
    let security = gcs[0].link.security().cloned();
    let counters = Arc::new(QueueCounters::default());
    let (to_control, messages) = mpsc::channel(GCS_INBOUND_QUEUE);
    let (notices_tx, notices) = mpsc::unbounded_channel();
    let (telemetry_tx, telemetry_rx) = mpsc::channel(TELEMETRY_QUEUE);
    let (answers_tx, answers_rx) = mpsc::channel(ANSWER_QUEUE);
    let (stop_tx, stop) = watch::channel(false);
    let mut control = control::spawn(control::ControlSide {
        vehicle,
        plant,
        services: control::ControlServices {
            certifier,
            params_file,
            step_log,
            allow_list,
            armed,
            counters: counters.clone(),
            plant_protocol,
            sim_clock,
        },
        from_gcs: control::FromGcs { messages, notices },
        to_gcs: control::ToGcs {
            telemetry: telemetry_tx,
            answers: answers_tx,
        },
        stop,
    })
    .map_err(|source| LinkError::Io {
        addr: "control thread".into(),
        source,
    })?;
    let gcs_side = gcs::GcsSide {
        endpoints: gcs,
        queues: gcs::Queues {
            to_control,
            notices: notices_tx,
            telemetry: telemetry_rx,
            answers: answers_rx,
            counters: counters.clone(),
        },
        tlog: tlog.as_ref(),
        security: security.clone(),
    };
    let lost = || LinkError::Closed("control thread".into());
    let mut control_result = None;
    let result = tokio::select! {
        _ = shutdown => Ok(()),
        r = gcs_side.run() => r,
        r = &mut control => {
            let r = r.unwrap_or_else(|_| Err(lost()));
            control_result = Some(Ok(()));
            r
        }
    };
    let _ = stop_tx.send(true);
    // The control side writes its step log on the way out: wait for it (unless it ended first).
    let control_result = match control_result {
        Some(r) => r,
        None => control.await.unwrap_or_else(|_| Err(lost())),
    };
    if let Some(sec) = &security {
        gcs::save_replay_state(sec);
    }
    if let Some(log) = tlog {
        if let Err(e) = log.close() {
            tracing::warn!(cause = %e, "tlog not written completely");
        }
    }
    counters.log();
    result.and(control_result)
}

/// Ground-station messages waiting for the control side: beyond, they are dropped and counted
/// ([`QueueCounters::inbound_dropped`]). A station sends a few tens a second; a full queue
/// means a flood the control side does not keep up with.
pub const GCS_INBOUND_QUEUE: usize = 1024;
/// Telemetry messages (heartbeat, streams, status texts) waiting to be sent.
pub const TELEMETRY_QUEUE: usize = 1024;
/// Answers waiting to be sent: a flood of requests fills this one, not the telemetry's.
pub const ANSWER_QUEUE: usize = 256;

/// What the queues between the two sides dropped because they were full.
#[derive(Debug, Default)]
pub struct QueueCounters {
    /// Admitted ground-station messages not handed to the control side: queue full.
    pub inbound_dropped: AtomicU64,
    /// ... sender over its message rate ([`limiter::PER_SENDER`]).
    pub inbound_rate_limited: AtomicU64,
    /// ... a list request repeated within [`limiter::LIST_EVERY`] by the same sender (or by
    /// the unproven senders of the link).
    pub lists_refused: AtomicU64,
    /// Telemetry messages not sent.
    pub telemetry_dropped: AtomicU64,
    /// Answers not sent.
    pub answers_dropped: AtomicU64,
    /// Messages not forwarded to another ground-station link: its forwarding budget was spent
    /// ([`crate::link::routing::FORWARD_BYTES_PER_S`]).
    pub forward_dropped: AtomicU64,
}

impl QueueCounters {
    /// Logs what was dropped, if anything (at the end of a run).
    fn log(&self) {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        let (i, r, l, t, a, f) = (
            get(&self.inbound_dropped),
            get(&self.inbound_rate_limited),
            get(&self.lists_refused),
            get(&self.telemetry_dropped),
            get(&self.answers_dropped),
            get(&self.forward_dropped),
        );
        if i + r + l + t + a + f > 0 {
            tracing::warn!(
                inbound = i,
                rate_limited = r,
                lists_refused = l,
                telemetry = t,
                answers = a,
                forwarded = f,
                "messages dropped between the ground-station and the control side (queues full, senders over their share)"
            );
        }
    }
}

/// Writes the registry values of `params` into the TOML file at `path` (comments kept),
/// atomically, keeping the file's mode and owner and writing through a symlink (a read-only
/// file is refused); returns the names that changed.
pub fn save(path: &Path, params: &Params) -> Result<Vec<String>, String> {
    use crate::files::{write_atomic, Keep};
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let (new, changed) = registry::save_into_toml(&text, params).map_err(|e| e.to_string())?;
    if !changed.is_empty() {
        write_atomic(path, new.as_bytes(), Keep::Existing)
            .map_err(|e| format!("{e}: {}", path.display()))?;
    }
    Ok(changed.into_iter().map(String::from).collect())
}

/// A fatal link error ends the run ([`LinkError::is_fatal`]); a transient one is logged.
pub(crate) fn stop_if_fatal(e: LinkError) -> Result<(), LinkError> {
    if e.is_fatal() {
        return Err(e);
    }
    tracing::warn!(cause = %e, "link error");
    Ok(())
}
