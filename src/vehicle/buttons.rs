//! Joystick buttons as ArduSub reads them (`ArduSub/joystick.cpp`,
//! `Sub::transform_manual_control_to_rc_override` and `handle_jsbutton_press`): MANUAL_CONTROL's
//! `buttons` bitmask, each button's function from BTNn_FUNCTION, or BTNn_SFUNCTION while a
//! button whose BTNn_FUNCTION is shift is held.
//!
//! A function acts once, on the press (the bit set in this MANUAL_CONTROL and clear in the
//! last). ArduSub calls its handler on every message while a button is held, but the functions
//! below either check `held` there (the gains) or are idempotent (arming, disarming, a mode
//! switch), except arm_toggle, which ArduSub would flip at the message rate while held: here it
//! flips once per press.
//!
//! What the bridge does with each function:
//! - arm, disarm, arm_toggle: [`Vehicle::set_armed`], with its pre-arm checks;
//! - mode_manual, mode_stabilize, mode_depth_hold, mode_poshold, mode_auto, mode_guided,
//!   mode_acro, mode_circle: the mode switch a SET_MODE makes ([`Vehicle::set_mode_number`],
//!   which refuses ACRO and CIRCLE, not flown here, and says why);
//! - gain_inc, gain_dec, gain_toggle: the joystick gain, stepped as ArduSub steps it between
//!   JS_GAIN_MIN and JS_GAIN_MAX in JS_GAIN_STEPS, said as "#Gain is NN%" (and streamed as
//!   NAMED_VALUE_FLOAT PilotGain, as ArduSub's send_info does);
//! - shift: selects the BTNn_SFUNCTION of the other buttons.
//!
//! Every other function does nothing, as in an ArduSub with no output assigned to it: the bridge
//! has no camera mount, no lights, relay or servo outputs, no video switch, no rangefinder
//! (mode_surftrak), no scripting, and its stabiliser holds roll and pitch level (no roll or
//! pitch trim, no roll_pitch_toggle); input_hold_set is not implemented.

use super::{Mode, Vehicle};
use crate::params::{ButtonFunction, ButtonParams, PilotParams, BUTTON_COUNT};
use mavlink::dialects::common::MavSeverity;

/// The buttons held in the last MANUAL_CONTROL, and the joystick gain the buttons set.
#[derive(Debug, Default)]
pub(super) struct Buttons {
    /// The last bitmask.
    held: u16,
    /// The gain set by gain_inc / gain_dec / gain_toggle; until then the boot gain
    /// ([`PilotParams::boot_gain`]).
    gain: Option<f64>,
    /// gain_toggle's state: the next toggle goes to 50 % (false) or 100 % (true).
    low_gain: bool,
}

/// What a pressed button asks of the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Press {
    /// Arm (true) or disarm (false).
    Arm(bool),
    /// Arm if disarmed, disarm if armed.
    ArmToggle,
    /// Switch to ArduSub's mode number.
    Mode(u32),
    /// The joystick gain is now this (0.1..1).
    Gain(f64),
}

impl Buttons {
    /// The functions of the buttons pressed in `buttons` and not held before, in button order,
    /// shifted if a shift button is held (`ArduSub/joystick.cpp`).
    pub(super) fn pressed(&mut self, buttons: u16, map: &ButtonParams) -> Vec<ButtonFunction> {
        let down = |i: usize| buttons & (1 << i) != 0;
        let shift = (0..BUTTON_COUNT).any(|i| down(i) && map.function[i] == ButtonFunction::SHIFT);
        let new = buttons & !self.held;
        self.held = buttons;
        (0..BUTTON_COUNT)
            .filter(|&i| new & (1 << i) != 0)
            .map(|i| map.of(i, shift))
            .collect()
    }

    /// The joystick gain in force.
    pub(super) fn gain(&self, p: &PilotParams) -> f64 {
        self.gain.unwrap_or_else(|| p.boot_gain())
    }

