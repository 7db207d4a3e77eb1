//! The vehicle endpoint: a synchronous state machine that a ground station sees as an ArduSub
//! submarine (system 1, component 1) and that drives the real vehicle over the plant link.
//!
//! It is fed with messages ([`Vehicle::handle_gcs`], [`Vehicle::handle_plant`]) and clock ticks
//! ([`Vehicle::tick`]), and leaves what it wants to send in an outbox. It never blocks and never
//! does I/O, so it runs unchanged in the async runner, in tests and under a fuzzer.
//!
//! Every position target, whatever creates it, goes through one acceptance point
//! ([`Vehicle::propose_target`]), which asks the [`TargetGate`] (the certificate).
//!
//! Work that takes longer than a control cycle (re-certifying after a PARAM_SET, writing the
//! parameter file) is handed to the runner as a [`Request`] ([`Vehicle::take_requests`]) and its
//! outcome fed back as a [`Completion`] ([`Vehicle::complete`]); until then the old values stay
//! in force.

// Ground stations still send superseded forms (SET_MODE, BODY_NED frames, old requests):
// accepting them is the point, so their deprecation is expected here.
#![allow(deprecated)]

mod accept;
mod commands;
mod ftp;
mod gate;
pub mod geo;
pub mod mission;
mod mode;
mod parameters;
mod streams;
mod target;
pub mod telemetry;

pub use accept::{GateQuery, TargetGate};
pub use gate::{cache_dir, CertificateGate};
pub use mission::{Mission, Progress};
pub use mode::Mode;
pub use telemetry::ids;

use crate::contract::{self, Echo, WireCommand};
use crate::control::{DelayMonitor, PdLaw, StateSample, Target, ThrustCommand};
use crate::params::{FailsafeAction, Params};
use mavlink::dialects::common::*;
use mavlink::MavHeader;
use nalgebra::Vector3;
use std::collections::BTreeSet;
use std::time::Duration;
use telemetry::Scheduler;
use tokio::sync::watch;

/// Our system id towards the ground station.
pub const SYSTEM_ID: u8 = 1;
/// Our component id towards the ground station (MAV_COMP_ID_AUTOPILOT1).
pub const COMPONENT_ID: u8 = 1;
/// Our component id on the plant link (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const PLANT_COMPONENT_ID: u8 = 191;

/// Where an outgoing message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    /// The ground-station link.
    Gcs,
    /// The plant (vehicle) link.
    Plant,
}

/// Work the vehicle asks its runner to do off the control loop.
#[derive(Debug)]
pub enum Request {
    /// Certify these parameters (a PARAM_SET changed what the certificate depends on).
    Certify {
        /// Matches the [`Completion`].
        id: u64,
        /// The candidate parameters.
        params: Box<Params>,
    },
    /// Write these parameters back into the parameter file.
    Save {
        /// Matches the [`Completion`].
        id: u64,
        /// The parameters in force.
        params: Box<Params>,
    },
}

/// The outcome of a [`Request`].
pub enum Completion {
    /// A new gate for the candidate, or why it cannot be certified.
    Certified {
        /// The request's id.
        id: u64,
        /// The gate, or the reason.
        result: Result<Box<dyn TargetGate>, String>,
    },
    /// The names of the parameters written, or why the file could not be written.
    Saved {
        /// The request's id.
        id: u64,
        /// What changed in the file, or the error.
        result: Result<Vec<String>, String>,
    },
}

/// At most this many status texts a second also go to the log. Every text still goes to the
/// ground station; but a ground station that floods the vehicle with refused targets or
/// commands must not turn into unbounded log writes from the control loop's thread (a slow or
/// full log device would then hold up the control step).
pub const LOGGED_TEXTS_PER_SEC: u32 = 20;

/// The log's share of status texts in the current second.
#[derive(Debug, Default)]
struct TextLog {
    since: Duration,
    logged: u32,
    skipped: u64,
}

/// Counters shown to the ground station and to tests.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Counters {
    /// State samples dropped because a newer one had been seen.
    pub stale_samples: u64,
    /// State messages that could not be read (frames, NaN, quaternion).
    pub bad_samples: u64,
    /// Position targets refused.
    pub targets_refused: u64,
    /// Position targets accepted.
    pub targets_accepted: u64,
    /// Control steps run.
    pub control_steps: u64,
}

