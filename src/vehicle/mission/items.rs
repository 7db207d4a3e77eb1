//! Which mission commands an upload takes and what each one is to AUTO, as ArduSub has it:
//! ArduPilot stores every command its mission library knows (`AP_Mission.cpp`,
//! `mavlink_int_to_mission_cmd`; anything else is MAV_MISSION_UNSUPPORTED at upload) and ArduSub
//! skips, when it comes to it, a stored command it cannot run (`ArduSub/commands_logic.cpp`,
//! `start_command` returning false, "Skipping invalid cmd").

use mavlink::dialects::common::MavCmd;

/// What AUTO does with an item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Fly to the item's position (NAV_WAYPOINT, NAV_SPLINE_WAYPOINT flown as a waypoint),
    /// hold there for param1 seconds, go on.
    Waypoint,
    /// Fly to the item's position and hold it for param1 seconds (NAV_LOITER_TIME).
    LoiterTime,
    /// Fly to the item's position and hold it until the mission is changed (NAV_LOITER_UNLIM).
    LoiterUnlimited,
    /// Fly back to home (NAV_RETURN_TO_LAUNCH).
    ReturnToLaunch,
    /// Hold where the vehicle is for param1 seconds (NAV_DELAY).
    Delay,
    /// Beside the navigation item: the do items after it wait param1 seconds
    /// (CONDITION_DELAY; `ArduSub/commands_logic.cpp`, `do_wait_delay`).
    ConditionDelay,
    /// The leg speed from now on: param2 m/s (DO_CHANGE_SPEED).
    ChangeSpeed,
    /// Jump to item param1, param2 times (-1: for ever) (DO_JUMP).
    Jump,
    /// Home here (param1 = 1) or at the item's location (DO_SET_HOME).
    SetHome,
    /// Stored and downloaded as uploaded, skipped in flight with a text (as ArduSub skips it).
    Skip,
}

/// What AUTO does with `command`; `None` for a command ArduPilot's mission library does not
/// store (refused at upload with MAV_MISSION_UNSUPPORTED).
pub fn action(command: MavCmd) -> Option<Action> {
    use MavCmd::*;
    Some(match command {
        MAV_CMD_NAV_WAYPOINT | MAV_CMD_NAV_SPLINE_WAYPOINT => Action::Waypoint,
        MAV_CMD_NAV_LOITER_TIME => Action::LoiterTime,
        MAV_CMD_NAV_LOITER_UNLIM => Action::LoiterUnlimited,
        MAV_CMD_NAV_RETURN_TO_LAUNCH => Action::ReturnToLaunch,
        MAV_CMD_NAV_DELAY => Action::Delay,
        MAV_CMD_CONDITION_DELAY => Action::ConditionDelay,
        MAV_CMD_DO_CHANGE_SPEED => Action::ChangeSpeed,
        MAV_CMD_DO_JUMP => Action::Jump,
        MAV_CMD_DO_SET_HOME => Action::SetHome,
        // Known to AP_Mission, not flown by this bridge (nor, for most, by ArduSub).
        MAV_CMD_NAV_LOITER_TURNS
        | MAV_CMD_NAV_LAND
        | MAV_CMD_NAV_TAKEOFF
        | MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT
        | MAV_CMD_NAV_LOITER_TO_ALT
        | MAV_CMD_NAV_GUIDED_ENABLE
        | MAV_CMD_NAV_VTOL_TAKEOFF
        | MAV_CMD_NAV_VTOL_LAND
        | MAV_CMD_NAV_PAYLOAD_PLACE
        | MAV_CMD_NAV_SET_YAW_SPEED
        | MAV_CMD_CONDITION_DISTANCE
        | MAV_CMD_CONDITION_YAW
        | MAV_CMD_DO_SET_MODE
        | MAV_CMD_DO_SET_RELAY
        | MAV_CMD_DO_REPEAT_RELAY
        | MAV_CMD_DO_SET_SERVO
        | MAV_CMD_DO_REPEAT_SERVO
        | MAV_CMD_DO_LAND_START
        | MAV_CMD_DO_GO_AROUND
        | MAV_CMD_DO_SET_ROI
        | MAV_CMD_DO_DIGICAM_CONFIGURE
        | MAV_CMD_DO_DIGICAM_CONTROL
        | MAV_CMD_DO_MOUNT_CONTROL
        | MAV_CMD_DO_SET_CAM_TRIGG_DIST
        | MAV_CMD_DO_FENCE_ENABLE
        | MAV_CMD_DO_PARACHUTE
        | MAV_CMD_DO_INVERTED_FLIGHT
        | MAV_CMD_DO_GRIPPER
        | MAV_CMD_DO_GUIDED_LIMITS
        | MAV_CMD_DO_AUTOTUNE_ENABLE
        | MAV_CMD_DO_VTOL_TRANSITION
        | MAV_CMD_DO_SET_REVERSE
        | MAV_CMD_DO_ENGINE_CONTROL
        | MAV_CMD_DO_WINCH => Action::Skip,
        _ => return None,
    })
}