    /// What `f` asks, updating the gain for the gain functions; `None` for a function with no
    /// effect here.
    pub(super) fn press(&mut self, f: ButtonFunction, p: &PilotParams) -> Option<Press> {
        let mode = |m: Mode| Some(Press::Mode(m.custom_mode()));
        match f {
            ButtonFunction::ARM => Some(Press::Arm(true)),
            ButtonFunction::DISARM => Some(Press::Arm(false)),
            ButtonFunction::ARM_TOGGLE => Some(Press::ArmToggle),
            ButtonFunction::MODE_MANUAL => mode(Mode::Manual),
            ButtonFunction::MODE_STABILIZE => mode(Mode::Stabilize),
            ButtonFunction::MODE_DEPTH_HOLD => mode(Mode::AltHold),
            ButtonFunction::MODE_POSHOLD => mode(Mode::PosHold),
            ButtonFunction::MODE_AUTO => mode(Mode::Auto),
            ButtonFunction::MODE_GUIDED => mode(Mode::Guided),
            ButtonFunction::MODE_ACRO => mode(Mode::Acro),
            ButtonFunction::MODE_CIRCLE => mode(Mode::Circle),
            ButtonFunction::GAIN_INC => Some(Press::Gain(self.step_gain(p, 1.0))),
            ButtonFunction::GAIN_DEC => Some(Press::Gain(self.step_gain(p, -1.0))),
            ButtonFunction::GAIN_TOGGLE => {
                self.low_gain = !self.low_gain;
                let g = if self.low_gain { 0.5 } else { 1.0 };
                self.gain = Some(g);
                Some(Press::Gain(g))
            }
            _ => None,
        }
    }

    /// k_gain_inc / k_gain_dec: one step of (max - min) / (steps - 1) within [min, max]; with
    /// one step, JS_GAIN_DEFAULT within [min, max].
    fn step_gain(&mut self, p: &PilotParams, sign: f64) -> f64 {
        let lo = p.gain_min.clamp(0.1, 0.8);
        let hi = p.gain_max.clamp(lo, 1.0);
        let steps = p.gain_steps.clamp(1.0, 10.0);
        let g = if steps == 1.0 {
            p.gain_default.clamp(lo, hi)
        } else {
            (self.gain(p) + sign * (hi - lo) / (steps - 1.0)).clamp(lo, hi)
        };
        self.gain = Some(g);
        g
    }
}

impl Vehicle {
    /// The buttons of a MANUAL_CONTROL from the station that may command: each new press does
    /// what its function does.
    pub(super) fn handle_buttons(&mut self, buttons: u16) {
        let map = self.params.buttons.clone();
        for f in self.buttons.pressed(buttons, &map) {
            let p = self.params.pilot.clone();
            match self.buttons.press(f, &p) {
                Some(Press::Arm(arm)) => {
                    let _ = self.set_armed(arm);
                }
                Some(Press::ArmToggle) => {
                    let arm = !self.armed;
                    let _ = self.set_armed(arm);
                }
                Some(Press::Mode(n)) => {
                    let _ = self.set_mode_number(n);
                }
                Some(Press::Gain(g)) => {
                    self.say(
                        MavSeverity::MAV_SEVERITY_INFO,
                        &format!("#Gain is {:.0}%", g * 100.0),
                    );
                }
                None => {}
            }
        }
    }

