//! The vehicle endpoint: a synchronous state machine that a ground station sees as an ArduSub
//! submarine (system 1, component 1) and that drives the real vehicle over the plant link.
//!
//! It is fed with messages ([`Vehicle::handle_gcs`], [`Vehicle::handle_plant`]), control steps
//! ([`Vehicle::step`]: one command from the newest state sample, after the failsafes) and clock
//! ticks ([`Vehicle::tick`]), and leaves what it wants to send in an outbox. It never blocks and never
//! does I/O, so it runs unchanged in the async runner, in tests and under a fuzzer.
//!
//! Every position target, whatever creates it, goes through one acceptance point
//! ([`Vehicle::propose_target`]), which asks the [`TargetGate`] (the certificate). A
//! SET_POSITION_TARGET flows one way: [`Vehicle::handle_gcs`] -> `target` (reading the message)
//! -> `accept` (the acceptance point) -> `gate` (the certificate's decision) -> the echo.
//!
//! Each responsibility has its own file: `plant` (state samples and control steps), `mode`
//! (modes and arming), `target`, `accept`, `decision` (the typed verdicts), `failsafe` (a pure
//! state machine whose events the vehicle applies), `allow_list`, `mission`, `commands`,
//! `parameters`, `pilot` (MANUAL_CONTROL and the pilot's modes), `buttons` (its joystick
//! buttons), `ftp`, `streams`, `status`
//! (health, battery, the origin) and `quiet` (refusals
//! at most once a second per reason, the log's share of texts).
//!
//! Work that takes longer than a control cycle (re-certifying after a PARAM_SET, writing the
//! parameter file) is handed to the runner as a [`Request`] ([`Vehicle::take_requests`]) and its
//! outcome fed back as a [`Completion`] ([`Vehicle::complete`]); until then the old values stay
//! in force. A change the runner carries out without answering (the ground-station allow-list
//! for the links' security layers) leaves as an [`Effect`] ([`Vehicle::take_effects`]).

// Ground stations still send superseded forms (SET_MODE, BODY_NED frames, old requests):
// accepting them is the point, so their deprecation is expected here.
#![allow(deprecated)]

mod accept;
mod allow_list;
mod buttons;
mod commands;
mod decision;
mod failsafe;
mod ftp;
mod gate;
pub mod geo;
mod guided_velocity;
pub mod mission;
mod mode;
pub mod monitor;
mod motion;
mod parameters;
mod pilot;
mod plant;
mod quiet;
mod status;
mod streams;
mod target;
pub mod telemetry;

pub use accept::{GateQuery, TargetGate};
pub use allow_list::Effect;
pub use decision::{GateAcceptance, GateDecision, GateRefusal, TargetRefusal};
pub use failsafe::FailsafeCause;
pub use gate::{cache_dir, CertificateGate};
pub use mission::{Mission, Progress, Side};
pub use mode::Mode;
pub use plant::STAMP_JUMP_S;
pub use quiet::LOGGED_TEXTS_PER_SEC;
pub use telemetry::ids;

use crate::contract::Echo;
use crate::control::{DelayMonitor, PdLaw, StateSample, Target, ThrustCommand, RATE_WINDOW_S};
use crate::params::Params;
use accept::Acceptance;
use allow_list::GcsAllowList;
use failsafe::Failsafes;
use mavlink::dialects::common::*;
use mavlink::MavHeader;
use nalgebra::Vector3;
use std::time::Duration;
use telemetry::Scheduler;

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
    /// State samples refused because their stamp jumped ahead of the bridge's clock.
    pub jumped_samples: u64,
}

/// The latest state sample and when (bridge clock) it arrived.
#[derive(Debug, Clone, Copy)]
struct Latest {
    sample: StateSample,
    at: Duration,
}

