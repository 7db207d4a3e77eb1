//! The `[pilot]` section: ArduSub's joystick and pilot-input parameters, with ArduSub's names
//! (in the field docs), units, ranges and defaults (`ArduSub/Parameters.cpp`, `ArduSub/config.h`).

use super::{in_range, ParamsError};
use serde::{Deserialize, Serialize};

/// What the pilot-input failsafe does (FS_PILOT_INPUT: 0 disabled, 1 warn only, 2 disarm).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PilotInputAction {
    /// 0: no failsafe.
    Disabled,
    /// 1: say "Lost manual control" and neutralise the sticks.
    Warn,
    /// 2: as warn, and disarm (ArduSub's default).
    Disarm,
}

impl PilotInputAction {
    /// ArduSub's number.
    pub fn code(self) -> u8 {
        match self {
            Self::Disabled => 0,
            Self::Warn => 1,
            Self::Disarm => 2,
        }
    }

    /// The action with ArduSub's number `code`.
    pub fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            0 => Self::Disabled,
            1 => Self::Warn,
            2 => Self::Disarm,
            _ => return None,
        })
    }
}

/// Pilot input (MANUAL_CONTROL) settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PilotParams {
    /// JS_GAIN_DEFAULT: joystick gain at boot, 0.1..1.0.
    pub gain_default: f64,
    /// JS_GAIN_MAX: largest joystick gain, 0.2..1.0.
    pub gain_max: f64,
    /// JS_GAIN_MIN: smallest joystick gain, 0.1..0.8.
    pub gain_min: f64,
    /// JS_GAIN_STEPS: gain steps between min and max, 1..10 (1: always JS_GAIN_DEFAULT).
    pub gain_steps: f64,
    /// JS_THR_GAIN: scalar on the throttle channel's gain, 0.5..4.0.
    pub throttle_gain: f64,
    /// THR_DZ: dead zone above and below mid throttle (PWM µs), 0..300.
    pub throttle_deadzone: f64,
    /// PILOT_SPEED_UP: largest climb rate the pilot may ask in depth hold (cm/s), 20..500.
    pub speed_up: f64,
    /// PILOT_SPEED_DN: largest descent rate (cm/s), 20..500; 0 means PILOT_SPEED_UP.
    pub speed_dn: f64,
    /// PILOT_SPEED: largest horizontal speed the pilot may ask in POSHOLD (cm/s), 10..500.
    pub speed: f64,
    /// ACRO_YAW_P: pilot yaw stick to yaw rate (4500 cdeg of stick times this, cdeg/s), 1..10.
    pub acro_yaw_p: f64,
    /// FS_PILOT_INPUT: action when MANUAL_CONTROL stops.
    pub input_action: PilotInputAction,
    /// FS_PILOT_TIMEOUT: seconds without MANUAL_CONTROL before the action, 0.1..3.0.
    pub input_timeout: f64,
}

impl Default for PilotParams {
    /// ArduSub's defaults.
    fn default() -> Self {
        Self {
            gain_default: 0.5,
            gain_max: 1.0,
            gain_min: 0.25,
            gain_steps: 4.0,
            throttle_gain: 1.0,
            throttle_deadzone: 100.0,
            speed_up: 500.0,
            speed_dn: 0.0,
            speed: 200.0,
            acro_yaw_p: 4.5,
            input_action: PilotInputAction::Disarm,
            input_timeout: 3.0,
        }
    }
}

fn integer(field: &str, x: f64, lo: f64, hi: f64) -> Result<f64, ParamsError> {
    in_range(field, x, lo, hi)?;
    if x.fract() != 0.0 {
        return Err(ParamsError::invalid(
            field,
            format!("must be an integer, got {x}"),
        ));
    }
    Ok(x)
}

impl PilotParams {
    pub(crate) fn validate(&self) -> Result<(), ParamsError> {
        in_range("pilot.gain_default", self.gain_default, 0.1, 1.0)?;
        in_range("pilot.gain_max", self.gain_max, 0.2, 1.0)?;
        in_range("pilot.gain_min", self.gain_min, 0.1, 0.8)?;
        integer("pilot.gain_steps", self.gain_steps, 1.0, 10.0)?;
        in_range("pilot.throttle_gain", self.throttle_gain, 0.5, 4.0)?;
        integer(
            "pilot.throttle_deadzone",
            self.throttle_deadzone,
            0.0,
            300.0,
        )?;
        integer("pilot.speed_up", self.speed_up, 20.0, 500.0)?;
        if self.speed_dn != 0.0 {
            integer("pilot.speed_dn", self.speed_dn, 20.0, 500.0)?;
        }
        integer("pilot.speed", self.speed, 10.0, 500.0)?;
        in_range("pilot.acro_yaw_p", self.acro_yaw_p, 1.0, 10.0)?;
        in_range("pilot.input_timeout", self.input_timeout, 0.1, 3.0)?;
        Ok(())
    }

    /// The joystick gain in force at boot (`Sub::init_joystick`, `ArduSub/joystick.cpp`):
    /// JS_GAIN_DEFAULT within [JS_GAIN_MIN, JS_GAIN_MAX] when there is one step or it lies in
    /// that range, else the step nearest the middle; then within [0.1, 1].
    pub fn boot_gain(&self) -> f64 {
        let (lo, hi, steps) = (self.gain_min, self.gain_max, self.gain_steps);
        let gain =
            if steps == 1.0 || (self.gain_default < hi + 0.01 && self.gain_default > lo - 0.01) {
                self.gain_default.clamp(lo.min(hi), hi.max(lo))
            } else {
                // C++ integer division in (numGainSettings/2 - 1).
                let half = ((steps as i64) / 2 - 1) as f64;
                lo + half * (hi - lo) / (steps - 1.0)
            };
        gain.clamp(0.1, 1.0)
    }

    /// The largest descent rate (m/s): PILOT_SPEED_DN, or PILOT_SPEED_UP when it is 0
    /// (`Sub::get_pilot_speed_dn`).
    pub fn descent_rate(&self) -> f64 {
        let cms = if self.speed_dn == 0.0 {
            self.speed_up
        } else {
            self.speed_dn
        };
        cms * 0.01
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boot_gain_follows_init_joystick() {
        let p = PilotParams::default();
        assert_eq!(p.boot_gain(), 0.5);
        let out_of_range = PilotParams {
            gain_default: 0.9,
            gain_max: 0.6,
            gain_min: 0.2,
            gain_steps: 5.0,
            ..p.clone()
        };
        // 0.2 + (5/2 - 1) * 0.4 / 4 = 0.3
        assert!((out_of_range.boot_gain() - 0.3).abs() < 1e-12);
        let one_step = PilotParams {
            gain_steps: 1.0,
            ..out_of_range
        };
        assert_eq!(one_step.boot_gain(), 0.6);
        assert_eq!(p.descent_rate(), 5.0);
    }

    #[test]
    fn ranges_are_ardusubs() {
        let ok = PilotParams::default();
        ok.validate().unwrap();
        for bad in [
            PilotParams {
                input_timeout: 3.5,
                ..ok.clone()
            },
            PilotParams {
                gain_steps: 2.5,
                ..ok.clone()
            },
            PilotParams {
                speed_up: 10.0,
                ..ok.clone()
            },
            PilotParams {
                gain_default: 0.0,
                ..ok.clone()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
