//! Flight modes with ArduSub's `custom_mode` numbers, and the HEARTBEAT mode flags.

use mavlink::dialects::common::MavModeFlag;

/// ArduSub flight modes (the numbers QGroundControl and pymavlink's mode mapping expect).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// 0: attitude stabilisation from pilot input (not offered: no pilot input here).
    Stabilize,
    /// 1: rate control (not offered).
    Acro,
    /// 2: depth hold (not offered).
    AltHold,
    /// 3: fly the uploaded mission.
    Auto,
    /// 4: fly to position targets from the ground station.
    Guided,
    /// 7: circle (not offered).
    Circle,
    /// 9: go to the surface (z = 0) above the current position.
    Surface,
    /// 16: hold the position where the mode was entered.
    PosHold,
    /// 19: thrusters off (no pilot input reaches this endpoint).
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

    /// Whether this endpoint flies the mode (the others need pilot input it does not have).
    pub fn is_offered(self) -> bool {
        matches!(
            self,
            Self::Manual | Self::Guided | Self::PosHold | Self::Surface | Self::Auto
        )
    }

    /// Whether the PD law drives the thrusters in this mode.
    pub fn is_position_controlled(self) -> bool {
        matches!(
            self,
            Self::Guided | Self::PosHold | Self::Surface | Self::Auto
        )
    }

    /// HEARTBEAT base_mode bits for this mode (ArduPilot sets CUSTOM_MODE_ENABLED always).
    pub fn base_mode(self, armed: bool) -> MavModeFlag {
        let mut f = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.is_position_controlled() {
            f |= MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
        }
        if self == Self::Auto {
            f |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED;
        }
        if armed {
            f |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        f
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