/// The latest state sample and when (bridge clock) it arrived.
#[derive(Debug, Clone, Copy)]
struct Latest {
    sample: StateSample,
    at: Duration,
}

/// Failsafe bookkeeping for one condition.
#[derive(Debug, Clone, Copy, Default)]
struct Failsafe {
    /// Since when (bridge clock) the condition holds; None when it does not.
    bad_since: Option<Duration>,
    /// Since when it has been fine again while still latched.
    ok_since: Option<Duration>,
    /// Latched: announced and not yet cleared.
    active: bool,
    /// The configured action has run.
    acted: bool,
}

/// The endpoint's whole state.
pub struct Vehicle {
    params: Params,
    law: PdLaw,
    gate: Box<dyn TargetGate>,
    mode: Mode,
    armed: bool,
    target: Option<Target>,
    latest: Option<Latest>,
    pending_echo: Option<Echo>,
    delay: DelayMonitor,
    delay_fs: Failsafe,
    plant_fs: Failsafe,
    gcs_fs: Failsafe,
    /// Why the delay failsafe is active, for refusals.
    delay_reason: Option<String>,
    gcs_heartbeat: Option<(u8, Duration)>,
    gcs_rtt: Option<f64>,
    last_command: Option<ThrustCommand>,
    scheduler: Scheduler,
    outbox: Vec<(Dest, MavMessage)>,
    now: Duration,
    text_id: u16,
    text_log: TextLog,
    counters: Counters,
    /// Unix time at bridge-clock zero, when the runner knows it (SYSTEM_TIME).
    unix_epoch: Option<Duration>,
    /// Origin of the global frame (SET_GPS_GLOBAL_ORIGIN).
    origin: Option<geo::Origin>,
    /// Home, local NED (first state, or DO_SET_HOME).
    home: Option<Vector3<f64>>,
    mission: Mission,
    requests: Vec<Request>,
    next_request: u64,
    pending_set: Option<parameters::PendingSet>,
    pending_save: Option<parameters::PendingSave>,
    /// The ground stations allowed to change state, published to the links' security layers.
    allowed_gcs: watch::Sender<Option<BTreeSet<u8>>>,
    /// `--allow-gcs`: in force instead of SYSID_MYGCS / SYSID_ENFORCE while set.
    allowed_gcs_override: Option<BTreeSet<u8>>,
}

impl Vehicle {
    /// A disarmed vehicle in MANUAL, with the streams of `params.streams`.
    pub fn new(
        params: Params,
        gate: Box<dyn TargetGate>,
    ) -> Result<Self, crate::params::ParamsError> {
        let model = params.model()?;
        let law = PdLaw::new(&params, model);
        let delay = DelayMonitor::new(params.delay, 1.0);
        let mut v = Self {
            law,
            gate,
            mode: Mode::Manual,
            armed: false,
            target: None,
            latest: None,
            pending_echo: None,
            delay,
            delay_fs: Failsafe::default(),
            plant_fs: Failsafe::default(),
            gcs_fs: Failsafe::default(),
            delay_reason: None,
            gcs_heartbeat: None,
            gcs_rtt: None,
            last_command: None,
            scheduler: Scheduler::default(),
            outbox: Vec::new(),
            now: Duration::ZERO,
            text_id: 0,
            text_log: TextLog::default(),
            counters: Counters::default(),
            unix_epoch: None,
            origin: None,
            home: None,
            mission: Mission::default(),
            requests: Vec::new(),
            next_request: 0,
            pending_set: None,
            pending_save: None,
            allowed_gcs: watch::Sender::new(params.security.allowed_gcs()),
            allowed_gcs_override: None,
            params,
        };
        if !v.params.security.enforce && !v.params.security.allow_gcs.is_empty() {
            tracing::warn!(
                allow_gcs = ?v.params.security.allow_gcs,
                "[security] allow_gcs is not in force while enforce is false (SYSID_ENFORCE 0)"
            );
        }
        v.apply_stream_rates();
        Ok(v)
    }

    /// The ground-station allow-list in force, for [`SecurityConfig::allowed_gcs`]: it follows
    /// SYSID_MYGCS and SYSID_ENFORCE (or the override) as they change.
    ///
    /// [`SecurityConfig::allowed_gcs`]: crate::link::SecurityConfig::allowed_gcs
    pub fn allowed_gcs(&self) -> crate::link::AllowList {
        self.allowed_gcs.subscribe()
    }

