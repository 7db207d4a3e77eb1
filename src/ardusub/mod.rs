//! The ArduSub plant adapter (`rovbridge run|sim --vehicle ardusub`): the bridge flies a stock
//! ArduSub 4.x vehicle as its ground station (pure; the I/O of the start-up check is in
//! [`handshake`]).
//!
//! - **Who we are**: system SYSID_MYGCS (255 by default), component 190 (a ground station),
//!   because ArduSub takes MANUAL_CONTROL only from SYSID_MYGCS (`ArduSub/GCS_Mavlink.cpp`).
//!   A GCS HEARTBEAT goes out at 1 Hz.
//! - **State**: ATTITUDE, LOCAL_POSITION_NED and SCALED_PRESSURE2, asked for at the control
//!   rate with MAV_CMD_SET_MESSAGE_INTERVAL (repeated until each is acknowledged), assembled
//!   into one state sample per ATTITUDE ([`state`]) and handed to the bridge as the contract's
//!   ODOMETRY.
//! - **Commands**: each HIL_ACTUATOR_CONTROLS of the bridge (the PD law's thrusts) becomes the
//!   body force and yaw moment they make (`B f`), then the MANUAL_CONTROL that makes ArduSub's
//!   MANUAL mode produce it ([`rovbridge_core::ardusub::Chain::pilot_for`]), sent at once, with
//!   a TIMESYNC request beside it ([`delay`]). Roll and pitch moments are dropped: ArduSub's
//!   joystick keeps those channels neutral. Without a position source the x and y force are
//!   dropped too (neutral sticks: not flown).
//! - **Mode MANUAL**: the only ArduSub mode in which pilot input maps to the motors by a fixed
//!   function on all four axes the certificate models (x, y, z, yaw): `mode_manual.cpp` passes
//!   every channel to AP_Motors6DOF. In STABILIZE (`mode_stabilize.cpp`) the yaw stick is a
//!   yaw-*rate* demand to ArduSub's attitude controller, and a centred stick holds the heading,
//!   so the bridge's yaw moment would not be the yaw moment applied and the certified yaw loop
//!   would be replaced by ArduSub's. The levelling STABILIZE adds is what this frame barely
//!   needs: its vectored thrusters cannot pitch at all (every pitch factor is 0) and roll is
//!   passively stable (the centre of gravity 2 cm below the centre of buoyancy). The adapter
//!   switches the vehicle to MANUAL when arming and whenever it finds it elsewhere.
//! - **Arming**: MAV_CMD_COMPONENT_ARM_DISARM when the bridge arms or disarms, repeated each
//!   second until ArduSub's HEARTBEAT shows it; if ArduSub disarms by itself the bridge
//!   disarms too ([`PlantEvent::VehicleDisarmed`]).
//! - **Failsafes**: state stops when ArduSub's telemetry stops, so the bridge's plant-link
//!   failsafe fires as with any vehicle; ArduSub's own pilot-input failsafe (neutral input after
//!   FS_PILOT_TIMEOUT, 3 s, and disarmed with FS_PILOT_INPUT's default 2) stays the vehicle-side
//!   net; its disarm reaches the bridge as [`PlantEvent::VehicleDisarmed`].

pub mod delay;
pub mod handshake;
pub mod state;

use crate::contract::{self, Echo};
use crate::control::Stamp;
use crate::model::VehicleModel;
use crate::plant_protocol::{PlantEvent, PlantProtocol};
use delay::DelayEstimator;
use mavlink::dialects::common::*;
use mavlink::MavHeader;
use rovbridge_core::ardusub::{mode, BodyForce, Chain, JoystickGains, PilotInput};
use state::Assembler;
use std::time::Duration;

/// MAV_COMP_ID_MISSIONPLANNER: the component a ground station speaks as.
pub const GCS_COMPONENT: u8 = 190;
/// ArduSub's system and autopilot component.
pub const VEHICLE: (u8, u8) = (1, 1);
/// Messages asked for at the control rate: ATTITUDE, LOCAL_POSITION_NED, SCALED_PRESSURE2.
pub const STREAMS: [u32; 3] = [30, 32, 137];
/// How often an unanswered request (stream, arm, mode) is repeated.
const RETRY: Duration = Duration::from_secs(1);

/// How the adapter is set up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdapterSetup {
    /// Our system id: the vehicle's SYSID_MYGCS.
    pub gcs_sysid: u8,
    /// The rate the state is asked for (Hz): the control rate.
    pub control_hz: f64,
    /// The vehicle's joystick gains (JS_GAIN_DEFAULT read at start).
    pub gains: JoystickGains,
    /// The delay-rate bounds of the certificate (s/s).
    pub mu: (f64, f64),
}

