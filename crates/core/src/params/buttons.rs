//! The `[buttons]` section: ArduSub's joystick button functions BTNn_FUNCTION and BTNn_SFUNCTION
//! (n = 0..15), with ArduSub's numbers (`libraries/AP_JSButton/AP_JSButton.h`) and defaults
//! (`Sub::default_js_buttons`, `ArduSub/joystick.cpp`). What the bridge does with a press is
//! decided in `src/vehicle/buttons.rs`.

use super::ParamsError;
use serde::{Deserialize, Serialize};

/// Buttons of MANUAL_CONTROL's `buttons` bitmask that carry a function (ArduSub's BTN0..BTN15).
pub const BUTTON_COUNT: usize = 16;

/// One of ArduSub's joystick button functions (`JSButton::button_function_t`), by its number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub struct ButtonFunction(u8);

/// ArduSub's numbers and names (`AP_JSButton.h`, the `@Values` of `AP_JSButton.cpp`).
const FUNCTIONS: &[(u8, &str)] = &[
    (0, "disabled"),
    (1, "shift"),
    (2, "arm_toggle"),
    (3, "arm"),
    (4, "disarm"),
    (5, "mode_manual"),
    (6, "mode_stabilize"),
    (7, "mode_depth_hold"),
    (8, "mode_poshold"),
    (9, "mode_auto"),
    (10, "mode_circle"),
    (11, "mode_guided"),
    (12, "mode_acro"),
    (13, "mode_surftrak"),
    (21, "mount_center"),
    (22, "mount_tilt_up"),
    (23, "mount_tilt_down"),
    (24, "camera_trigger"),
    (25, "camera_source_toggle"),
    (26, "mount_pan_right"),
    (27, "mount_pan_left"),
    (31, "lights1_cycle"),
    (32, "lights1_brighter"),
    (33, "lights1_dimmer"),
    (34, "lights2_cycle"),
    (35, "lights2_brighter"),
    (36, "lights2_dimmer"),
    (41, "gain_toggle"),
    (42, "gain_inc"),
    (43, "gain_dec"),
    (44, "trim_roll_inc"),
    (45, "trim_roll_dec"),
    (46, "trim_pitch_inc"),
    (47, "trim_pitch_dec"),
    (48, "input_hold_set"),
    (49, "roll_pitch_toggle"),
    (51, "relay_1_on"),
    (52, "relay_1_off"),
    (53, "relay_1_toggle"),
    (54, "relay_2_on"),
    (55, "relay_2_off"),
    (56, "relay_2_toggle"),
    (57, "relay_3_on"),
    (58, "relay_3_off"),
    (59, "relay_3_toggle"),
    (61, "servo_1_inc"),
    (62, "servo_1_dec"),
    (63, "servo_1_min"),
    (64, "servo_1_max"),
    (65, "servo_1_center"),
    (66, "servo_2_inc"),
    (67, "servo_2_dec"),
    (68, "servo_2_min"),
    (69, "servo_2_max"),
    (70, "servo_2_center"),
    (71, "servo_3_inc"),
    (72, "servo_3_dec"),
    (73, "servo_3_min"),
    (74, "servo_3_max"),
    (75, "servo_3_center"),
    (76, "servo_1_min_momentary"),
    (77, "servo_1_max_momentary"),
    (78, "servo_1_min_toggle"),
    (79, "servo_1_max_toggle"),
    (80, "servo_2_min_momentary"),
    (81, "servo_2_max_momentary"),
    (82, "servo_2_min_toggle"),
    (83, "servo_2_max_toggle"),
    (84, "servo_3_min_momentary"),
    (85, "servo_3_max_momentary"),
    (86, "servo_3_min_toggle"),
    (87, "servo_3_max_toggle"),
    (91, "custom_1"),
    (92, "custom_2"),
    (93, "custom_3"),
    (94, "custom_4"),
    (95, "custom_5"),
    (96, "custom_6"),
    (101, "relay_4_on"),
    (102, "relay_4_off"),
    (103, "relay_4_toggle"),
    (104, "relay_1_momentary"),
    (105, "relay_2_momentary"),
    (106, "relay_3_momentary"),
    (107, "relay_4_momentary"),
    (108, "script_1"),
    (109, "script_2"),
    (110, "script_3"),
    (111, "script_4"),
];

impl ButtonFunction {
    /// 0: no function.
    pub const NONE: Self = Self(0);
    /// 1: shift (the other buttons take their BTNn_SFUNCTION while it is held).
    pub const SHIFT: Self = Self(1);
    /// 2: arm if disarmed, else disarm.
    pub const ARM_TOGGLE: Self = Self(2);
    /// 3: arm.
    pub const ARM: Self = Self(3);
    /// 4: disarm.
    pub const DISARM: Self = Self(4);
    /// 5: MANUAL.
    pub const MODE_MANUAL: Self = Self(5);
    /// 6: STABILIZE.
    pub const MODE_STABILIZE: Self = Self(6);
    /// 7: ALT_HOLD (depth hold).
    pub const MODE_DEPTH_HOLD: Self = Self(7);
    /// 8: POSHOLD.
    pub const MODE_POSHOLD: Self = Self(8);
    /// 9: AUTO.
    pub const MODE_AUTO: Self = Self(9);
    /// 10: CIRCLE.
    pub const MODE_CIRCLE: Self = Self(10);
    /// 11: GUIDED.
    pub const MODE_GUIDED: Self = Self(11);
    /// 12: ACRO.
    pub const MODE_ACRO: Self = Self(12);
    /// 13: SURFTRAK.
    pub const MODE_SURFTRAK: Self = Self(13);
    /// 41: joystick gain 50 % / 100 %.
    pub const GAIN_TOGGLE: Self = Self(41);
    /// 42: joystick gain one step up.
    pub const GAIN_INC: Self = Self(42);
    /// 43: joystick gain one step down.
    pub const GAIN_DEC: Self = Self(43);

