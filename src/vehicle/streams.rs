//! Telemetry towards the ground station: what each message id carries, the default rates (close
//! to ArduSub's), REQUEST_DATA_STREAM groups, and the one-off messages REQUEST_MESSAGE asks for.
//!
//! [`Vehicle::build`] is the one place that knows how to produce a message id; streams, requests
//! and GET_MESSAGE_INTERVAL all ask it.

use super::{ids, Dest, Vehicle};
use mavlink::dialects::common::*;
use nalgebra::Vector3;
use rovbridge_core::ardusub::messages;

/// Water density (kg/m^3) and gravity (m/s^2) for the depth-to-pressure conversion.
const RHO_G: f64 = 1025.0 * 9.80665;
/// Sea-level air pressure on the surface (hPa).
const SURFACE_HPA: f64 = 1013.25;

/// Message ids of one REQUEST_DATA_STREAM group (ArduSub's grouping, where this endpoint has
/// the message).
pub fn group(stream: MavDataStream) -> &'static [u32] {
    use MavDataStream::*;
    match stream {
        MAV_DATA_STREAM_ALL => &[
            ids::SCALED_PRESSURE,
            ids::SCALED_PRESSURE2,
            ids::GPS_RAW_INT,
            ids::BATTERY_STATUS,
            ids::SYS_STATUS,
            ids::MISSION_CURRENT,
            ids::NAV_CONTROLLER_OUTPUT,
            ids::EXTENDED_SYS_STATE,
            ids::SERVO_OUTPUT_RAW,
            ids::LOCAL_POSITION_NED,
            ids::GLOBAL_POSITION_INT,
            ids::ATTITUDE,
            ids::VFR_HUD,
            ids::SYSTEM_TIME,
        ],
        MAV_DATA_STREAM_RAW_SENSORS => &[ids::SCALED_PRESSURE, ids::SCALED_PRESSURE2],
        MAV_DATA_STREAM_EXTENDED_STATUS => &[
            ids::SYS_STATUS,
            ids::GPS_RAW_INT,
            ids::MISSION_CURRENT,
            ids::NAV_CONTROLLER_OUTPUT,
            ids::EXTENDED_SYS_STATE,
        ],
        MAV_DATA_STREAM_RC_CHANNELS => &[ids::SERVO_OUTPUT_RAW],
        MAV_DATA_STREAM_POSITION => &[ids::LOCAL_POSITION_NED, ids::GLOBAL_POSITION_INT],
        MAV_DATA_STREAM_EXTRA1 => &[ids::ATTITUDE],
        MAV_DATA_STREAM_EXTRA2 => &[ids::VFR_HUD],
        MAV_DATA_STREAM_EXTRA3 => &[ids::SYSTEM_TIME, ids::BATTERY_STATUS],
        _ => &[],
    }
}

impl Vehicle {
    /// Sets every stream to its rate from `[streams]` (SR0_* parameters).
    pub(super) fn apply_stream_rates(&mut self) {
        let s = self.params.streams.clone();
        let now = self.now;
        for (id, hz) in [
            (ids::HEARTBEAT, 1.0),
            (ids::TIMESYNC, 1.0),
            (ids::SYSTEM_TIME, 1.0),
            (ids::ATTITUDE, s.attitude_hz),
            (ids::VFR_HUD, s.attitude_hz),
            (ids::LOCAL_POSITION_NED, s.position_hz),
            (ids::GLOBAL_POSITION_INT, s.position_hz),
            (ids::SYS_STATUS, s.status_hz),
            (ids::MISSION_CURRENT, s.status_hz),
            (ids::NAV_CONTROLLER_OUTPUT, s.status_hz),
            (ids::EXTENDED_SYS_STATE, s.status_hz),
            (ids::SCALED_PRESSURE, s.status_hz),
            (ids::SCALED_PRESSURE2, s.status_hz),
            (ids::BATTERY_STATUS, s.status_hz),
            (ids::GPS_RAW_INT, s.status_hz),
            (ids::SERVO_OUTPUT_RAW, s.status_hz),
            (ids::POSITION_TARGET_LOCAL_NED, s.target_hz),
            (ids::POSITION_TARGET_GLOBAL_INT, s.target_hz),
            (ids::NAMED_VALUE_FLOAT, s.delay_hz),
        ] {
            self.scheduler.set_rate(id, hz, now);
        }
    }

