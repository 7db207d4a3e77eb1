//! ArduSub's MAVLink messages that both ends build the same way (pure): the bridge, which speaks
//! to its ground stations as ArduSub does, and rov-sitl's ArduSub emulation.
//!
//! - HEARTBEAT: base_mode and system_status as `ArduSub/GCS_MAVLink_Sub.cpp` has them
//!   (`base_mode()`, `vehicle_system_status()`);
//! - ATTITUDE and LOCAL_POSITION_NED from a state sample (`GCS_Common.cpp`: Euler angles and
//!   body rates; position and NED velocity).

use super::mode;
use crate::control::StateSample;
use mavlink::dialects::common::*;

/// HEARTBEAT base_mode bits as ArduSub sets them: STABILIZE, MANUAL_INPUT and CUSTOM_MODE
/// always, GUIDED in AUTO, GUIDED, CIRCLE and POSHOLD (never AUTO_ENABLED), SAFETY_ARMED when
/// armed: 0x51 disarmed in MANUAL.
pub fn base_mode(custom_mode: u32, armed: bool) -> MavModeFlag {
    let mut f = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
        | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
    if matches!(
        custom_mode,
        mode::AUTO | mode::GUIDED | mode::CIRCLE | mode::POSHOLD
    ) {
        f |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
    }
    if armed {
        f |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    f
}

/// ArduSub's HEARTBEAT in mode `custom_mode`: CRITICAL while a failsafe is active, else ACTIVE
/// armed and STANDBY disarmed.
pub fn heartbeat(custom_mode: u32, armed: bool, failsafe: bool) -> MavMessage {
    let system_status = if failsafe {
        MavState::MAV_STATE_CRITICAL
    } else if armed {
        MavState::MAV_STATE_ACTIVE
    } else {
        MavState::MAV_STATE_STANDBY
    };
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype: MavType::MAV_TYPE_SUBMARINE,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: base_mode(custom_mode, armed),
        system_status,
        mavlink_version: 3,
    })
}

/// ATTITUDE: the Euler angles (rad) and body rates (rad/s) of `s`.
pub fn attitude(time_boot_ms: u32, s: &StateSample) -> MavMessage {
    let (e, n) = (&s.eta, &s.nu);
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms,
        roll: e[3] as f32,
        pitch: e[4] as f32,
        yaw: e[5] as f32,
        rollspeed: n[3] as f32,
        pitchspeed: n[4] as f32,
        yawspeed: n[5] as f32,
    })
}

/// LOCAL_POSITION_NED: the position of `s` and its velocity in the NED frame.
pub fn local_position_ned(time_boot_ms: u32, s: &StateSample) -> MavMessage {
    let (e, v) = (&s.eta, s.eta_dot());
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms,
        x: e[0] as f32,
        y: e[1] as f32,
        z: e[2] as f32,
        vx: v[0] as f32,
        vy: v[1] as f32,
        vz: v[2] as f32,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_mode_is_ardusubs() {
        assert_eq!(base_mode(mode::MANUAL, false).bits(), 0x51);
        assert_eq!(base_mode(mode::MANUAL, true).bits(), 0xD1);
        assert_eq!(base_mode(mode::GUIDED, false).bits(), 0x59);
        assert_eq!(base_mode(mode::AUTO, true).bits(), 0xD9);
        assert_eq!(base_mode(mode::SURFACE, false).bits(), 0x51);
    }

    #[test]
    fn heartbeat_says_critical_before_armed() {
        let status = |m: MavMessage| match m {
            MavMessage::HEARTBEAT(h) => h.system_status,
            _ => unreachable!(),
        };
        assert_eq!(
            status(heartbeat(mode::MANUAL, true, true)),
            MavState::MAV_STATE_CRITICAL
        );
        assert_eq!(
            status(heartbeat(mode::MANUAL, true, false)),
            MavState::MAV_STATE_ACTIVE
        );
        assert_eq!(
            status(heartbeat(mode::MANUAL, false, false)),
            MavState::MAV_STATE_STANDBY
        );
    }
}