/// The endpoint's whole state.
pub struct Vehicle {
    params: Params,
    law: PdLaw,
    /// The gate and the target in force.
    acceptance: Acceptance,
    mode: Mode,
    armed: bool,
    latest: Option<Latest>,
    /// A sample arrived since the last control step.
    step_due: bool,
    /// Samples are being refused for a stamp jump ahead (said once per run of them).
    refusing_jump: bool,
    /// The bridge's own period: when it last ran, and the stall it saw.
    watch: failsafe::LoopWatch,
    /// The vehicle's clock stands still while it waits for the bridge ([`Vehicle::set_lockstep`]).
    lockstep: bool,
    pending_echo: Option<Echo>,
    delay: DelayMonitor,
    /// Every assumption of the certificate in force, checked on every step.
    monitor: monitor::AssumptionMonitor,
    /// The largest fraction of any certified bound in use at the last check (`CERT_USE`).
    cert_use: Option<f64>,
    failsafes: Failsafes,
    gcs_rtt: Option<f64>,
    last_command: Option<ThrustCommand>,
    scheduler: Scheduler,
    outbox: Vec<(Dest, MavMessage)>,
    now: Duration,
    text_id: u16,
    text_log: quiet::TextLog,
    counters: Counters,
    /// Unix time at bridge-clock zero, when the runner knows it (SYSTEM_TIME).
    unix_epoch: Option<Duration>,
    /// Origin of the global frame (`[origin]`, the vehicle's, or SET_GPS_GLOBAL_ORIGIN).
    origin: Option<geo::Origin>,
    /// Where `origin` came from.
    origin_source: Option<status::OriginSource>,
    /// The vehicle's own telemetry (battery, water sensor).
    readings: status::Readings,
    /// Target refusals said lately (at most one a second per reason).
    refusals: quiet::RefusalThrottle,
    /// Home, local NED (first state, or DO_SET_HOME).
    home: Option<Vector3<f64>>,
    mission: Mission,
    /// A setpoint moving at a commanded rate (GUIDED velocity target, AUTO leg at a speed).
    motion: Option<motion::Moving>,
    requests: Vec<Request>,
    next_request: u64,
    pending_set: Option<parameters::PendingSet>,
    pending_save: Option<parameters::PendingSave>,
    /// Changes for the runner to carry out (the allow-list to publish).
    effects: Vec<Effect>,
    /// The ground-station allow-list in force.
    allow_list: GcsAllowList,
    /// The vehicle's x and y are observed ([`Vehicle::set_horizontal_observed`]).
    horizontal_observed: bool,
    /// Pilot input (MANUAL_CONTROL) and what the pilot's modes keep of it.
    pilot: pilot::Pilot,
    /// Joystick buttons (MANUAL_CONTROL `buttons`) and the gain they set.
    buttons: buttons::Buttons,
}

impl Vehicle {
    /// A disarmed vehicle in MANUAL, with the streams of `params.streams`.
    pub fn new(
        params: Params,
        gate: Box<dyn TargetGate>,
    ) -> Result<Self, crate::params::ParamsError> {
        let model = params.model()?;
        let law = PdLaw::new(&params, model);
        let delay = DelayMonitor::new(params.delay, RATE_WINDOW_S);
        let monitor = monitor::AssumptionMonitor::new(gate.assumptions(), &params.delay);
        let mut v = Self {
            law,
            acceptance: Acceptance::new(gate),
            mode: Mode::Manual,
            armed: false,
            latest: None,
            step_due: false,
            refusing_jump: false,
            watch: failsafe::LoopWatch::default(),
            lockstep: false,
            pending_echo: None,
            delay,
            monitor,
            cert_use: None,
            failsafes: Failsafes::default(),
            gcs_rtt: None,
            last_command: None,
            scheduler: Scheduler::default(),
            outbox: Vec::new(),
            now: Duration::ZERO,
            text_id: 0,
            text_log: quiet::TextLog::default(),
            counters: Counters::default(),
            unix_epoch: None,
            origin: None,
            origin_source: None,
            readings: status::Readings::default(),
            refusals: quiet::RefusalThrottle::default(),
            home: None,
            mission: Mission::default(),
            motion: None,
            requests: Vec::new(),
            next_request: 0,
            pending_set: None,
            pending_save: None,
            effects: Vec::new(),
            allow_list: GcsAllowList::new(params.security.allowed_gcs()),
            horizontal_observed: true,
            pilot: pilot::Pilot::default(),
            buttons: buttons::Buttons::default(),
            params,
        };
        if !v.params.security.enforce && !v.params.security.allow_gcs.is_empty() {
            tracing::warn!(
                allow_gcs = ?v.params.security.allow_gcs,
                "[security] allow_gcs is not in force while enforce is false (SYSID_ENFORCE 0)"
            );
        }
        if let Some(o) = v.params.origin {
            match geo::Origin::from_degrees(o.lat, o.lon, o.alt) {
                Ok(origin) => v.put_origin(origin, status::OriginSource::Params),
                Err(e) => tracing::warn!("[origin] not used: {e}"),
            }
        }
        v.apply_stream_rates();
        Ok(v)
    }

    /// The vehicle runs in lockstep with the bridge over a real link (`rov-sitl --lockstep`): its
    /// clock stands still while it waits for a command, so gaps on the bridge's clock say nothing
    /// about the age of the force in force. The checks that measure on the bridge's clock (no
    /// sample for d2 + margin, a stall of the bridge) are then off; those on the vehicle's clock
    /// (d, the age the held force reached, the rate) stay, and the vehicle enforces the maximum
    /// command age itself.
    pub fn set_lockstep(&mut self, on: bool) {
        self.lockstep = on;
    }