    /// REQUEST_DATA_STREAM: sets (or stops) the rate of a group of messages.
    pub(super) fn handle_request_data_stream(&mut self, m: &REQUEST_DATA_STREAM_DATA) {
        if !super::for_us_system(m.target_system) {
            return;
        }
        let hz = if m.start_stop == 0 {
            0.0
        } else {
            f64::from(m.req_message_rate).min(100.0)
        };
        let now = self.now;
        for &id in group(m.req_stream_id) {
            self.scheduler.set_rate(id, hz, now);
        }
    }

    pub(super) fn emit_stream(&mut self, id: u32) {
        for m in self.build(id).unwrap_or_default() {
            if id == ids::HEARTBEAT {
                self.send(Dest::Plant, m.clone());
            }
            self.send(Dest::Gcs, m);
        }
    }

    /// The messages for id `id` now: `None` if this endpoint never produces it, an empty list
    /// if it has nothing to say yet (no state, no origin, no target).
    pub(super) fn build(&self, id: u32) -> Option<Vec<MavMessage>> {
        let t = self.time_boot_ms();
        let state = self.latest.map(|l| l.sample);
        let one = |m: MavMessage| vec![m];
        Some(match id {
            ids::HEARTBEAT => one(self.heartbeat()),
            ids::SYS_STATUS => one(self.sys_status()),
            ids::TIMESYNC => one(MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 0,
                ts1: self.now.as_nanos() as i64,
                target_system: 0,
                target_component: 0,
            })),
            ids::SYSTEM_TIME => one(MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                time_unix_usec: self
                    .unix_epoch
                    .map(|e| (e + self.now).as_micros() as u64)
                    .unwrap_or(0),
                time_boot_ms: t,
            })),
            ids::ATTITUDE => state
                .map(|s| messages::attitude(t, &s))
                .into_iter()
                .collect(),
            ids::LOCAL_POSITION_NED => state
                .map(|s| messages::local_position_ned(t, &s))
                .into_iter()
                .collect(),
            ids::GLOBAL_POSITION_INT => match (state, self.origin) {
                (Some(s), Some(o)) => {
                    let (e, v) = (s.eta, s.eta_dot());
                    let (lat, lon, alt) = o.to_global_int(&Vector3::new(e[0], e[1], e[2]));
                    one(MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                        time_boot_ms: t,
                        lat,
                        lon,
                        alt,
                        relative_alt: (-e[2] * 1e3).round() as i32,
                        vx: cm_s(v[0]),
                        vy: cm_s(v[1]),
                        vz: cm_s(v[2]),
                        hdg: heading_cdeg(e[5]),
                    }))
                }
                _ => vec![],
            },
            ids::SCALED_PRESSURE => state
                .map(|s| {
                    MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
                        time_boot_ms: t,
                        press_abs: (SURFACE_HPA + RHO_G * s.eta[2].max(0.0) / 100.0) as f32,
                        press_diff: 0.0,
                        // The water's temperature from the vehicle's depth sensor, 0 (the
                        // field has no "unknown") until it reports one.
                        temperature: self
                            .water()
                            .map_or(0, |w| (w.temperature * 100.0).round() as i16),
                        temperature_press_diff: 0,
                    })
                })
                .into_iter()
                .collect(),
            ids::SCALED_PRESSURE2 => self.scaled_pressure2(),
            ids::BATTERY_STATUS => self.battery_status(),
            ids::GPS_RAW_INT => one(self.gps_raw_int()),
            ids::SERVO_OUTPUT_RAW => one(self.servo_output_raw()),
            ids::VFR_HUD => state
                .map(|s| {
                    let v = s.eta_dot();
                    let speed = v[0].hypot(v[1]) as f32;
                    MavMessage::VFR_HUD(VFR_HUD_DATA {
                        airspeed: speed,
                        groundspeed: speed,
                        alt: -s.eta[2] as f32,
                        climb: -v[2] as f32,
                        heading: (heading_cdeg(s.eta[5]) / 100) as i16,
                        throttle: 0,
                    })
                })
                .into_iter()
                .collect(),
            ids::NAV_CONTROLLER_OUTPUT => match (state, self.acceptance.target()) {
                (Some(s), Some(tg)) => {
                    let here = Vector3::new(s.eta[0], s.eta[1], s.eta[2]);
                    let d = tg.position - here;
                    one(MavMessage::NAV_CONTROLLER_OUTPUT(
                        NAV_CONTROLLER_OUTPUT_DATA {
                            nav_roll: 0.0,
                            nav_pitch: 0.0,
                            alt_error: (s.eta[2] - tg.position.z) as f32,
                            aspd_error: 0.0,
                            xtrack_error: 0.0,
                            nav_bearing: (heading_cdeg(tg.yaw) / 100) as i16,
                            target_bearing: (heading_cdeg(d.y.atan2(d.x)) / 100) as i16,
                            wp_dist: d.norm().round().min(f64::from(u16::MAX)) as u16,
                        },
                    ))
                }
                _ => vec![],
            },
            ids::EXTENDED_SYS_STATE => {
                one(MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                    vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                    landed_state: if self.armed {
                        MavLandedState::MAV_LANDED_STATE_IN_AIR
                    } else {
                        MavLandedState::MAV_LANDED_STATE_ON_GROUND
                    },
                }))
            }
            ids::MISSION_CURRENT => one(self.mission_current()),
            ids::GPS_GLOBAL_ORIGIN => self
                .origin
                .map(|o| {
                    MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
                        latitude: (o.lat * 1e7).round() as i32,
                        longitude: (o.lon * 1e7).round() as i32,
                        altitude: (o.alt * 1e3).round() as i32,
                        time_usec: 0,
                    })
                })
                .into_iter()
                .collect(),
            // Home is a place on the globe: nothing to send before there is an origin (QGC
            // and MAVSDK would put a home at 0 N 0 E on the map).
            ids::HOME_POSITION => self
                .home
                .zip(self.origin)
                .map(|(h, o)| {
                    let (latitude, longitude, altitude) = o.to_global_int(&h);
                    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                        latitude,
                        longitude,
                        altitude,
                        x: h.x as f32,
                        y: h.y as f32,
                        z: h.z as f32,
                        q: [1.0, 0.0, 0.0, 0.0],
                        ..Default::default()
                    })
                })
                .into_iter()
                .collect(),
            ids::POSITION_TARGET_LOCAL_NED => self.local_echo().into_iter().collect(),
            ids::POSITION_TARGET_GLOBAL_INT => self.global_echo().into_iter().collect(),
            ids::AUTOPILOT_VERSION => one(autopilot_version(&self.params.vehicle.name)),
            ids::PROTOCOL_VERSION => one(MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
                version: 200,
                min_version: 100,
                max_version: 200,
                ..Default::default()
            })),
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
                if let Some(u) = self.cert_use {
                    figures.push(("CERT_USE", u as f32));
                }
                // ArduSub's joystick gain, which QGC's Sub instruments show
                // (`ArduSub/GCS_MAVLink_Sub.cpp` send_info, ArduSubFirmwarePlugin).
                figures.push(("PilotGain", self.joystick_gain() as f32));
                figures
                    .into_iter()
                    .map(|(name, value)| {
                        MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                            time_boot_ms: t,
                            value,
                            name: name.into(),
                        })
                    })
                    .collect()
            }
            _ => return None,
        })
    }

    /// Echoes the active target at once: POSITION_TARGET_LOCAL_NED, and _GLOBAL_INT with an
    /// origin.
    pub(super) fn echo_target(&mut self) {
        for m in self.local_echo().into_iter().chain(self.global_echo()) {
            self.send(Dest::Gcs, m);
        }
    }

    fn local_echo(&self) -> Option<MavMessage> {
        let tg = self.acceptance.target()?;
        Some(MavMessage::POSITION_TARGET_LOCAL_NED(
            POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: self.time_boot_ms(),
                x: tg.position.x as f32,
                y: tg.position.y as f32,
                z: tg.position.z as f32,
                yaw: tg.yaw as f32,
                type_mask: PositionTargetTypemask::from_bits_truncate(0x09F8),
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                ..Default::default()
            },
        ))
    }

    fn global_echo(&self) -> Option<MavMessage> {
        let (tg, o) = (self.acceptance.target()?, self.origin?);
        let (lat_int, lon_int, _) = o.to_global_int(&tg.position);
        Some(MavMessage::POSITION_TARGET_GLOBAL_INT(
            POSITION_TARGET_GLOBAL_INT_DATA {
                time_boot_ms: self.time_boot_ms(),
                lat_int,
                lon_int,
                alt: -tg.position.z as f32,
                yaw: tg.yaw as f32,
                type_mask: PositionTargetTypemask::from_bits_truncate(0x09F8),
                coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                ..Default::default()
            },
        ))
    }

    /// SERVO_OUTPUT_RAW: each thruster's last commanded force as a bidirectional ESC's PWM
    /// (1500 us neutral, +-400 us at the thruster's forward/reverse limit).
    fn servo_output_raw(&self) -> MavMessage {
        let mut pwm = [0u16; 16];
        let thrusts = self.last_command.as_ref().map(|c| c.thrusts.clone());
        for (i, th) in self.params.thrusters.iter().enumerate().take(16) {
            let f = thrusts
                .as_ref()
                .and_then(|t| t.get(i).copied())
                .unwrap_or(0.0);
            let frac = if f >= 0.0 {
                f / th.max_forward
            } else if th.max_reverse > 0.0 {
                f / th.max_reverse
            } else {
                0.0
            };
            pwm[i] = (1500.0 + 400.0 * frac.clamp(-1.0, 1.0)).round() as u16;
        }
        MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
            time_usec: (self.now.as_micros() & 0xFFFF_FFFF) as u32,
            servo1_raw: pwm[0],
            servo2_raw: pwm[1],
            servo3_raw: pwm[2],
            servo4_raw: pwm[3],
            servo5_raw: pwm[4],
            servo6_raw: pwm[5],
            servo7_raw: pwm[6],
            servo8_raw: pwm[7],
            port: 0,
            servo9_raw: pwm[8],
            servo10_raw: pwm[9],
            servo11_raw: pwm[10],
            servo12_raw: pwm[11],
            servo13_raw: pwm[12],
            servo14_raw: pwm[13],
            servo15_raw: pwm[14],
            servo16_raw: pwm[15],
        })
    }

    pub(super) fn heartbeat(&self) -> MavMessage {
        messages::heartbeat(self.mode.custom_mode(), self.armed, self.in_failsafe())
    }
}

