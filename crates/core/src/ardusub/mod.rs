//! ArduSub as the bridge meets it (pure): its pilot-input chain and its MAVLink vocabulary.
//!
//! - [`joystick`]: MANUAL_CONTROL to RC override to normalised axis inputs
//!   (`ArduSub/joystick.cpp`, `ArduSub/mode_manual.cpp`);
//! - [`motors`]: AP_Motors6DOF's vectored (BlueROV2) frame (`libraries/AP_Motors/AP_Motors6DOF.cpp`);
//! - [`t200`]: the T200's thrust against pulse width (Blue Robotics' performance data);
//! - [`chain`]: pilot input -> thrust per motor -> body force, and the inverse;
//! - [`messages`]: the HEARTBEAT, ATTITUDE and LOCAL_POSITION_NED both ends send as ArduSub.
//!
//! Both the bridge's ArduSub adapter and rov-sitl's ArduSub emulation use these, so the
//! emulation checks the adapter against ArduSub's own arithmetic, not against itself: the
//! adapter only inverts; the emulation only runs forward.

pub mod chain;
pub mod joystick;
pub mod messages;
pub mod motors;
pub mod t200;

pub use chain::{BodyForce, Chain, Inverse};
pub use joystick::{AxisInputs, JoystickGains, PilotInput, RcOverride};

/// ArduSub's flight mode numbers (HEARTBEAT custom_mode; `ArduSub/mode.h`, `Mode::Number`).
pub mod mode {
    /// STABILIZE.
    pub const STABILIZE: u32 = 0;
    /// ACRO.
    pub const ACRO: u32 = 1;
    /// ALT_HOLD (depth hold).
    pub const ALT_HOLD: u32 = 2;
    /// AUTO.
    pub const AUTO: u32 = 3;
    /// GUIDED.
    pub const GUIDED: u32 = 4;
    /// CIRCLE.
    pub const CIRCLE: u32 = 7;
    /// SURFACE.
    pub const SURFACE: u32 = 9;
    /// POSHOLD.
    pub const POSHOLD: u32 = 16;
    /// MANUAL.
    pub const MANUAL: u32 = 19;
    /// MOTOR_DETECT.
    pub const MOTOR_DETECT: u32 = 20;

    /// Whether ArduSub 4.x has a mode of this number.
    pub fn exists(n: u32) -> bool {
        matches!(n, 0 | 1 | 2 | 3 | 4 | 7 | 9 | 16 | 19 | 20)
    }
}

/// Water density ArduSub assumes for depth from pressure: 1000 kg/m^3 x BARO_SPEC_GRAV (1.0,
/// fresh water, by default; `libraries/AP_Baro`).
pub const WATER_DENSITY: f64 = 1000.0;
/// Gravity ArduPilot uses (GRAVITY_MSS, m/s^2).
pub const GRAVITY: f64 = 9.80665;
/// Atmospheric pressure at the surface (Pa) that the emulation reports.
pub const SURFACE_PRESSURE: f64 = 101_325.0;
/// FS_PILOT_TIMEOUT's default (s): no MANUAL_CONTROL for this long and ArduSub neutralises the
/// pilot input (`ArduSub/failsafe.cpp`, `failsafe_pilot_input_check`; the default 3.0 in
/// `ArduSub/Parameters.cpp`).
pub const PILOT_INPUT_TIMEOUT_S: f64 = 3.0;
/// FS_PILOT_INPUT's default: 2, FS_PILOT_INPUT_DISARM (`ArduSub/Parameters.cpp`; 0 disabled, 1
/// warn only): after the timeout ArduSub sets neutral controls *and* disarms
/// (`failsafe_pilot_input_check`: `set_neutral_controls()`, then `arming.disarm(...)`).
pub const PILOT_INPUT_FAILSAFE_DISARM: u8 = 2;