/// The adapter's state.
pub struct ArduSubPlant {
    setup: AdapterSetup,
    chain: Chain,
    model: VehicleModel,
    assembler: Assembler,
    delay: DelayEstimator,
    /// The echo for the newest command, handed over before the next state sample.
    pending_echo: Option<Echo>,
    /// Streams acknowledged, and when last asked.
    streams_acked: [bool; 3],
    streams_asked: Option<Duration>,
    next_heartbeat: Duration,
    /// What the bridge wants, what ArduSub's heartbeat says, when we last asked.
    want_armed: bool,
    vehicle_armed: Option<bool>,
    vehicle_mode: Option<u32>,
    arm_asked: Option<Duration>,
    mode_asked: Option<Duration>,
    /// ArduSub was seen armed since the bridge armed (so a disarm is its own).
    seen_armed: bool,
    observed: Option<bool>,
    saturated: bool,
    events: Vec<PlantEvent>,
}

impl ArduSubPlant {
    /// The adapter for a vehicle with `model` (the BlueROV2's six thrusters in ArduSub's motor
    /// order).
    pub fn new(setup: AdapterSetup, model: VehicleModel) -> Self {
        let mut chain = Chain::bluerov2(model.clone());
        chain.gains = setup.gains;
        Self {
            setup,
            chain,
            model,
            assembler: Assembler::default(),
            delay: DelayEstimator::new(setup.mu.0, setup.mu.1, 1.0 / setup.control_hz),
            pending_echo: None,
            streams_acked: [false; 3],
            streams_asked: None,
            next_heartbeat: Duration::ZERO,
            want_armed: false,
            vehicle_armed: None,
            vehicle_mode: None,
            arm_asked: None,
            mode_asked: None,
            seen_armed: false,
            observed: None,
            saturated: false,
            events: Vec::new(),
        }
    }

    fn say(&mut self, severity: MavSeverity, text: impl Into<String>) {
        self.events.push(PlantEvent::Say(severity, text.into()));
    }

    fn command(cmd: MavCmd, p1: f32, p2: f32) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: VEHICLE.0,
            target_component: VEHICLE.1,
            command: cmd,
            param1: p1,
            param2: p2,
            ..Default::default()
        })
    }

    fn on_sample(&mut self, a: &ATTITUDE_DATA) -> Vec<MavMessage> {
        let Some(sample) = self.assembler.sample(a) else {
            return Vec::new();
        };
        let observed = self.assembler.horizontal_observed();
        if self.observed != Some(observed) {
            self.observed = Some(observed);
            self.events.push(PlantEvent::HorizontalObserved(observed));
            if observed {
                self.say(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "ArduSub position source: x, y, depth and heading flown",
                );
            } else {
                self.say(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    "No LOCAL_POSITION_NED from ArduSub: x and y not flown, not certified; depth and heading only",
                );
            }
        }
        let mut out = Vec::new();
        if let Some(echo) = self.pending_echo.take() {
            out.push(contract::echo_message(&echo, 1, 191));
        }
        out.push(contract::state_message(&sample));
        out
    }

    fn on_heartbeat(&mut self, h: &HEARTBEAT_DATA) {
        let armed = h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        if armed {
            self.seen_armed |= self.want_armed;
        } else if self.want_armed && self.seen_armed {
            self.seen_armed = false;
            self.want_armed = false;
            self.say(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "ArduSub disarmed itself",
            );
            self.events.push(PlantEvent::VehicleDisarmed);
        }
        if self.vehicle_mode != Some(h.custom_mode) && h.custom_mode != mode::MANUAL {
            self.say(
                MavSeverity::MAV_SEVERITY_INFO,
                format!(
                    "ArduSub in mode {}: the bridge flies it in MANUAL",
                    h.custom_mode
                ),
            );
        }
        self.vehicle_armed = Some(armed);
        self.vehicle_mode = Some(h.custom_mode);
    }

    fn on_ack(&mut self, a: &COMMAND_ACK_DATA) {
        if a.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
            && a.result == MavResult::MAV_RESULT_ACCEPTED
        {
            // Acks do not say which message: count them in order of asking.
            if let Some(i) = self.streams_acked.iter().position(|a| !a) {
                self.streams_acked[i] = true;
            }
        } else if a.result != MavResult::MAV_RESULT_ACCEPTED {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                format!("ArduSub refused {:?}: {:?}", a.command, a.result),
            );
        }
    }

    /// The MANUAL_CONTROL for a contract command (neutral unless armed), and the TIMESYNC
    /// request that measures its delay.
    fn pilot_input(&mut self, now: Duration, c: &HIL_ACTUATOR_CONTROLS_DATA) -> Vec<MavMessage> {
        let cmd = contract::parse_command(c, &self.model);
        let mut out = self.follow_arming(now, cmd.armed);
        let input = if cmd.armed && self.vehicle_armed == Some(true) {
            let mut force = BodyForce::of_wrench(&self.model.wrench(&cmd.thrusts));
            if self.observed != Some(true) {
                force.x = 0.0;
                force.y = 0.0;
            }
            let inv = self.chain.pilot_for(&force);
            if inv.saturated != self.saturated {
                self.saturated = inv.saturated;
                if inv.saturated {
                    self.say(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        format!(
                            "Force beyond ArduSub's joystick reach (gain {:.2})",
                            self.chain.gains.gain
                        ),
                    );
                }
            }
            inv.input
        } else {
            PilotInput::NEUTRAL
        };
        // The TIMESYNC request first: its arrival is the input's arrival (a vehicle that
        // reads its input in order sees the pilot input no earlier).
        let ts1 = now.as_nanos() as i64 + 1;
        self.delay.sent(ts1, cmd.origin);
        out.push(MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1,
            target_system: VEHICLE.0,
            target_component: VEHICLE.1,
        }));
        out.push(MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
            target: VEHICLE.0,
            x: input.x,
            y: input.y,
            z: input.z,
            r: input.r,
            buttons: 0,
            ..Default::default()
        }));
        // Until ArduSub streams at the control rate the samples are its default rate apart
        // (4 Hz): no echo then, or the held force's age would latch the delay failsafe before
        // the loop has started.
        let streaming = self.streams_acked.iter().all(|a| *a);
        self.pending_echo = streaming
            .then(|| self.delay.estimate(cmd.origin))
            .flatten()
            .map(|e| Echo {
                origin: cmd.origin,
                applied: Stamp(cmd.origin.0 + (e.upper() * 1e6).round() as u64),
            });
        out
    }

    /// Arm, disarm and MANUAL as the bridge wants, asked again each [`RETRY`] until ArduSub's
    /// heartbeat shows it.
    fn follow_arming(&mut self, now: Duration, armed: bool) -> Vec<MavMessage> {
        let mut out = Vec::new();
        if armed != self.want_armed {
            self.want_armed = armed;
            self.arm_asked = None;
            self.seen_armed = false;
        }
        let due = |asked: Option<Duration>| asked.is_none_or(|t| now.saturating_sub(t) >= RETRY);
        if self.want_armed && self.vehicle_mode != Some(mode::MANUAL) && due(self.mode_asked) {
            self.mode_asked = Some(now);
            out.push(Self::command(
                MavCmd::MAV_CMD_DO_SET_MODE,
                MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32,
                mode::MANUAL as f32,
            ));
        }
        if self.vehicle_armed != Some(self.want_armed) && due(self.arm_asked) {
            self.arm_asked = Some(now);
            out.push(Self::command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                if self.want_armed { 1.0 } else { 0.0 },
                0.0,
            ));
        }
        out
    }
}