    /// Puts a fixed allow-list (`--allow-gcs`) in force instead of SYSID_MYGCS and
    /// SYSID_ENFORCE, which can still be set and saved but take effect only without it.
    /// `None` goes back to the parameters.
    pub fn override_allowed_gcs(&mut self, ids: Option<BTreeSet<u8>>) {
        self.allowed_gcs_override = ids;
        self.publish_allowed_gcs();
    }

    /// Publishes the allow-list in force; says so when it changed.
    fn publish_allowed_gcs(&mut self) {
        let now = self
            .allowed_gcs_override
            .clone()
            .or_else(|| self.params.security.allowed_gcs());
        let changed = self.allowed_gcs.send_if_modified(|old| {
            let changed = *old != now;
            *old = now.clone();
            changed
        });
        if changed {
            // A station that may no longer command no longer keeps the GCS failsafe quiet:
            // the failsafe waits for an allowed one's heartbeat, as after a start.
            if let (Some((sysid, _)), Some(ids)) = (self.gcs_heartbeat, &now) {
                if !ids.contains(&sysid) {
                    self.gcs_heartbeat = None;
                }
            }
            let text = match &now {
                None => "GCS allow-list off: any system may command".to_string(),
                Some(ids) => format!("GCS allow-list: only systems {ids:?} may command"),
            };
            self.say(MavSeverity::MAV_SEVERITY_NOTICE, &text);
        }
    }

    /// Tells the vehicle the Unix time at its clock's zero (for SYSTEM_TIME).
    pub fn set_unix_epoch(&mut self, unix_at_zero: Duration) {
        self.unix_epoch = Some(unix_at_zero);
    }

    /// The stored mission and AUTO's progress.
    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    /// The origin of the global frame, if set.
    pub fn origin(&self) -> Option<geo::Origin> {
        self.origin
    }

    /// Whether a PARAM_SET is waiting for its certificate.
    pub fn certifying(&self) -> bool {
        self.pending_set.is_some()
    }

    /// The parameters in force.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Whether the vehicle is armed.
    pub fn is_armed(&self) -> bool {
        self.armed
    }

    /// The active target.
    pub fn target(&self) -> Option<Target> {
        self.target
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The measured round-trip delay of the command in force (s).
    pub fn measured_delay(&self) -> Option<f64> {
        self.delay.delay()
    }

    /// Whether any failsafe is active (HEARTBEAT shows CRITICAL).
    pub fn in_failsafe(&self) -> bool {
        self.delay_fs.active || self.plant_fs.active || self.gcs_fs.active
    }

    /// Takes the messages waiting to be sent.
    pub fn drain(&mut self) -> std::vec::Drain<'_, (Dest, MavMessage)> {
        self.outbox.drain(..)
    }

    fn send(&mut self, dest: Dest, m: MavMessage) {
        self.outbox.push((dest, m));
    }

    /// Sends a STATUSTEXT to the ground station (chunked if long) and logs it.
    pub fn say(&mut self, severity: MavSeverity, text: &str) {
        self.log_text(severity, text);
        self.text_id = self.text_id.wrapping_add(1).max(1);
        for m in telemetry::statustext(severity, text, self.text_id) {
            self.send(Dest::Gcs, m);
        }
    }

    /// Writes a status text to the log too, at most [`LOGGED_TEXTS_PER_SEC`] a second; the
    /// texts left out are counted and the count logged when the second is over.
    fn log_text(&mut self, severity: MavSeverity, text: &str) {
        let t = &mut self.text_log;
        if self.now.saturating_sub(t.since) >= Duration::from_secs(1) {
            if t.skipped > 0 {
                tracing::warn!(
                    skipped = t.skipped,
                    "status texts not logged (more than {LOGGED_TEXTS_PER_SEC} a second)"
                );
            }
            *t = TextLog {
                since: self.now,
                ..TextLog::default()
            };
        }
        if t.logged < LOGGED_TEXTS_PER_SEC {
            t.logged += 1;
            tracing::info!(severity = ?severity, "{text}");
        } else {
            t.skipped += 1;
        }
    }

    fn time_boot_ms(&self) -> u32 {
        self.now.as_millis() as u32
    }

