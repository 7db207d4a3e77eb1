//! ArduSub 4.x as rov-sitl emulates it (pure: no clock, no I/O): the messages it answers, the
//! pilot input it takes and the motor outputs it computes, on a simulated clock.
//!
//! What follows ArduSub, and where (ArduPilot sources):
//! - MANUAL_CONTROL only from system SYSID_MYGCS (255 by default) and aimed at SYSID_THISMAV
//!   (`ArduSub/GCS_Mavlink.cpp`, MAVLINK_MSG_ID_MANUAL_CONTROL); it goes through
//!   `transform_manual_control_to_rc_override` and the modes into AP_Motors6DOF
//!   ([`rovbridge_core::ardusub`]);
//! - MANUAL (`mode_manual.cpp`): every channel straight to the motors. STABILIZE
//!   (`mode_stabilize.cpp`): roll and pitch held level, yaw stick a yaw-rate demand and heading
//!   held once the stick is centred for 250 ms; forward, lateral and throttle pass through.
//!   The attitude controller is modelled simply ([`Stabilizer`]): angle P then rate P per axis.
//! - Disarmed: motors at 1500 µs (`AP_Motors6DOF::output_min`).
//! - Pilot-input failsafe (`ArduSub/failsafe.cpp`, `failsafe_pilot_input_check`): no
//!   MANUAL_CONTROL for FS_PILOT_TIMEOUT (3 s) -> "Lost manual control", neutral input, and with
//!   FS_PILOT_INPUT at its default 2 (`ArduSub/Parameters.cpp`: FS_PILOT_INPUT_DISARM) disarmed.
//!   Checked every main loop here; ArduSub's scheduler runs it often enough that the difference
//!   is below the test margins. (ArduSub compiles this check out of its own SITL build,
//!   `#if CONFIG_HAL_BOARD != HAL_BOARD_SITL`; the emulation does what the vehicle does.)
//! - COMMAND_LONG: MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE,
//!   MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE (answered with COMMAND_ACK as
//!   `GCS_Common.cpp` does); SET_MODE; TIMESYNC requests answered with `tc1 = micros * 1000`
//!   (`GCS_MAVLINK::handle_timesync`); PARAM_REQUEST_READ / PARAM_SET for the few parameters
//!   the bridge reads ([`Param`]).
//! - Modes that need a position estimate (GUIDED, POSHOLD, AUTO, CIRCLE) are refused without
//!   one (no DVL simulated), as `Mode::requires_GPS` makes ArduSub refuse them.

// Ground stations still send SET_MODE, and ArduSub obeys it: accepting it is the point.
#![allow(deprecated)]

use crate::ardusub_telemetry::{Stream, Streams};
use mavlink::dialects::common::*;
use nalgebra::DVector;
use rovbridge_core::ardusub::{
    mode, AxisInputs, Chain, PilotInput, RcOverride, PILOT_INPUT_FAILSAFE_DISARM,
    PILOT_INPUT_TIMEOUT_S,
};
use rovbridge_core::control::StateSample;

/// Nanoseconds of simulated time.
pub type Nanos = u64;

/// ArduSub's main loop period: 400 Hz (`ArduSub/Sub.cpp`, the scheduler's loop rate).
pub const LOOP_NS: Nanos = 2_500_000;

/// The parameters the emulation answers for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Param {
    /// Its name.
    pub name: &'static str,
    /// Its value.
    pub value: f32,
}

/// What to emulate: a stock BlueROV2 unless told otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArduSubSetup {
    /// SYSID_MYGCS: the only system whose MANUAL_CONTROL counts.
    pub my_gcs: u8,
    /// A position source (a DVL through BlueOS): LOCAL_POSITION_NED is sent.
    pub dvl: bool,
}

impl Default for ArduSubSetup {
    fn default() -> Self {
        Self {
            my_gcs: 255,
            dvl: true,
        }
    }
}