fn cm_s(v: f64) -> i16 {
    (v * 100.0)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// Heading in centidegrees, 0..35999.
pub(super) fn heading_cdeg(yaw: f64) -> u16 {
    let d = yaw.to_degrees().rem_euclid(360.0);
    ((d * 100.0).round() as u32 % 36000) as u16
}

/// AUTOPILOT_VERSION with the capabilities this endpoint really has. No FTP bit: file transfer
/// is answered (with NAKs) but no file is served.
fn autopilot_version(vehicle_name: &str) -> MavMessage {
    use MavProtocolCapability as C;
    let caps = C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | C::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | C::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT;
    let v = env!("CARGO_PKG_VERSION")
        .split('.')
        .map(|x| x.parse::<u32>().unwrap_or(0))
        .collect::<Vec<_>>();
    // ArduPilot packs major.minor.patch.type into one u32; type 255 = official release.
    let sw = (v[0] << 24)
        | (v.get(1).copied().unwrap_or(0) << 16)
        | (v.get(2).copied().unwrap_or(0) << 8)
        | 255;
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: caps,
        flight_sw_version: sw,
        uid: vehicle_uid(vehicle_name),
        ..Default::default()
    })
}

/// A stable 64-bit id for the vehicle (AUTOPILOT_VERSION uid; ArduPilot uses the board's
/// serial number): FNV-1a of the parameter file's vehicle name, the same on every start, never 0
/// (which means "no uid").
fn vehicle_uid(name: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in "rovbridge/".bytes().chain(name.bytes()) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h.max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uid_is_stable_and_names_the_vehicle() {
        assert_eq!(vehicle_uid("BlueROV2"), vehicle_uid("BlueROV2"));
        assert_ne!(vehicle_uid("BlueROV2"), vehicle_uid("BlueROV2 Heavy"));
        assert_ne!(vehicle_uid("BlueROV2"), 0);
    }

    #[test]
    fn headings_wrap_into_range() {
        assert_eq!(heading_cdeg(0.0), 0);
        assert_eq!(heading_cdeg(-std::f64::consts::FRAC_PI_2), 27000);
        assert_eq!(heading_cdeg(std::f64::consts::PI), 18000);
        assert_eq!(heading_cdeg(-1e-9), 0);
    }

    #[test]
    fn all_holds_every_group() {
        use MavDataStream::*;
        for s in [
            MAV_DATA_STREAM_RAW_SENSORS,
            MAV_DATA_STREAM_EXTENDED_STATUS,
            MAV_DATA_STREAM_RC_CHANNELS,
            MAV_DATA_STREAM_POSITION,
            MAV_DATA_STREAM_EXTRA1,
            MAV_DATA_STREAM_EXTRA2,
            MAV_DATA_STREAM_EXTRA3,
        ] {
            assert!(!group(s).is_empty());
            for id in group(s) {
                assert!(group(MAV_DATA_STREAM_ALL).contains(id), "{id}");
            }
        }
    }
}