    /// The latest state if it is fresh (younger than the plant timeout).
    fn fresh_state(&self) -> Option<StateSample> {
        let l = self.latest?;
        let age = self.now.saturating_sub(l.at).as_secs_f64();
        (age <= self.params.failsafe.plant_timeout).then_some(l.sample)
    }

    // ---------------------------------------------------------------- plant link

    /// Handles a message from the vehicle.
    pub fn handle_plant(&mut self, now: Duration, _header: &MavHeader, msg: &MavMessage) {
        self.now = self.now.max(now);
        match msg {
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => self.answer_timesync(Dest::Plant, t),
            MavMessage::TIMESYNC(t) => self.pending_echo = contract::parse_echo(t),
            MavMessage::ODOMETRY(o) => match contract::parse_state(o) {
                Ok(sample) => self.on_sample(sample),
                Err(e) => {
                    self.counters.bad_samples += 1;
                    tracing::debug!("state sample refused: {e}");
                }
            },
            _ => {}
        }
    }

    fn on_sample(&mut self, sample: StateSample) {
        if let Some(l) = self.latest {
            if sample.stamp <= l.sample.stamp {
                // Older than what we have: reordered or duplicated. A vehicle clock that jumped
                // back by more than a few seconds, or any older stamp after the link was silent
                // for longer than the plant timeout (no link reorders across that), is a
                // restarted vehicle, not reordering.
                let silent = self.now.saturating_sub(l.at).as_secs_f64()
                    > self.params.failsafe.plant_timeout;
                if l.sample.stamp.secs_since(sample.stamp) < 5.0 && !silent {
                    self.counters.stale_samples += 1;
                    self.pending_echo = None;
                    return;
                }
                self.say(MavSeverity::MAV_SEVERITY_WARNING, "Vehicle clock restarted");
                self.delay.reset();
            }
        }
        if let Some(echo) = self.pending_echo.take() {
            self.delay.observe(&echo);
        }
        self.latest = Some(Latest {
            sample,
            at: self.now,
        });
        if self.home.is_none() {
            self.home = Some(Vector3::new(sample.eta[0], sample.eta[1], sample.eta[2]));
        }
        self.mission_on_sample(&sample);
        self.control_step(&sample);
    }

    /// One control cycle: the PD law on this sample (or zero thrust), sent at once with the
    /// sample's stamp.
    fn control_step(&mut self, sample: &StateSample) {
        let flying = self.armed && self.mode.is_position_controlled() && !self.plant_fs.active;
        let cmd = match (flying, self.target) {
            (true, Some(t)) => self.law.step(sample, &t),
            _ => self.law.idle(),
        };
        self.counters.control_steps += 1;
        let wire = WireCommand {
            origin: sample.stamp,
            thrusts: cmd.thrusts.clone(),
            armed: flying,
        };
        let m = contract::command_message(&wire, self.law.model());
        self.last_command = Some(cmd);
        self.send(Dest::Plant, m);
    }

    // ---------------------------------------------------------------- ground-station link