/// STABILIZE's attitude controller, modelled as angle P -> rate P per axis, with ArduSub's
/// default P gains (`libraries/AC_AttitudeControl/AC_AttitudeControl_Sub.h`, ArduPilot 4.x):
/// ATC_ANG_RLL_P / PIT_P / YAW_P = AC_ATC_SUB_ANGLE_P = 6.0 (Sub's own, above the base
/// AC_ATTITUDE_CONTROL_ANGLE_P 4.5 of `AC_AttitudeControl.h`), ATC_RAT_RLL_P / PIT_P =
/// AC_ATC_SUB_RATE_RP_P = 0.135, ATC_RAT_YAW_P = AC_ATC_SUB_RATE_YAW_P = 0.180. Left out, so a
/// simple model and not a copy: the rate I terms (RP 0.090, IMAX 0.444; yaw 0.018, IMAX 0.222),
/// the rate D term (RP 0.0036; yaw 0), the rate filters (RP 30 Hz, yaw 5 Hz), feed-forward and
/// input shaping. The bridge flies ArduSub in MANUAL, so nothing it certifies rests on these.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stabilizer {
    /// Angle P (1/s) on roll, pitch, yaw.
    pub angle_p: [f64; 3],
    /// Rate P (motor input per rad/s) on roll, pitch, yaw.
    pub rate_p: [f64; 3],
    /// Yaw rate at full stick (rad/s): 4500 cd x ACRO_YAW_P 4.5 / 100 = 202.5 deg/s.
    pub max_yaw_rate: f64,
}

impl Default for Stabilizer {
    fn default() -> Self {
        Self {
            angle_p: [6.0, 6.0, 6.0],
            rate_p: [0.135, 0.135, 0.18],
            max_yaw_rate: 202.5_f64.to_radians(),
        }
    }
}

/// Something the emulation did that a test or the log wants to know.
#[derive(Debug, Clone, PartialEq)]
pub enum Happening {
    /// The pilot-input failsafe went off: neutral input from now on.
    LostManualControl,
    /// A MANUAL_CONTROL from a system other than SYSID_MYGCS was ignored.
    IgnoredPilot {
        /// The sender.
        sysid: u8,
    },
}

/// The emulated autopilot.
pub struct ArduSub {
    setup: ArduSubSetup,
    chain: Chain,
    stabilizer: Stabilizer,
    armed: bool,
    mode: u32,
    pilot: PilotInput,
    last_pilot: Option<Nanos>,
    pilot_failsafe: bool,
    /// FS_PILOT_INPUT: what the pilot-input failsafe does (2, its default: disarm too).
    fs_pilot_input: u8,
    /// STABILIZE's held heading (rad) and when the yaw stick was last off centre.
    heading: Option<f64>,
    last_yaw_input: Nanos,
    streams: Streams,
    outbox: Vec<MavMessage>,
    happenings: Vec<Happening>,
}

impl ArduSub {
    /// A disarmed ArduSub in MANUAL (`Sub::init_joystick` sets MANUAL at boot).
    pub fn new(setup: ArduSubSetup, chain: Chain) -> Self {
        Self {
            setup,
            chain,
            stabilizer: Stabilizer::default(),
            armed: false,
            mode: mode::MANUAL,
            pilot: PilotInput::NEUTRAL,
            last_pilot: None,
            pilot_failsafe: false,
            fs_pilot_input: PILOT_INPUT_FAILSAFE_DISARM,
            heading: None,
            last_yaw_input: 0,
            streams: Streams::new(setup.dvl),
            outbox: Vec::new(),
            happenings: Vec::new(),
        }
    }

    /// Whether the motors are armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// The flight mode number.
    pub fn mode(&self) -> u32 {
        self.mode
    }

    /// The pilot input in force.
    pub fn pilot(&self) -> PilotInput {
        self.pilot
    }

    /// Takes what happened since the last call.
    pub fn take_happenings(&mut self) -> Vec<Happening> {
        std::mem::take(&mut self.happenings)
    }

