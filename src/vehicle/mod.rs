//! The vehicle endpoint: a synchronous state machine that a ground station sees as an ArduSub
//! submarine (system 1, component 1) and that drives the real vehicle over the plant link.
//!
//! It is fed with messages ([`Vehicle::handle_gcs`], [`Vehicle::handle_plant`]) and clock ticks
//! ([`Vehicle::tick`]), and leaves what it wants to send in an outbox. It never blocks and never
//! does I/O, so it runs unchanged in the async runner, in tests and under a fuzzer.
//!
//! Every position target, whatever creates it, goes through one acceptance point
//! ([`Vehicle::propose_target`]), which asks the [`TargetGate`] (the certificate).

// Ground stations still send superseded forms (SET_MODE, BODY_NED frames, old requests):
// accepting them is the point, so their deprecation is expected here.
#![allow(deprecated)]

mod accept;
mod commands;
mod gate;
mod mode;
mod target;
pub mod telemetry;

pub use accept::{GateQuery, TargetGate};
pub use gate::CertificateGate;
pub use mode::Mode;
pub use telemetry::ids;

use crate::contract::{self, Echo, WireCommand};
use crate::control::{DelayMonitor, PdLaw, StateSample, Target, ThrustCommand};
use crate::model::VehicleModel;
use crate::params::{FailsafeAction, Params};
use mavlink::dialects::common::*;
use mavlink::MavHeader;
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
    counters: Counters,
}