/// Whether the item's x, y, z are a location (checked at upload, frame included), as
/// `AP_Mission::stored_in_location` has it.
pub fn has_location(command: MavCmd) -> bool {
    use MavCmd::*;
    matches!(
        command,
        MAV_CMD_NAV_WAYPOINT
            | MAV_CMD_NAV_LOITER_UNLIM
            | MAV_CMD_NAV_LOITER_TURNS
            | MAV_CMD_NAV_LOITER_TIME
            | MAV_CMD_NAV_LAND
            | MAV_CMD_NAV_TAKEOFF
            | MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT
            | MAV_CMD_NAV_LOITER_TO_ALT
            | MAV_CMD_NAV_SPLINE_WAYPOINT
            | MAV_CMD_NAV_GUIDED_ENABLE
            | MAV_CMD_DO_SET_HOME
            | MAV_CMD_DO_LAND_START
            | MAV_CMD_DO_GO_AROUND
            | MAV_CMD_DO_SET_ROI
            | MAV_CMD_NAV_VTOL_TAKEOFF
            | MAV_CMD_NAV_VTOL_LAND
            | MAV_CMD_NAV_PAYLOAD_PLACE
    )
}

/// Whether `command` is a navigation command, flown one at a time; the others (do and
/// condition commands) run beside it (`AP_Mission::is_nav_cmd`: the ids up to
/// MAV_CMD_NAV_LAST, 95, and NAV_SET_YAW_SPEED).
pub fn is_nav(command: MavCmd) -> bool {
    number(command) <= 95 || command == MavCmd::MAV_CMD_NAV_SET_YAW_SPEED
}

/// The command's number, as ArduSub's "Skipping invalid cmd #N" prints it.
pub fn number(command: MavCmd) -> u32 {
    command as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ardusub_items_are_flown_and_unknown_ones_refused() {
        use MavCmd::*;
        for c in [
            MAV_CMD_NAV_WAYPOINT,
            MAV_CMD_NAV_LOITER_TIME,
            MAV_CMD_NAV_LOITER_UNLIM,
            MAV_CMD_NAV_DELAY,
            MAV_CMD_NAV_RETURN_TO_LAUNCH,
            MAV_CMD_NAV_SPLINE_WAYPOINT,
            MAV_CMD_DO_CHANGE_SPEED,
            MAV_CMD_DO_JUMP,
            MAV_CMD_CONDITION_DELAY,
            MAV_CMD_DO_SET_HOME,
        ] {
            assert!(!matches!(action(c), None | Some(Action::Skip)), "{c:?}");
        }
        assert_eq!(action(MAV_CMD_DO_SET_SERVO), Some(Action::Skip));
        assert_eq!(action(MAV_CMD_COMPONENT_ARM_DISARM), None);
        assert_eq!(number(MAV_CMD_DO_CHANGE_SPEED), 178);
        assert!(is_nav(MAV_CMD_NAV_DELAY) && is_nav(MAV_CMD_NAV_SPLINE_WAYPOINT));
        assert!(is_nav(MAV_CMD_NAV_SET_YAW_SPEED) && is_nav(MAV_CMD_NAV_LAND));
        assert!(!is_nav(MAV_CMD_CONDITION_DELAY) && !is_nav(MAV_CMD_DO_CHANGE_SPEED));
    }
}
