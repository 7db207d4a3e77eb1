//! Modes and arming: the flight modes with ArduSub's `custom_mode` numbers and HEARTBEAT mode
//! flags, and the vehicle's mode switches, arming and disarming.

use super::mission::Progress;
use super::target::{hold_at, surface_at};
use super::{Effect, Vehicle};
use mavlink::dialects::common::{MavResult, MavSeverity};

/// ArduSub flight modes (the numbers QGroundControl and pymavlink's mode mapping expect).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// 0: roll and pitch held level, yaw rate from the stick, heading held when it is centred.
    Stabilize,
    /// 1: rate control (not offered).
    Acro,
    /// 2: depth hold (depth and heading by the certified law, forward and lateral sticks).
    AltHold,
    /// 3: fly the uploaded mission.
    Auto,
    /// 4: fly to position targets from the ground station.
    Guided,
    /// 7: circle (not offered).
    Circle,
    /// 9: go to the surface (z = 0) above the current position.
    Surface,
    /// 16: hold the position where the mode was entered; the sticks move it.
    PosHold,
    /// 19: the sticks drive the thrusters directly (off without pilot input).
    Manual,
}

impl Mode {
    /// ArduSub's custom_mode number.
    pub fn custom_mode(self) -> u32 {
        match self {
            Self::Stabilize => 0,
            Self::Acro => 1,
            Self::AltHold => 2,
            Self::Auto => 3,
            Self::Guided => 4,
            Self::Circle => 7,
            Self::Surface => 9,
            Self::PosHold => 16,
            Self::Manual => 19,
        }
    }

    /// The mode with ArduSub's number `n`.
    pub fn from_custom_mode(n: u32) -> Option<Self> {
        Some(match n {
            0 => Self::Stabilize,
            1 => Self::Acro,
            2 => Self::AltHold,
            3 => Self::Auto,
            4 => Self::Guided,
            7 => Self::Circle,
            9 => Self::Surface,
            16 => Self::PosHold,
            19 => Self::Manual,
            _ => return None,
        })
    }

    /// Upper-case name as ArduSub prints it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Stabilize => "STABILIZE",
            Self::Acro => "ACRO",
            Self::AltHold => "ALT_HOLD",
            Self::Auto => "AUTO",
            Self::Guided => "GUIDED",
            Self::Circle => "CIRCLE",
            Self::Surface => "SURFACE",
            Self::PosHold => "POSHOLD",
            Self::Manual => "MANUAL",
        }
    }

    /// Whether this endpoint flies the mode (ACRO and CIRCLE are not flown).
    pub fn is_offered(self) -> bool {
        !matches!(self, Self::Acro | Self::Circle)
    }

    /// Whether the PD law flies a target decided by the acceptance point in this mode.
    pub fn is_position_controlled(self) -> bool {
        matches!(
            self,
            Self::Guided | Self::PosHold | Self::Surface | Self::Auto | Self::AltHold
        )
    }

    /// The axes (x, y, z, yaw) the law flies on the target in this mode: all of them in the
    /// position modes, depth and heading in ALT_HOLD (the pilot has x and y), none elsewhere.
    pub fn flown_axes(self) -> [bool; 4] {
        match self {
            Self::AltHold => [false, false, true, true],
            m if m.is_position_controlled() => [true; 4],
            _ => [false; 4],
        }
    }
}

impl Vehicle {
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

    pub(super) fn set_mode(&mut self, mode: Mode) -> Result<(), (MavResult, String)> {
        if !mode.is_offered() {
            return Err((
                MavResult::MAV_RESULT_DENIED,
                format!("Mode {} not offered", mode.name()),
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
            let t = match mode {
                Mode::Surface => surface_at(&s, self.surface_depth()),
                _ => hold_at(&s),
            };
            if self.armed {
                self.propose_target_on(t, mode.flown_axes(), mode.name())
                    .map_err(|r| (MavResult::MAV_RESULT_DENIED, r.to_string()))?;
            } else {
                self.acceptance.stand_by(Some(t));
            }
        } else {
            self.acceptance.stand_by(None);
        }
        self.mode = mode;
        self.reset_pilot_heading();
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

    /// Arms or disarms. Arming needs fresh vehicle state and no failsafe active (the reason is
    /// said); disarming always works.
    pub fn set_armed(&mut self, arm: bool) -> Result<(), (MavResult, String)> {
        if !arm {
            if self.armed {
                self.armed = false;
                self.effects.push(Effect::Armed(false));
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
        if let Some(why) = self.failsafes.active_reason() {
            let r = format!("PreArm: failsafe active: {why}");
            self.say(MavSeverity::MAV_SEVERITY_WARNING, &r);
            return Err((MavResult::MAV_RESULT_FAILED, r));
        }
        self.armed = true;
        self.effects.push(Effect::Armed(true));
        self.reset_pilot_heading();
        self.say(MavSeverity::MAV_SEVERITY_INFO, "Armed");
        if self.mode.is_position_controlled() {
            // Hold where we are (or keep the mode's target) through the acceptance point.
            let t = self.acceptance.stand_by(None).unwrap_or(hold_at(&s));
            let _ = self.propose_target_on(t, self.mode.flown_axes(), "arming hold");
            if self.mode == Mode::Auto {
                self.start_mission();
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip() {
        for n in 0..32 {
            if let Some(m) = Mode::from_custom_mode(n) {
                assert_eq!(m.custom_mode(), n);
            }
        }
        assert_eq!(Mode::Guided.custom_mode(), 4);
        assert_eq!(Mode::Manual.custom_mode(), 19);
    }
}