    /// Handles a message from the ground station.
    pub fn handle_gcs(&mut self, now: Duration, header: &MavHeader, msg: &MavMessage) {
        self.now = self.now.max(now);
        match msg {
            MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_GCS => {
                // With an allow-list, the allowed ground stations' heartbeats count for the GCS
                // failsafe; without one, only the ground station seen first. Another system's
                // heartbeats (a companion, a stranger) must not keep it quiet.
                let Ok(sysid) = u8::try_from(header.system_id) else {
                    return;
                };
                let counts = match &*self.allowed_gcs.borrow() {
                    Some(allowed) => allowed.contains(&sysid),
                    None => self.gcs_heartbeat.is_none_or(|(first, _)| first == sysid),
                };
                if counts {
                    self.gcs_heartbeat = Some((sysid, self.now));
                }
            }
            MavMessage::COMMAND_LONG(c) => self.handle_command_long(header, c),
            MavMessage::COMMAND_INT(c) => self.handle_command_int(header, c),
            MavMessage::SET_MODE(m) if m.target_system == SYSTEM_ID => {
                let _ = self.set_mode_number(m.custom_mode);
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(m) => self.handle_local_target(m),
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(m) => self.handle_global_target(m),
            MavMessage::SET_GPS_GLOBAL_ORIGIN(m) => self.handle_set_origin(m),
            MavMessage::REQUEST_DATA_STREAM(m) => self.handle_request_data_stream(m),
            MavMessage::PARAM_REQUEST_LIST(m) => self.handle_param_request_list(m),
            MavMessage::PARAM_REQUEST_READ(m) => self.handle_param_request_read(m),
            MavMessage::PARAM_SET(m) => self.handle_param_set(m),
            MavMessage::FILE_TRANSFER_PROTOCOL(m) => self.handle_ftp(header, m),
            MavMessage::MISSION_COUNT(m) => self.handle_mission_count(header, m),
            MavMessage::MISSION_ITEM_INT(m) => self.handle_mission_item_int(header, m),
            MavMessage::MISSION_ITEM(m) => self.handle_mission_item(header, m),
            MavMessage::MISSION_REQUEST_LIST(m) => self.handle_mission_request_list(header, m),
            MavMessage::MISSION_REQUEST_INT(m) => self.handle_mission_request(
                header,
                (m.target_system, m.target_component),
                m.seq,
                m.mission_type,
                true,
            ),
            MavMessage::MISSION_REQUEST(m) => self.handle_mission_request(
                header,
                (m.target_system, m.target_component),
                m.seq,
                m.mission_type,
                false,
            ),
            MavMessage::MISSION_CLEAR_ALL(m) => self.handle_mission_clear_all(header, m),
            MavMessage::MISSION_SET_CURRENT(m) if for_us(m.target_system, m.target_component) => {
                if let Err(r) = self.set_mission_current(m.seq) {
                    self.say(MavSeverity::MAV_SEVERITY_WARNING, &r);
                }
            }
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => self.answer_timesync(Dest::Gcs, t),
            MavMessage::TIMESYNC(t) => {
                // A reply to our own request: ts1 is our clock in ns.
                let sent = t.ts1 as f64 * 1e-9;
                let rtt = self.now.as_secs_f64() - sent;
                if (0.0..60.0).contains(&rtt) {
                    self.gcs_rtt = Some(rtt);
                }
            }
            _ => {}
        }
    }

    fn answer_timesync(&mut self, dest: Dest, t: &TIMESYNC_DATA) {
        let reply = MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: self.now.as_nanos() as i64,
            ts1: t.ts1,
            target_system: 0,
            target_component: 0,
        });
        self.send(dest, reply);
    }

    /// The preconditions of a ground-station target (our system, GUIDED, armed), said if not met.
    fn guided_target_allowed(&mut self, target_system: u8) -> bool {
        if target_system != SYSTEM_ID {
            self.refuse_target(&format!(
                "target for system {target_system} ignored (we are {SYSTEM_ID})"
            ));
            return false;
        }
        if self.mode != Mode::Guided {
            self.refuse_target(&format!("not in GUIDED (mode {})", self.mode.name()));
            return false;
        }
        if !self.armed {
            self.refuse_target("not armed");
            return false;
        }
        true
    }

    /// The yaw a target keeps when it leaves yaw out: the active target's, else the heading.
    fn default_yaw(&self) -> f64 {
        self.target
            .map(|t| t.yaw)
            .or(self.fresh_state().map(|s| s.eta[5]))
            .unwrap_or(0.0)
    }

    fn handle_global_target(&mut self, m: &SET_POSITION_TARGET_GLOBAL_INT_DATA) {
        if !self.guided_target_allowed(m.target_system) {
            return;
        }
        match target::global_target(m, self.origin.as_ref(), self.default_yaw()) {
            Ok(t) => {
                let _ = self.propose_target(t, "SET_POSITION_TARGET_GLOBAL_INT");
            }
            Err(reason) => self.refuse_target(&reason),
        }
    }

    fn handle_local_target(&mut self, m: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        if !self.guided_target_allowed(m.target_system) {
            return;
        }
        let state = self.fresh_state();
        let default_yaw = self.default_yaw();
        match target::local_target(m, state.as_ref().map(|s| &s.eta), default_yaw) {
            Ok(t) => {
                let _ = self.propose_target(t, "SET_POSITION_TARGET");
            }
            Err(reason) => self.refuse_target(&reason),
        }
    }

    fn refuse_target(&mut self, reason: &str) {
        self.counters.targets_refused += 1;
        self.say(
            MavSeverity::MAV_SEVERITY_WARNING,
            &format!("Target refused: {reason}"),
        );
    }

    // ---------------------------------------------------------------- modes and arming

    /// Switches to ArduSub mode number `n`. Errors give the COMMAND_ACK result and a reason.
    pub fn set_mode_number(&mut self, n: u32) -> Result<(), (MavResult, String)> {
        let Some(mode) = Mode::from_custom_mode(n) else {
            let r = format!("Mode {n} unknown");
            self.say(MavSeverity::MAV_SEVERITY_WARNING, &r);
            return Err((MavResult::MAV_RESULT_DENIED, r));
        };
        let result = self.set_mode(mode);
        if let Err((_, r)) = &result {
            let r = r.clone();
            self.say(MavSeverity::MAV_SEVERITY_WARNING, &r);
        }
        result
    }

    fn set_mode(&mut self, mode: Mode) -> Result<(), (MavResult, String)> {
        if !mode.is_offered() {
            return Err((
                MavResult::MAV_RESULT_DENIED,
                format!("Mode {} needs pilot input: not offered", mode.name()),
            ));
        }
        if mode == Mode::Auto && !self.mission.flyable() {
            return Err((
                MavResult::MAV_RESULT_DENIED,
                "Mode AUTO: no mission (upload waypoints first)".into(),
            ));
        }
        if mode == self.mode {
            if mode == Mode::Auto && self.mission.progress() == Progress::Paused {
                self.start_mission(); // resume a paused mission
            }
            return Ok(());
        }
        if mode.is_position_controlled() {
            let Some(s) = self.fresh_state() else {
                return Err((
                    MavResult::MAV_RESULT_FAILED,
                    format!("Mode {}: no fresh vehicle state", mode.name()),
                ));
            };
            let here = Target {
                position: nalgebra::Vector3::new(s.eta[0], s.eta[1], s.eta[2]),
                yaw: s.eta[5],
            };
            let t = match mode {
                Mode::Surface => Target {
                    position: nalgebra::Vector3::new(s.eta[0], s.eta[1], 0.0),
                    yaw: s.eta[5],
                },
                _ => here,
            };
            if self.armed {
                self.propose_target(t, mode.name())
                    .map_err(|r| (MavResult::MAV_RESULT_DENIED, r))?;
            } else {
                self.target = Some(t);
            }
        } else {
            self.target = None;
        }
        self.mode = mode;
        self.say(
            MavSeverity::MAV_SEVERITY_INFO,
            &format!("Mode {}", mode.name()),
        );
        if mode == Mode::Auto {
            self.start_mission();
        } else {
            self.stop_mission();
        }
        Ok(())
    }

    /// Arms or disarms. Arming needs fresh vehicle state; disarming always works.
    pub fn set_armed(&mut self, arm: bool) -> Result<(), (MavResult, String)> {
        if !arm {
            if self.armed {
                self.armed = false;
                self.say(MavSeverity::MAV_SEVERITY_INFO, "Disarmed");
            }
            return Ok(());
        }
        if self.armed {
            return Ok(());
        }
        let Some(s) = self.fresh_state() else {
            let r = "PreArm: no fresh vehicle state".to_string();
            self.say(MavSeverity::MAV_SEVERITY_WARNING, &r);
            return Err((MavResult::MAV_RESULT_FAILED, r));
        };
        self.armed = true;
        self.say(MavSeverity::MAV_SEVERITY_INFO, "Armed");
        if self.mode.is_position_controlled() {
            // Hold where we are (or keep the mode's target) through the acceptance point.
            let t = self.target.unwrap_or(Target {
                position: nalgebra::Vector3::new(s.eta[0], s.eta[1], s.eta[2]),
                yaw: s.eta[5],
            });
            self.target = None;
            let _ = self.propose_target(t, "arming hold");
            if self.mode == Mode::Auto {
                self.start_mission();
            }
        }
        Ok(())
    }

    // ---------------------------------------------------------------- periodic work

    /// Runs the streams and the failsafes due at `now`.
    pub fn tick(&mut self, now: Duration) {
        self.now = self.now.max(now);
        self.check_failsafes();
        self.mission_tick();
        for id in self.scheduler.due(self.now) {
            self.emit_stream(id);
        }
    }

    // ---------------------------------------------------------------- failsafes

    fn check_failsafes(&mut self) {
        let now = self.now;
        let fs = self.params.failsafe.clone();
        // Plant link: no state sample for plant_timeout.
        let plant_lost = match self.latest {
            Some(l) => now.saturating_sub(l.at).as_secs_f64() > fs.plant_timeout,
            None => false,
        };
        if plant_lost && !self.plant_fs.active {
            self.plant_fs.active = true;
            self.say(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                &format!(
                    "Failsafe: plant link lost (no state for {:.1}s)",
                    fs.plant_timeout
                ),
            );
        } else if !plant_lost && self.plant_fs.active && self.latest.is_some() {
            self.plant_fs.active = false;
            self.say(
                MavSeverity::MAV_SEVERITY_INFO,
                "Failsafe cleared: plant link back",
            );
        }
        // Delay bounds.
        // The bounds, or a gap between samples so long that the force in force is older than d2.
        let gap = self.latest.map(|l| now.saturating_sub(l.at).as_secs_f64());
        let violation = self
            .delay
            .violation()
            .or_else(|| gap.and_then(|g| self.delay.gap_violation(g)));
        if let Some(v) = violation {
            let since = *self.delay_fs.bad_since.get_or_insert(now);
            self.delay_fs.ok_since = None;
            if !self.delay_fs.active {
                self.delay_fs.active = true;
                self.delay_reason = Some(v.to_string());
                self.say(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    &format!("Failsafe: {v}"),
                );
            }
            if !self.delay_fs.acted && now.saturating_sub(since).as_secs_f64() >= fs.delay_grace {
                self.delay_fs.acted = true;
                self.run_failsafe_action(fs.delay_action, "delay");
            }
        } else if self.delay_fs.active {
            self.delay_fs.bad_since = None;
            let ok = *self.delay_fs.ok_since.get_or_insert(now);
            if now.saturating_sub(ok).as_secs_f64() >= fs.delay_clear {
                self.delay_fs = Failsafe::default();
                self.delay_reason = None;
                self.say(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "Failsafe cleared: delay within bounds",
                );
            }
        }
        // Ground-station heartbeat (only after one was seen).
        if let Some((sysid, at)) = self.gcs_heartbeat {
            let lost = now.saturating_sub(at).as_secs_f64() > fs.gcs_timeout;
            if lost && !self.gcs_fs.active && fs.gcs_action != FailsafeAction::Disabled {
                self.gcs_fs.active = true;
                self.say(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    &format!("Failsafe: GCS {sysid} heartbeat lost"),
                );
                if self.armed {
                    self.run_failsafe_action(fs.gcs_action, "GCS");
                }
            } else if !lost && self.gcs_fs.active {
                self.gcs_fs = Failsafe::default();
                self.say(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "Failsafe cleared: GCS heartbeat back",
                );
            }
        }
    }

    /// Runs a failsafe action. Safety actions set their target directly: they are the way out
    /// when the certificate's assumptions no longer hold, so they do not ask the gate.
    fn run_failsafe_action(&mut self, action: FailsafeAction, what: &str) {
        match action {
            FailsafeAction::Disabled | FailsafeAction::Warn => {}
            FailsafeAction::Disarm => {
                let _ = self.set_armed(false);
            }
            FailsafeAction::Hold => {
                let hold = self.target.or_else(|| {
                    self.latest.map(|l| Target {
                        position: nalgebra::Vector3::new(
                            l.sample.eta[0],
                            l.sample.eta[1],
                            l.sample.eta[2],
                        ),
                        yaw: l.sample.eta[5],
                    })
                });
                self.target = hold;
                self.mode = Mode::PosHold;
            }
            FailsafeAction::Surface => {
                if let Some(l) = self.latest {
                    self.target = Some(Target {
                        position: nalgebra::Vector3::new(l.sample.eta[0], l.sample.eta[1], 0.0),
                        yaw: l.sample.eta[5],
                    });
                    self.mode = Mode::Surface;
                }
            }
        }
        self.say(
            MavSeverity::MAV_SEVERITY_CRITICAL,
            &format!("Failsafe {what}: action {action:?}"),
        );
    }
}

/// Whether a message for (system, component) is for us: our ids, or broadcast (0).
fn for_us(system: u8, component: u8) -> bool {
    for_us_system(system) && (component == COMPONENT_ID || component == 0)
}

/// Whether a message for `system` (no component field) is for us.
fn for_us_system(system: u8) -> bool {
    system == SYSTEM_ID || system == 0
}

/// Who sent a message: (system, component).
fn sender(h: &MavHeader) -> (u8, u8) {
    (h.system_id as u8, h.component_id)
}

#[cfg(test)]
mod tests;