impl Vehicle {
    /// A disarmed vehicle in MANUAL, with the streams of `params.streams`.
    pub fn new(
        params: Params,
        gate: Box<dyn TargetGate>,
    ) -> Result<Self, crate::params::ParamsError> {
        let model = VehicleModel::new(&params)?;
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
            counters: Counters::default(),
            params,
        };
        v.apply_stream_rates();
        Ok(v)
    }

    fn apply_stream_rates(&mut self) {
        let s = self.params.streams.clone();
        let now = self.now;
        for (id, hz) in [
            (ids::HEARTBEAT, 1.0),
            (ids::TIMESYNC, 1.0),
            (ids::ATTITUDE, s.attitude_hz),
            (ids::LOCAL_POSITION_NED, s.position_hz),
            (ids::SYS_STATUS, s.status_hz),
            (ids::POSITION_TARGET_LOCAL_NED, s.target_hz),
            (ids::NAMED_VALUE_FLOAT, s.delay_hz),
        ] {
            self.scheduler.set_rate(id, hz, now);
        }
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
        tracing::info!(severity = ?severity, "{text}");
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
                // back by more than a few seconds is a restarted vehicle, not reordering.
                if l.sample.stamp.secs_since(sample.stamp) < 5.0 {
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
                self.gcs_heartbeat = Some((header.system_id as u8, self.now));
            }
            MavMessage::COMMAND_LONG(c) => self.handle_command_long(header, c),
            MavMessage::COMMAND_INT(c) => self.handle_command_int(header, c),
            MavMessage::SET_MODE(m) if m.target_system == SYSTEM_ID => {
                let _ = self.set_mode_number(m.custom_mode);
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(m) => self.handle_local_target(m),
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

    fn handle_local_target(&mut self, m: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        if m.target_system != SYSTEM_ID {
            self.refuse_target(&format!(
                "target for system {} ignored (we are {SYSTEM_ID})",
                m.target_system
            ));
            return;
        }
        if self.mode != Mode::Guided {
            self.refuse_target(&format!("not in GUIDED (mode {})", self.mode.name()));
            return;
        }
        if !self.armed {
            self.refuse_target("not armed");
            return;
        }
        let state = self.fresh_state();
        let default_yaw = self
            .target
            .map(|t| t.yaw)
            .or(state.map(|s| s.eta[5]))
            .unwrap_or(0.0);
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
        if mode == self.mode {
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
        }
        Ok(())
    }

    // ---------------------------------------------------------------- periodic work

    /// Runs the streams and the failsafes due at `now`.
    pub fn tick(&mut self, now: Duration) {
        self.now = self.now.max(now);
        self.check_failsafes();
        for id in self.scheduler.due(self.now) {
            self.emit_stream(id);
        }
    }

    fn emit_stream(&mut self, id: u32) {
        let t = self.time_boot_ms();
        match id {
            ids::HEARTBEAT => {
                let hb = self.heartbeat();
                self.send(Dest::Gcs, hb.clone());
                self.send(Dest::Plant, hb);
            }
            ids::TIMESYNC => {
                let req = MavMessage::TIMESYNC(TIMESYNC_DATA {
                    tc1: 0,
                    ts1: self.now.as_nanos() as i64,
                    target_system: 0,
                    target_component: 0,
                });
                self.send(Dest::Gcs, req);
            }
            ids::SYS_STATUS => {
                let m = self.sys_status();
                self.send(Dest::Gcs, m);
            }
            ids::ATTITUDE => {
                if let Some(l) = self.latest {
                    let (e, n) = (l.sample.eta, l.sample.nu);
                    self.send(
                        Dest::Gcs,
                        MavMessage::ATTITUDE(ATTITUDE_DATA {
                            time_boot_ms: t,
                            roll: e[3] as f32,
                            pitch: e[4] as f32,
                            yaw: e[5] as f32,
                            rollspeed: n[3] as f32,
                            pitchspeed: n[4] as f32,
                            yawspeed: n[5] as f32,
                        }),
                    );
                }
            }
            ids::LOCAL_POSITION_NED => {
                if let Some(l) = self.latest {
                    let e = l.sample.eta;
                    let v = l.sample.eta_dot();
                    self.send(
                        Dest::Gcs,
                        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                            time_boot_ms: t,
                            x: e[0] as f32,
                            y: e[1] as f32,
                            z: e[2] as f32,
                            vx: v[0] as f32,
                            vy: v[1] as f32,
                            vz: v[2] as f32,
                        }),
                    );
                }
            }
            ids::POSITION_TARGET_LOCAL_NED => self.echo_target(),
            ids::NAMED_VALUE_FLOAT => {
                let mut figures = Vec::new();
                if let Some(d) = self.delay.delay() {
                    figures.push(("DELAY_MS", (d * 1e3) as f32));
                }
                if let Some(r) = self.delay.rate() {
                    figures.push(("DELAY_RATE", r as f32));
                }
                if let Some(r) = self.gcs_rtt {
                    figures.push(("GCS_RTT_MS", (r * 1e3) as f32));
                }
                figures.push(("STALE_CNT", self.counters.stale_samples as f32));
                for (name, value) in figures {
                    self.send(
                        Dest::Gcs,
                        MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                            time_boot_ms: t,
                            value,
                            name: name.into(),
                        }),
                    );
                }
            }
            _ => {}
        }
    }

    /// POSITION_TARGET_LOCAL_NED for the active target (nothing when there is none).
    fn echo_target(&mut self) {
        if let Some(tg) = self.target {
            let mask = PositionTargetTypemask::from_bits_truncate(0x09F8);
            let m = MavMessage::POSITION_TARGET_LOCAL_NED(POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: self.time_boot_ms(),
                x: tg.position.x as f32,
                y: tg.position.y as f32,
                z: tg.position.z as f32,
                yaw: tg.yaw as f32,
                type_mask: mask,
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                ..Default::default()
            });
            self.send(Dest::Gcs, m);
        }
    }

    fn heartbeat(&self) -> MavMessage {
        let status = if self.in_failsafe() {
            MavState::MAV_STATE_CRITICAL
        } else if self.armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_SUBMARINE,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode: self.mode.base_mode(self.armed),
            system_status: status,
            mavlink_version: 3,
        })
    }

    fn sys_status(&self) -> MavMessage {
        let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
        let mut health = sensors;
        if self.fresh_state().is_none() {
            health.remove(
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
                    | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
            );
        }
        if self.in_failsafe() {
            health.remove(
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                    | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL,
            );
        }
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: sensors,
            onboard_control_sensors_enabled: sensors,
            onboard_control_sensors_health: health,
            load: 0,
            voltage_battery: u16::MAX,
            current_battery: -1,
            battery_remaining: -1,
            drop_rate_comm: 0,
            errors_comm: self.counters.stale_samples.min(u64::from(u16::MAX)) as u16,
            errors_count1: self.counters.bad_samples.min(u64::from(u16::MAX)) as u16,
            ..Default::default()
        })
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
        let violation = self.delay.violation();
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
