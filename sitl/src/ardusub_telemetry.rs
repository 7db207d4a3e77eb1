//! The telemetry streams of the emulated ArduSub (pure): which messages, how often, and what
//! they carry. Rates follow MAV_CMD_SET_MESSAGE_INTERVAL (interval in µs; -1 stops a stream,
//! 0 restores its default), as `GCS_MAVLINK::set_message_interval` does; streams run on the
//! 400 Hz main loop, so an interval is met to within one loop.
//!
//! Contents (ArduPilot `GCS_Common.cpp`): ATTITUDE (Euler angles and body rates from the AHRS),
//! LOCAL_POSITION_NED (EKF position and NED velocity; only with a position source, here a
//! simulated DVL), SCALED_PRESSURE2 (the external Bar30 on a BlueROV2: absolute pressure in
//! hPa, from depth with fresh water's density), SYS_STATUS and BATTERY_STATUS (a 4S pack at
//! 16 V). HEARTBEAT is sent at 1 Hz whatever is asked. Messages due together leave together,
//! ATTITUDE last: it is the state sample the bridge answers.

use mavlink::dialects::common::*;
use rovbridge_core::ardusub::{messages, GRAVITY, SURFACE_PRESSURE, WATER_DENSITY};
use rovbridge_core::control::StateSample;

/// Nanoseconds of simulated time.
type Nanos = u64;

/// The streams the emulation can send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// SYS_STATUS (id 1).
    SysStatus,
    /// ATTITUDE (id 30).
    Attitude,
    /// LOCAL_POSITION_NED (id 32).
    LocalPosition,
    /// SCALED_PRESSURE2 (id 137).
    Pressure2,
    /// BATTERY_STATUS (id 147).
    Battery,
}

const ALL: [Stream; 5] = [
    Stream::SysStatus,
    Stream::LocalPosition,
    Stream::Pressure2,
    Stream::Battery,
    Stream::Attitude,
];

impl Stream {
    /// The stream of a MAVLink message id.
    pub fn from_id(id: u32) -> Option<Self> {
        Some(match id {
            1 => Self::SysStatus,
            30 => Self::Attitude,
            32 => Self::LocalPosition,
            137 => Self::Pressure2,
            147 => Self::Battery,
            _ => return None,
        })
    }

    /// Default interval (ns) before any request: 4 Hz (the emulation's SRn_* rates), SYS_STATUS
    /// and BATTERY_STATUS 1 Hz.
    fn default_interval(self) -> Option<Nanos> {
        Some(match self {
            Self::SysStatus | Self::Battery => 1_000_000_000,
            _ => 250_000_000,
        })
    }

    fn index(self) -> usize {
        ALL.iter().position(|&s| s == self).unwrap_or(0)
    }
}

/// What the streams report of the autopilot itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status {
    /// Motors armed.
    pub armed: bool,
    /// Flight mode number.
    pub mode: u32,
    /// A failsafe is active.
    pub failsafe: bool,
}

/// The stream schedule.
#[derive(Debug, Clone)]
pub struct Streams {
    interval: [Option<Nanos>; 5],
    next: [Nanos; 5],
    next_heartbeat: Nanos,
    dvl: bool,
}

impl Streams {
    /// Default rates; LOCAL_POSITION_NED only with a DVL.
    pub fn new(dvl: bool) -> Self {
        Self {
            interval: ALL.map(Stream::default_interval),
            next: [0; 5],
            next_heartbeat: 0,
            dvl,
        }
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: `interval_us` -1 stops, 0 restores the default.
    pub fn set_interval(&mut self, s: Stream, interval_us: f32, now: Nanos) {
        let i = s.index();
        self.interval[i] = if interval_us < 0.0 {
            None
        } else if interval_us == 0.0 {
            s.default_interval()
        } else {
            Some((f64::from(interval_us) * 1e3) as Nanos)
        };
        self.next[i] = now;
    }

    /// The messages due at `now`, ATTITUDE last.
    pub fn due(&mut self, now: Nanos, state: &StateSample, status: &Status) -> Vec<MavMessage> {
        let mut out = Vec::new();
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + 1_000_000_000;
            out.push(heartbeat(status));
        }
        for s in ALL {
            let i = s.index();
            let Some(interval) = self.interval[i] else {
                continue;
            };
            if now < self.next[i] {
                continue;
            }
            // The next one an interval after this one was due (no drift), never in the past.
            self.next[i] = (self.next[i] + interval).max(now + 1);
            if let Some(m) = self.message(s, now, state, status) {
                out.push(m);
            }
        }
        out
    }

    fn message(
        &self,
        s: Stream,
        now: Nanos,
        state: &StateSample,
        status: &Status,
    ) -> Option<MavMessage> {
        let time_boot_ms = (now / 1_000_000) as u32;
        let e = &state.eta;
        Some(match s {
            Stream::Attitude => messages::attitude(time_boot_ms, state),
            Stream::LocalPosition if self.dvl => messages::local_position_ned(time_boot_ms, state),
            Stream::LocalPosition => return None,
            Stream::Pressure2 => MavMessage::SCALED_PRESSURE2(SCALED_PRESSURE2_DATA {
                time_boot_ms,
                press_abs: (pressure_at(e[2]) / 100.0) as f32,
                press_diff: 0.0,
                temperature: 1500,
                ..Default::default()
            }),
            Stream::SysStatus => {
                let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
                    | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                    | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE;
                MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                    onboard_control_sensors_present: sensors,
                    onboard_control_sensors_enabled: sensors,
                    onboard_control_sensors_health: sensors,
                    voltage_battery: 16_000,
                    current_battery: if status.armed { 500 } else { 50 },
                    battery_remaining: 90,
                    ..Default::default()
                })
            }
            Stream::Battery => {
                let mut voltages = [u16::MAX; 10];
                voltages[0] = 16_000;
                MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
                    voltages,
                    current_battery: if status.armed { 500 } else { 50 },
                    battery_remaining: 90,
                    temperature: i16::MAX,
                    ..Default::default()
                })
            }
        })
    }
}

/// Absolute pressure (Pa) at depth `z` (m, down positive; the atmosphere above the surface).
pub fn pressure_at(z: f64) -> f64 {
    SURFACE_PRESSURE + WATER_DENSITY * GRAVITY * z.max(0.0)
}

/// ArduSub's HEARTBEAT ([`messages::heartbeat`]).
pub fn heartbeat(status: &Status) -> MavMessage {
    messages::heartbeat(status.mode, status.armed, status.failsafe)
}
