//! COMMAND_LONG / COMMAND_INT handling with ArduPilot's COMMAND_ACK meanings: UNSUPPORTED for
//! unknown commands, DENIED for bad parameters or a refused precondition, FAILED when a valid
//! command could not be carried out.

// Ground stations still send superseded forms (SET_MODE, BODY_NED frames, old requests):
// accepting them is the point, so their deprecation is expected here.
#![allow(deprecated)]

use super::{Dest, Vehicle, COMPONENT_ID, SYSTEM_ID};
use mavlink::dialects::common::*;
use mavlink::MavHeader;

/// The parameters of a command, from either form.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CommandArgs {
    pub command: MavCmd,
    pub params: [f32; 7],
}

/// Force-arm magic number (ArduPilot).
const FORCE_ARM: f32 = 21196.0;

impl Vehicle {
    pub(super) fn handle_command_long(&mut self, header: &MavHeader, c: &COMMAND_LONG_DATA) {
        if !for_us(c.target_system, c.target_component) {
            return;
        }
        let args = CommandArgs {
            command: c.command,
            params: [
                c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
            ],
        };
        self.run_command(header, args);
    }

    pub(super) fn handle_command_int(&mut self, header: &MavHeader, c: &COMMAND_INT_DATA) {
        if !for_us(c.target_system, c.target_component) {
            return;
        }
        let args = CommandArgs {
            command: c.command,
            params: [
                c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
            ],
        };
        self.run_command(header, args);
    }

    fn run_command(&mut self, header: &MavHeader, args: CommandArgs) {
        let result = self.execute(&args);
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: args.command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: header.system_id as u8,
            target_component: header.component_id,
        });
        self.send(Dest::Gcs, ack);
    }

    fn execute(&mut self, a: &CommandArgs) -> MavResult {
        use MavCmd::*;
        let p = a.params;
        match a.command {
            MAV_CMD_COMPONENT_ARM_DISARM => {
                let arm = if p[0] == 1.0 {
                    true
                } else if p[0] == 0.0 {
                    false
                } else {
                    return MavResult::MAV_RESULT_DENIED;
                };
                let _ = p[1] == FORCE_ARM; // forcing skips no check here: there are none to skip
                match self.set_armed(arm) {
                    Ok(()) => MavResult::MAV_RESULT_ACCEPTED,
                    Err((r, _)) => r,
                }
            }
            MAV_CMD_DO_SET_MODE => {
                if !p[1].is_finite() || p[1] < 0.0 {
                    return MavResult::MAV_RESULT_DENIED;
                }
                match self.set_mode_number(p[1] as u32) {
                    Ok(()) => MavResult::MAV_RESULT_ACCEPTED,
                    Err((r, _)) => r,
                }
            }
            MAV_CMD_SET_MESSAGE_INTERVAL => {
                if !p[0].is_finite() || !p[1].is_finite() || p[0] < 0.0 {
                    return MavResult::MAV_RESULT_DENIED;
                }
                let id = p[0] as u32;
                let hz = if p[1] < 0.0 {
                    0.0
                } else if p[1] == 0.0 {
                    return MavResult::MAV_RESULT_ACCEPTED;
                } else {
                    1e6 / f64::from(p[1])
                };
                if !self.streams_message(id) {
                    return MavResult::MAV_RESULT_DENIED;
                }
                let now = self.now;
                self.scheduler.set_rate(id, hz.min(100.0), now);
                MavResult::MAV_RESULT_ACCEPTED
            }
            MAV_CMD_REQUEST_MESSAGE => {
                if !p[0].is_finite() || p[0] < 0.0 {
                    return MavResult::MAV_RESULT_DENIED;
                }
                self.send_requested(p[0] as u32)
            }
            MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => self.send_requested(148),
            MAV_CMD_REQUEST_PROTOCOL_VERSION => self.send_requested(300),
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    fn streams_message(&self, id: u32) -> bool {
        use super::ids::*;
        matches!(
            id,
            HEARTBEAT
                | SYS_STATUS
                | ATTITUDE
                | LOCAL_POSITION_NED
                | POSITION_TARGET_LOCAL_NED
                | NAMED_VALUE_FLOAT
        )
    }

    /// Sends one message on request; DENIED for ids this endpoint does not produce.
    fn send_requested(&mut self, id: u32) -> MavResult {
        let m = match id {
            148 => Some(autopilot_version()),
            300 => Some(MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
                version: 200,
                min_version: 100,
                max_version: 200,
                ..Default::default()
            })),
            0 => Some(self.heartbeat()),
            1 => Some(self.sys_status()),
            _ => None,
        };
        match m {
            Some(m) => {
                self.send(Dest::Gcs, m);
                MavResult::MAV_RESULT_ACCEPTED
            }
            None if self.streams_message(id) => {
                self.emit_stream(id);
                MavResult::MAV_RESULT_ACCEPTED
            }
            None => MavResult::MAV_RESULT_DENIED,
        }
    }
}

fn for_us(system: u8, component: u8) -> bool {
    (system == SYSTEM_ID || system == 0) && (component == COMPONENT_ID || component == 0)
}

/// AUTOPILOT_VERSION with the capabilities this endpoint really has.
fn autopilot_version() -> MavMessage {
    let caps = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED;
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
        ..Default::default()
    })
}