    /// Takes the replies waiting to be sent.
    pub fn take_outbox(&mut self) -> Vec<MavMessage> {
        std::mem::take(&mut self.outbox)
    }

    /// The parameters answered for.
    pub fn params(&self) -> [Param; 6] {
        [
            Param {
                name: "SYSID_THISMAV",
                value: 1.0,
            },
            Param {
                name: "SYSID_MYGCS",
                value: f32::from(self.setup.my_gcs),
            },
            Param {
                name: "JS_GAIN_DEFAULT",
                value: self.chain.gains.gain as f32,
            },
            Param {
                name: "FS_PILOT_TIMEOUT",
                value: PILOT_INPUT_TIMEOUT_S as f32,
            },
            Param {
                name: "FS_PILOT_INPUT",
                value: f32::from(self.fs_pilot_input),
            },
            Param {
                name: "FRAME_CONFIG",
                value: 1.0,
            },
        ]
    }

    /// Handles a message delivered at `now` from system `sysid`.
    pub fn handle(&mut self, now: Nanos, sysid: u8, msg: &MavMessage) {
        match msg {
            MavMessage::MANUAL_CONTROL(m) => {
                if sysid != self.setup.my_gcs {
                    self.happenings.push(Happening::IgnoredPilot { sysid });
                    return;
                }
                if m.target != 1 {
                    return;
                }
                self.pilot = PilotInput {
                    x: m.x,
                    y: m.y,
                    z: m.z,
                    r: m.r,
                };
                self.last_pilot = Some(now);
                self.pilot_failsafe = false;
            }
            MavMessage::COMMAND_LONG(c) if c.target_system == 1 || c.target_system == 0 => {
                let result = self.command(now, c);
                self.outbox.push(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                    command: c.command,
                    result,
                    target_system: sysid,
                    target_component: 0,
                    ..Default::default()
                }));
            }
            MavMessage::SET_MODE(m) if m.target_system == 1 => {
                let _ = self.set_mode(m.custom_mode);
            }
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => {
                self.outbox.push(MavMessage::TIMESYNC(TIMESYNC_DATA {
                    tc1: (now / 1000).saturating_mul(1000) as i64,
                    ts1: t.ts1,
                    target_system: sysid,
                    target_component: 0,
                }));
            }
            MavMessage::PARAM_REQUEST_READ(r) if r.target_system == 1 => {
                let name = r.param_id.to_str().unwrap_or("").to_string();
                let params = self.params();
                let found = params.iter().enumerate().find(|(i, p)| {
                    p.name == name || (r.param_index >= 0 && *i as i16 == r.param_index)
                });
                if let Some((i, p)) = found {
                    let mut id = [0u8; 16];
                    id[..p.name.len()].copy_from_slice(p.name.as_bytes());
                    self.outbox.push(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                        param_value: p.value,
                        param_count: params.len() as u16,
                        param_index: i as u16,
                        param_id: id.into(),
                        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
                    }));
                }
            }
            _ => {}
        }
    }

    fn command(&mut self, now: Nanos, c: &COMMAND_LONG_DATA) -> MavResult {
        match c.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                self.armed = c.param1 > 0.5;
                if self.armed {
                    // Arming holds the heading it is armed at (mode_stabilize.cpp's init).
                    self.heading = None;
                    self.last_yaw_input = now;
                }
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_DO_SET_MODE => self.set_mode(c.param2 as u32),
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let interval_us = c.param2;
                match Stream::from_id(c.param1 as u32) {
                    Some(s) => {
                        self.streams.set_interval(s, interval_us, now);
                        MavResult::MAV_RESULT_ACCEPTED
                    }
                    None => MavResult::MAV_RESULT_FAILED,
                }
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    fn set_mode(&mut self, n: u32) -> MavResult {
        if !mode::exists(n) {
            return MavResult::MAV_RESULT_UNSUPPORTED;
        }
        let needs_position = matches!(n, mode::GUIDED | mode::POSHOLD | mode::AUTO | mode::CIRCLE);
        if needs_position && !self.setup.dvl {
            return MavResult::MAV_RESULT_FAILED;
        }
        if n != self.mode {
            self.mode = n;
            self.heading = None;
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// One main-loop iteration at `now` on the vehicle's true state: the pilot-input failsafe,
    /// then the motor thrusts (N) for the mode. Telemetry due goes to the outbox.
    pub fn run(&mut self, now: Nanos, state: &StateSample) -> DVector<f64> {
        self.check_pilot_input(now);
        let thrusts = if self.armed {
            let rc = RcOverride::from_pilot(&self.pilot, &self.chain.gains);
            let mut axes = AxisInputs::manual(&rc);
            if self.mode == mode::STABILIZE {
                self.stabilize(now, state, &mut axes);
            }
            self.chain.thrusts(&axes)
        } else {
            DVector::zeros(6)
        };
        let status = self.status();
        self.outbox.extend(self.streams.due(now, state, &status));
        thrusts
    }

    fn status(&self) -> crate::ardusub_telemetry::Status {
        crate::ardusub_telemetry::Status {
            armed: self.armed,
            mode: self.mode,
            failsafe: self.pilot_failsafe,
        }
    }

    fn check_pilot_input(&mut self, now: Nanos) {
        let Some(last) = self.last_pilot else {
            return;
        };
        let timeout = (PILOT_INPUT_TIMEOUT_S * 1e9) as Nanos;
        if self.pilot_failsafe || now.saturating_sub(last) <= timeout {
            return;
        }
        self.pilot_failsafe = true;
        self.pilot = PilotInput::NEUTRAL;
        self.happenings.push(Happening::LostManualControl);
        self.outbox.push(statustext(
            MavSeverity::MAV_SEVERITY_CRITICAL,
            "Lost manual control",
        ));
        if self.fs_pilot_input == PILOT_INPUT_FAILSAFE_DISARM {
            self.armed = false;
        }
    }

    /// STABILIZE's attitude hold (see [`Stabilizer`]): roll and pitch to level, yaw to the
    /// stick's rate or the held heading.
    fn stabilize(&mut self, now: Nanos, state: &StateSample, axes: &mut AxisInputs) {
        let s = self.stabilizer;
        let (roll, pitch, yaw) = (state.eta[3], state.eta[4], state.eta[5]);
        let (p, q, r) = (state.nu[3], state.nu[4], state.nu[5]);
        axes.roll = (s.rate_p[0] * (s.angle_p[0] * -roll - p)).clamp(-1.0, 1.0);
        axes.pitch = (s.rate_p[1] * (s.angle_p[1] * -pitch - q)).clamp(-1.0, 1.0);
        // The yaw stick (with its 40 µs dead zone scaled by the gain) is a rate demand.
        let dz = 40.0 * self.chain.gains.gain / 400.0;
        let stick = if axes.yaw.abs() > dz { axes.yaw } else { 0.0 };
        let rate = if stick != 0.0 {
            self.last_yaw_input = now;
            self.heading = None;
            stick * s.max_yaw_rate
        } else if now < self.last_yaw_input + 250_000_000 {
            self.heading = None;
            0.0
        } else {
            let held = *self.heading.get_or_insert(yaw);
            s.angle_p[2] * rovbridge_core::model::wrap_angle(held - yaw)
        };
        axes.yaw = (s.rate_p[2] * (rate - r)).clamp(-1.0, 1.0);
    }
}

/// A STATUSTEXT as ArduPilot sends it.
pub fn statustext(severity: MavSeverity, text: &str) -> MavMessage {
    let mut t = [0u8; 50];
    let n = text.len().min(50);
    t[..n].copy_from_slice(&text.as_bytes()[..n]);
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: t.into(),
        ..Default::default()
    })
}

#[cfg(test)]
#[path = "ardusub_tests.rs"]
mod tests;