impl PlantProtocol for ArduSubPlant {
    fn ids(&self) -> (u8, u8) {
        (self.setup.gcs_sysid, GCS_COMPONENT)
    }

    fn on_vehicle(
        &mut self,
        _now: Duration,
        header: &MavHeader,
        msg: &MavMessage,
    ) -> Vec<MavMessage> {
        if (header.system_id as u8, header.component_id) != VEHICLE {
            return Vec::new();
        }
        match msg {
            MavMessage::ATTITUDE(a) => return self.on_sample(a),
            MavMessage::LOCAL_POSITION_NED(p) => self.assembler.position(p),
            MavMessage::SCALED_PRESSURE2(p) => self.assembler.pressure(p),
            MavMessage::HEARTBEAT(h) => self.on_heartbeat(h),
            MavMessage::COMMAND_ACK(a) => self.on_ack(a),
            MavMessage::TIMESYNC(t) if t.tc1 != 0 => self.delay.answered(t.ts1, t.tc1),
            MavMessage::STATUSTEXT(t) => {
                let text = t.text.to_str().unwrap_or("").trim_end_matches('\0');
                self.say(t.severity, format!("ArduSub: {text}"));
            }
            _ => {}
        }
        Vec::new()
    }

    fn on_bridge(&mut self, now: Duration, msg: &MavMessage) -> Vec<MavMessage> {
        match msg {
            MavMessage::HIL_ACTUATOR_CONTROLS(c) => self.pilot_input(now, c),
            // The bridge's answers to contract TIMESYNC requests: ArduSub sends none to us.
            _ => Vec::new(),
        }
    }

    fn tick(&mut self, now: Duration) -> Vec<MavMessage> {
        let mut out = Vec::new();
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + Duration::from_secs(1);
            out.push(crate::link::gcs_heartbeat());
        }
        let asked = self
            .streams_asked
            .is_some_and(|t| now.saturating_sub(t) < RETRY);
        if !asked && self.streams_acked.iter().any(|a| !a) {
            self.streams_asked = Some(now);
            self.streams_acked = [false; 3];
            let interval_us = (1e6 / self.setup.control_hz) as f32;
            for id in STREAMS {
                out.push(Self::command(
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    id as f32,
                    interval_us,
                ));
            }
        }
        out
    }

    fn take_events(&mut self) -> Vec<PlantEvent> {
        std::mem::take(&mut self.events)
    }
}

#[cfg(test)]
mod tests;