    /// Whether the vehicle's x and y are observed (a plant adapter without a position source
    /// says not): while not, targets that move x or y are refused, so x and y are neither
    /// flown nor certified; depth and heading targets still are.
    pub fn set_horizontal_observed(&mut self, observed: bool) {
        self.horizontal_observed = observed;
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
        self.acceptance.target()
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The measured round-trip delay of the command in force (s).
    pub fn measured_delay(&self) -> Option<f64> {
        self.delay.delay()
    }

    /// The measured delay rate d_dot (s/s), once enough commands were seen.
    pub fn delay_rate(&self) -> Option<f64> {
        self.delay.rate()
    }

    /// The largest fraction of any certified bound in use at the last check (`CERT_USE`).
    pub fn cert_use(&self) -> Option<f64> {
        self.cert_use
    }

    /// The assumptions the monitor checks on every step.
    pub fn monitored_assumptions(&self) -> &[crate::certificate::Assumption] {
        self.monitor.assumptions()
    }

    /// Whether any failsafe is active (HEARTBEAT shows CRITICAL).
    pub fn in_failsafe(&self) -> bool {
        self.failsafes.any_active()
    }

    /// Takes the messages waiting to be sent.
    pub fn drain(&mut self) -> std::vec::Drain<'_, (Dest, MavMessage)> {
        self.outbox.drain(..)
    }

    /// Whether a message to `dest` is waiting (for tests of the outbox).
    pub fn has_outgoing(&self, dest: Dest) -> bool {
        self.outbox.iter().any(|(d, _)| *d == dest)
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

    fn time_boot_ms(&self) -> u32 {
        self.now.as_millis() as u32
    }

    /// The latest state if it is fresh (younger than the plant timeout).
    fn fresh_state(&self) -> Option<StateSample> {
        let l = self.latest?;
        let age = self.now.saturating_sub(l.at).as_secs_f64();
        (age <= self.params.failsafe.plant_timeout).then_some(l.sample)
    }

    // ---------------------------------------------------------------- ground-station link

    /// Moves the bridge's clock to `now` (never back) and watches its own period: a gap longer
    /// than the certificate allows, while the plant link is live, is a stall of the bridge.
    fn advance_clock(&mut self, now: Duration) {
        self.now = self.now.max(now);
        let live = self.latest.is_some();
        self.watch.observe(self.now, live, &self.delay);
    }

    /// Handles a message from the ground station.
    pub fn handle_gcs(&mut self, now: Duration, header: &MavHeader, msg: &MavMessage) {
        self.advance_clock(now);
        match msg {
            MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_GCS => {
                // Which ground stations' heartbeats count for the GCS failsafe: see
                // Failsafes::gcs_heartbeat.
                let Ok(sysid) = u8::try_from(header.system_id) else {
                    return;
                };
                self.failsafes
                    .gcs_heartbeat(sysid, self.now, self.allow_list.in_force());
            }
            MavMessage::COMMAND_LONG(c) => self.handle_command_long(header, c),
            MavMessage::COMMAND_INT(c) => self.handle_command_int(header, c),
            MavMessage::SET_MODE(m) if m.target_system == SYSTEM_ID => {
                // ArduPilot acks a SET_MODE message with a COMMAND_ACK for "command" 11 (the
                // message id; GCS_Common.cpp handle_set_mode). rust-mavlink's MavCmd cannot
                // hold 11, so the ack names MAV_CMD_DO_SET_MODE, the command of the same meaning.
                let r = match self.set_mode_number(m.custom_mode) {
                    Ok(()) => MavResult::MAV_RESULT_ACCEPTED,
                    Err((r, _)) => r,
                };
                self.ack(MavCmd::MAV_CMD_DO_SET_MODE, r, sender(header));
            }
            MavMessage::MANUAL_CONTROL(m) => self.handle_manual_control(header, m),
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(m) => self.handle_local_target(m),
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(m) => self.handle_global_target(m),
            MavMessage::SET_GPS_GLOBAL_ORIGIN(m) => self.handle_set_origin(m),
            MavMessage::REQUEST_DATA_STREAM(m) => self.handle_request_data_stream(m),
            MavMessage::PARAM_REQUEST_LIST(m) => self.handle_param_request_list(m),
            MavMessage::PARAM_REQUEST_READ(m) => self.handle_param_request_read(m),
            MavMessage::PARAM_SET(m) => self.handle_param_set(m),
            MavMessage::FILE_TRANSFER_PROTOCOL(m) => self.handle_ftp(header, m),
            MavMessage::MISSION_COUNT(m) => self.handle_mission_count(header, m),
            MavMessage::MISSION_WRITE_PARTIAL_LIST(m) => {
                self.handle_mission_write_partial_list(header, m)
            }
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
        // tc1 = 0 marks a request (MAVLink's TIMESYNC): a reply at the clock's zero (lockstep
        // before the first sample) says 1 ns instead, or the asker would take it for a request.
        let reply = MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: (self.now.as_nanos() as i64).max(1),
            ts1: t.ts1,
            target_system: 0,
            target_component: 0,
        });
        self.send(dest, reply);
    }

    // ---------------------------------------------------------------- periodic work

    /// Runs the streams and the failsafes due at `now`.
    pub fn tick(&mut self, now: Duration) {
        self.advance_clock(now);
        self.check_failsafes();
        self.mission_tick();
        for text in self.refusals.due(self.now) {
            self.say(MavSeverity::MAV_SEVERITY_WARNING, &text);
        }
        for id in self.scheduler.due(self.now) {
            self.emit_stream(id);
        }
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