    /// The function with ArduSub's number `code`, if ArduSub has one.
    pub fn from_code(code: u8) -> Option<Self> {
        FUNCTIONS
            .iter()
            .any(|&(c, _)| c == code)
            .then_some(Self(code))
    }

    /// ArduSub's number.
    pub fn code(self) -> u8 {
        self.0
    }

    /// ArduSub's name (`AP_JSButton.cpp` `@Values`).
    pub fn name(self) -> &'static str {
        FUNCTIONS
            .iter()
            .find(|&&(c, _)| c == self.0)
            .map_or("?", |&(_, n)| n)
    }
}

impl TryFrom<u8> for ButtonFunction {
    type Error = String;
    fn try_from(code: u8) -> Result<Self, String> {
        Self::from_code(code).ok_or_else(|| format!("{code} is not an ArduSub button function"))
    }
}

impl From<ButtonFunction> for u8 {
    fn from(f: ButtonFunction) -> u8 {
        f.0
    }
}

/// BTNn_FUNCTION and BTNn_SFUNCTION for the 16 buttons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ButtonParams {
    /// BTNn_FUNCTION: what button n does.
    pub function: [ButtonFunction; BUTTON_COUNT],
    /// BTNn_SFUNCTION: what button n does while a shift button is held.
    pub sfunction: [ButtonFunction; BUTTON_COUNT],
}

impl Default for ButtonParams {
    /// ArduSub's defaults (`Sub::default_js_buttons`): 1 manual, 2 depth hold, 3 stabilize,
    /// 4 disarm, 5 shift, 6 arm, 7 mount centre, 8 input hold, 9/10 mount tilt (shift: pan),
    /// 11/12 gain up/down (shift: pitch trim), 13/14 lights 1 dimmer/brighter (shift: roll trim).
    fn default() -> Self {
        let f = |codes: [u8; BUTTON_COUNT]| codes.map(ButtonFunction);
        Self {
            function: f([0, 5, 7, 6, 4, 1, 3, 21, 48, 23, 22, 42, 43, 33, 32, 0]),
            sfunction: f([0, 0, 0, 0, 0, 0, 0, 0, 0, 27, 26, 47, 46, 45, 44, 0]),
        }
    }
}

impl ButtonParams {
    /// Every value is one of ArduSub's functions by construction (serde and the registry go
    /// through [`ButtonFunction::from_code`]); nothing else to check.
    pub(crate) fn validate(&self) -> Result<(), ParamsError> {
        for (key, list) in [("function", &self.function), ("sfunction", &self.sfunction)] {
            for (i, f) in list.iter().enumerate() {
                if ButtonFunction::from_code(f.0).is_none() {
                    return Err(ParamsError::invalid(
                        format!("buttons.{key}[{i}]"),
                        format!("{} is not an ArduSub button function", f.0),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The function of button `i`, shifted or not.
    pub fn of(&self, i: usize, shift: bool) -> ButtonFunction {
        if shift {
            self.sfunction[i]
        } else {
            self.function[i]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_ardusubs_and_unknown_numbers_are_refused() {
        let d = ButtonParams::default();
        assert_eq!(d.function[6], ButtonFunction::ARM);
        assert_eq!(d.function[2], ButtonFunction::MODE_DEPTH_HOLD);
        assert_eq!(d.function[5], ButtonFunction::SHIFT);
        assert_eq!(d.of(11, true).name(), "trim_pitch_dec");
        d.validate().unwrap();
        assert!(
            ButtonFunction::from_code(14).is_none(),
            "14..20 are reserved"
        );
        assert!(ButtonFunction::from_code(112).is_none());
        assert_eq!(ButtonFunction::from_code(111).unwrap().name(), "script_4");
        let text = "function = [0, 5, 7, 6, 4, 1, 3, 21, 48, 23, 22, 42, 43, 33, 32, 14]";
        let e = toml::from_str::<ButtonParams>(text)
            .unwrap_err()
            .to_string();
        assert!(e.contains("14 is not an ArduSub button function"), "{e}");
        let ok: ButtonParams = toml::from_str(&format!("sfunction = {:?}", [3u8; 16])).unwrap();
        assert_eq!(ok.sfunction[15], ButtonFunction::ARM);
        assert_eq!(
            ok.function, d.function,
            "a missing key keeps ArduSub's defaults"
        );
    }
}