    /// The joystick gain in force (the boot gain until a gain button changes it).
    pub(super) fn joystick_gain(&self) -> f64 {
        self.buttons.gain(&self.params.pilot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> ButtonParams {
        ButtonParams::default()
    }

    #[test]
    fn a_button_acts_on_the_press_not_while_held() {
        let mut b = Buttons::default();
        let m = map();
        assert_eq!(b.pressed(1 << 6, &m), vec![ButtonFunction::ARM]);
        assert!(b.pressed(1 << 6, &m).is_empty(), "held: nothing");
        assert!(b.pressed(1 << 6, &m).is_empty());
        assert!(b.pressed(0, &m).is_empty(), "release: nothing");
        assert_eq!(
            b.pressed(1 << 6, &m),
            vec![ButtonFunction::ARM],
            "pressed again"
        );
        // Two new presses in one message, in button order; one held, one new.
        assert_eq!(
            b.pressed((1 << 6) | (1 << 2) | (1 << 4), &m),
            vec![ButtonFunction::MODE_DEPTH_HOLD, ButtonFunction::DISARM]
        );
    }

    #[test]
    fn shift_held_selects_the_shift_functions() {
        let mut b = Buttons::default();
        let m = map();
        assert_eq!(b.pressed(1 << 11, &m), vec![ButtonFunction::GAIN_INC]);
        assert_eq!(b.pressed(0, &m), vec![]);
        // Button 5 is shift: pressing it does nothing itself (its SFUNCTION is none) ...
        assert_eq!(b.pressed(1 << 5, &m), vec![ButtonFunction::NONE]);
        // ... and while it is held, button 11 is trim_pitch_dec.
        let shifted = b.pressed((1 << 5) | (1 << 11), &m);
        assert_eq!(shifted.len(), 1);
        assert_eq!(shifted[0].name(), "trim_pitch_dec");
        // Shift and the button in the same message: shifted too.
        let mut c = Buttons::default();
        let both = c.pressed((1 << 5) | (1 << 12), &m);
        assert_eq!(both[1].name(), "trim_pitch_inc", "{both:?}");
        // A remapped shift button: BTN0_FUNCTION = shift, BTN1_SFUNCTION = arm.
        let mut m2 = map();
        m2.function[0] = ButtonFunction::SHIFT;
        m2.sfunction[1] = ButtonFunction::ARM;
        let mut d = Buttons::default();
        assert_eq!(d.pressed(1 << 1, &m2), vec![ButtonFunction::MODE_MANUAL]);
        d.pressed(0, &m2);
        assert_eq!(
            d.pressed(0b11, &m2),
            vec![ButtonFunction::NONE, ButtonFunction::ARM]
        );
    }

    #[test]
    fn each_function_implemented_asks_what_ardusub_does() {
        let p = PilotParams::default();
        let mut b = Buttons::default();
        let cases = [
            (ButtonFunction::ARM, Press::Arm(true)),
            (ButtonFunction::DISARM, Press::Arm(false)),
            (ButtonFunction::ARM_TOGGLE, Press::ArmToggle),
            (ButtonFunction::MODE_MANUAL, Press::Mode(19)),
            (ButtonFunction::MODE_STABILIZE, Press::Mode(0)),
            (ButtonFunction::MODE_DEPTH_HOLD, Press::Mode(2)),
            (ButtonFunction::MODE_POSHOLD, Press::Mode(16)),
            (ButtonFunction::MODE_AUTO, Press::Mode(3)),
            (ButtonFunction::MODE_GUIDED, Press::Mode(4)),
            (ButtonFunction::MODE_ACRO, Press::Mode(1)),
            (ButtonFunction::MODE_CIRCLE, Press::Mode(7)),
        ];
        for (f, want) in cases {
            assert_eq!(b.press(f, &p), Some(want), "{}", f.name());
        }
        for code in [
            0, 1, 13, 21, 22, 25, 31, 32, 44, 48, 49, 51, 61, 91, 104, 108,
        ] {
            let f = ButtonFunction::from_code(code).unwrap();
            assert_eq!(b.press(f, &p), None, "{} has no effect here", f.name());
        }
        assert_eq!(b.gain(&p), 0.5, "no gain button pressed: the boot gain");
    }

    #[test]
    fn gain_steps_between_min_and_max_as_ardusub() {
        // Defaults: 0.25..1.0 in 4 steps of 0.25, boot gain 0.5.
        let p = PilotParams::default();
        let mut b = Buttons::default();
        let gain = |b: &mut Buttons, f| match b.press(f, &p) {
            Some(Press::Gain(g)) => g,
            other => panic!("{other:?}"),
        };
        assert_eq!(gain(&mut b, ButtonFunction::GAIN_INC), 0.75);
        assert_eq!(gain(&mut b, ButtonFunction::GAIN_INC), 1.0);
        assert_eq!(
            gain(&mut b, ButtonFunction::GAIN_INC),
            1.0,
            "at JS_GAIN_MAX"
        );
        assert_eq!(b.gain(&p), 1.0);
        for want in [0.75, 0.5, 0.25, 0.25] {
            assert_eq!(gain(&mut b, ButtonFunction::GAIN_DEC), want);
        }
        assert_eq!(gain(&mut b, ButtonFunction::GAIN_TOGGLE), 0.5);
        assert_eq!(gain(&mut b, ButtonFunction::GAIN_TOGGLE), 1.0);
        // One step: always JS_GAIN_DEFAULT.
        let one = PilotParams {
            gain_steps: 1.0,
            gain_default: 0.4,
            ..p.clone()
        };
        let mut c = Buttons::default();
        assert_eq!(
            c.press(ButtonFunction::GAIN_INC, &one),
            Some(Press::Gain(0.4))
        );
    }
}
