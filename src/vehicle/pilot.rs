//! Pilot input as ArduSub takes it: MANUAL_CONTROL from the station that may command
//! (SYSID_MYGCS, or the allow-list in force), read through ArduSub's own joystick chain
//! (`rovbridge_core::ardusub::joystick`, after `ArduSub/joystick.cpp`), and what each mode
//! makes of it:
//!
//! - MANUAL: the sticks are body forces and the yaw moment, each a fraction of what the
//!   thrusters give that axis alone (`ArduSub/mode_manual.cpp`: `norm_input()` straight to the
//!   motors), no stabiliser and no compensation;
//! - STABILIZE: roll and pitch held level by the attitude stabiliser, forward, lateral and
//!   throttle passed through, the yaw stick a yaw rate (ACRO_YAW_P) and the heading held 250 ms
//!   after it is centred (`ArduSub/mode_stabilize.cpp`);
//! - ALT_HOLD: depth and heading flown by the certified law on a target that the throttle moves
//!   at the pilot's climb rate (PILOT_SPEED_UP/DN, THR_DZ) and the yaw stick at its rate;
//!   forward and lateral passed through (`ArduSub/mode_althold.cpp`);
//! - POSHOLD: every axis flown by the law on a target the sticks move (PILOT_SPEED horizontally,
//!   in the body frame; `ArduSub/mode_poshold.cpp`).
//!
//! The targets of ALT_HOLD and POSHOLD go through the acceptance point with the axes the law
//! flies ([`Vehicle::propose_target_on`]). The pilot's rates are limited to half the certified
//! speed bound of each axis (the margin is for the transient of following a moving target; a
//! faster vehicle breaks the certificate's speed assumption and its failsafe acts), and a
//! target never leads the vehicle by more than the error at which the law, with the damping of
//! the commanded rate, saturates ((SAT + PD_KD rate) / PD_KP): a larger lead adds no force.
//!
//! Full stick is what the thrusters give the axis alone in MANUAL (as ArduSub), and the
//! saturation box of the axis (SAT_*, chosen by the level-flight envelope) in STABILIZE and
//! ALT_HOLD, whose stabiliser and depth law must keep their share: a BlueROV2 pushed at half its
//! surge thrust is far past its critical Munk speed and pitches out of any depth hold.
//!
//! An accepted MANUAL_CONTROL is also a heartbeat of its station for the GCS failsafe, as in
//! ArduSub (`ArduSub/GCS_MAVLink_Sub.cpp`, `sysid_mygcs_seen`).
//!
//! The pilot-input failsafe (`ArduSub/failsafe.cpp`, `failsafe_pilot_input_check`): once pilot
//! input has been heard, no MANUAL_CONTROL for FS_PILOT_TIMEOUT neutralises the sticks, says
//! "Lost manual control" and, with FS_PILOT_INPUT 2, disarms.

use super::{Mode, Vehicle, SYSTEM_ID};
use crate::control::{StateSample, Target};
use crate::model::wrap_angle;
use crate::params::{PilotInputAction, PilotParams};
use mavlink::dialects::common::{MavSeverity, MANUAL_CONTROL_DATA};
use mavlink::MavHeader;
use nalgebra::{Vector3, Vector6};
use rovbridge_core::ardusub::{AxisInputs, JoystickGains, PilotInput, RcOverride};
use std::time::Duration;

/// How long after the yaw stick is centred the heading still follows the vehicle, so that it
/// is not pulled back past where it stopped (`ArduSub/mode_stabilize.cpp`: 250 ms).
const YAW_SETTLE: Duration = Duration::from_millis(250);

/// The axes STABILIZE flies on its heading target: yaw only (roll and pitch are the
/// stabiliser's; no position target, so nothing for the acceptance point).
pub(super) const STABILIZE_AXES: [bool; 4] = [false, false, false, true];

/// The pilot's input and what the modes keep of it.
#[derive(Debug, Default)]
pub(super) struct Pilot {
    /// The latest MANUAL_CONTROL's axes.
    input: Option<PilotInput>,
    /// When it arrived (bridge clock).
    heard_at: Option<Duration>,
    /// The pilot-input failsafe has fired and no input has come since.
    lost: bool,
    /// STABILIZE's heading target (rad), set from the heading when the mode starts.
    heading: Option<f64>,
    /// When the yaw stick was last away from the centre.
    yaw_input_at: Option<Duration>,
}

impl Pilot {
    /// Forgets the held heading (a new mode or arming starts from where the vehicle points).
    pub(super) fn reset_heading(&mut self) {
        self.heading = None;
        self.yaw_input_at = None;
    }

    /// The sticks in force at `now`: neutral without input, after the failsafe, or once the
    /// input is older than `timeout` (s).
    fn sticks(&self, now: Duration, timeout: f64) -> PilotInput {
        match (self.input, self.heard_at) {
            (Some(i), Some(at)) if !self.lost && secs(now, at) <= timeout => i,
            _ => PilotInput::NEUTRAL,
        }
    }

    /// Whether the failsafe fires at `now`: input was heard, none for `timeout` (s), not yet
    /// fired. Firing latches until input comes again.
    fn times_out(&mut self, now: Duration, p: &PilotParams) -> bool {
        if p.input_action == PilotInputAction::Disabled || self.lost {
            return false;
        }
        let Some(at) = self.heard_at else {
            return false;
        };
        if secs(now, at) <= p.input_timeout {
            return false;
        }
        self.lost = true;
        true
    }
}

fn secs(now: Duration, then: Duration) -> f64 {
    now.saturating_sub(then).as_secs_f64()
}

/// [`axis_inputs_at`] at the boot gain (`Sub::init_joystick`).
#[cfg(test)]
pub fn axis_inputs(input: &PilotInput, p: &PilotParams) -> AxisInputs {
    axis_inputs_at(input, p, p.boot_gain())
}

/// ArduSub's normalised axis inputs for `input` at joystick gain `gain` (the boot gain, or the
/// one the gain buttons set) with JS_THR_GAIN; yaw scaled by ACRO_YAW_P / 4.5 as MANUAL does.
pub fn axis_inputs_at(input: &PilotInput, p: &PilotParams, gain: f64) -> AxisInputs {
    let gains = JoystickGains {
        gain,
        throttle_gain: p.throttle_gain,
    };
    AxisInputs::manual(&RcOverride::from_pilot(input, &gains))
}

/// MANUAL's body wrench: each input times what the thrusters give that axis alone (`capacity`,
/// [`crate::model::VehicleModel::axis_capacity`]); throttle up is -z (FRD).
pub fn manual_wrench(a: &AxisInputs, capacity: &[f64; 6], p: &PilotParams) -> Vector6<f64> {
    Vector6::new(
        a.forward * capacity[0],
        a.lateral * capacity[1],
        -a.throttle * capacity[2],
        a.roll * capacity[3],
        a.pitch * capacity[4],
        a.yaw * p.acro_yaw_p / 4.5 * capacity[5],
    )
}

/// The pilot's climb rate (m/s, up positive) from the throttle, after
/// `Sub::get_pilot_desired_climb_rate` (`ArduSub/Attitude.cpp`): 0 within THR_DZ of mid
/// throttle, then linear to PILOT_SPEED_UP at full throttle and to the descent rate at none.
/// The throttle is read as ArduSub's channel does, in 0..1000 over 1100..1900 µs.
pub fn climb_rate(a: &AxisInputs, p: &PilotParams) -> f64 {
    let control = (a.throttle + 1.0) * 500.0;
    let (top, bottom) = (500.0 + p.throttle_deadzone, 500.0 - p.throttle_deadzone);
    if control > top {
        p.speed_up * 0.01 * (control - top) / (1000.0 - top)
    } else if control < bottom && bottom > 0.0 {
        p.descent_rate() * (control - bottom) / bottom
    } else {
        0.0
    }
}

/// The pilot's yaw rate (rad/s, clockwise seen from above positive): the yaw channel as a
/// stick angle of ±4500 cdeg times ACRO_YAW_P in cdeg/s (`Sub::get_pilot_desired_yaw_rate`).
pub fn yaw_rate(a: &AxisInputs, p: &PilotParams) -> f64 {
    (a.yaw * 4500.0 * p.acro_yaw_p * 0.01).to_radians()
}

/// POSHOLD's horizontal velocity (m/s, world x and y): forward and lateral times PILOT_SPEED
/// in the body frame, turned by the heading (`ModePoshold::control_horizontal`).
pub fn horizontal_velocity(a: &AxisInputs, p: &PilotParams, heading: f64) -> [f64; 2] {
    let (fwd, lat) = (a.forward * p.speed * 0.01, a.lateral * p.speed * 0.01);
    let (s, c) = heading.sin_cos();
    [fwd * c - lat * s, fwd * s + lat * c]
}

/// Moves `from` at `rate` for `dt`, no further than `lead` from `at` (where the vehicle is).
fn advance(from: f64, rate: f64, dt: f64, at: f64, lead: f64) -> f64 {
    (from + rate * dt).clamp(at - lead, at + lead)
}

impl Vehicle {
    /// MANUAL_CONTROL: from the station that may command, for us; moves the held target of
    /// ALT_HOLD, POSHOLD and STABILIZE's heading.
    pub(super) fn handle_manual_control(&mut self, header: &MavHeader, m: &MANUAL_CONTROL_DATA) {
        if m.target != SYSTEM_ID {
            return;
        }
        let Ok(sysid) = u8::try_from(header.system_id) else {
            return;
        };
        // ArduSub takes MANUAL_CONTROL from SYSID_MYGCS only (GCS_MAVLink_Sub.cpp); with an
        // allow-list in force, from the stations on it.
        let allowed = match self.allow_list.in_force() {
            Some(ids) => ids.contains(&sysid),
            None => sysid == self.params.security.my_gcs,
        };
        if !allowed {
            return;
        }
        let dt = self
            .pilot
            .heard_at
            .map(|t| secs(self.now, t).min(self.params.pilot.input_timeout))
            .unwrap_or(0.0);
        self.pilot.input = Some(PilotInput {
            x: m.x,
            y: m.y,
            z: m.z,
            r: m.r,
        });
        self.pilot.heard_at = Some(self.now);
        self.pilot.lost = false;
        // "a RC override message is considered to be a 'heartbeat' from the ground station for
        // failsafe purposes" (ArduSub/GCS_MAVLink_Sub.cpp: sysid_mygcs_seen): it counts as the
        // station's heartbeat, under the heartbeat's own rule (Failsafes::gcs_heartbeat).
        self.failsafes
            .gcs_heartbeat(sysid, self.now, self.allow_list.in_force());
        self.handle_buttons(m.buttons);
        if self.armed {
            self.steer(dt);
        }
    }

    /// The sticks as axis inputs now (neutral without fresh input).
    fn pilot_axes(&self) -> AxisInputs {
        let p = &self.params.pilot;
        let sticks = self.pilot.sticks(self.now, p.input_timeout);
        axis_inputs_at(&sticks, p, self.joystick_gain())
    }

    /// Half the certified speed bound on axis `i` (x, y, z, yaw), or no limit without one.
    fn pilot_rate_limit(&self, i: usize) -> f64 {
        self.monitor
            .assumptions()
            .iter()
            .filter_map(|a| match *a {
                crate::certificate::Assumption::Speed { axis, bound } if axis.index() == i => {
                    Some(0.5 * bound)
                }
                _ => None,
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The farthest a target moving at `rate` may lead the vehicle on axis `i`.
    fn lead(&self, i: usize, rate: f64) -> f64 {
        let (k, d) = self.law.gains();
        (self.law.saturation()[i] + d[i] * rate.abs()) / k[i]
    }

    /// A heading target moved by the yaw stick for `dt`: at the pilot's rate while the stick is
    /// off centre, following the vehicle for [`YAW_SETTLE`] after, then held.
    fn steer_heading(&mut self, held: f64, heading: f64, rate: f64, dt: f64) -> f64 {
        let limit = self.pilot_rate_limit(3);
        let rate = rate.clamp(-limit, limit);
        let lead = self.lead(3, rate);
        if rate != 0.0 {
            self.pilot.yaw_input_at = Some(self.now);
            let ahead = wrap_angle(held - heading);
            return wrap_angle(heading + advance(ahead, rate, dt, 0.0, lead));
        }
        match self.pilot.yaw_input_at {
            Some(at) if self.now.saturating_sub(at) < YAW_SETTLE => heading,
            _ => held,
        }
    }

    /// Moves what the sticks move in the current mode by `dt` of input.
    fn steer(&mut self, dt: f64) {
        let Some(s) = self.fresh_state() else {
            return;
        };
        let a = self.pilot_axes();
        let p = self.params.pilot.clone();
        let rate = yaw_rate(&a, &p);
        match self.mode {
            Mode::Stabilize => {
                let held = self.pilot.heading.unwrap_or(s.eta[5]);
                self.pilot.heading = Some(self.steer_heading(held, s.eta[5], rate, dt));
            }
            Mode::AltHold | Mode::PosHold => {
                let Some(t) = self.acceptance.target() else {
                    return;
                };
                let mut next = t;
                let limit = self.pilot_rate_limit(2);
                let climb = climb_rate(&a, &p).clamp(-limit, limit);
                if climb != 0.0 {
                    let lead = self.lead(2, climb);
                    next.position.z = advance(t.position.z, -climb, dt, s.eta[2], lead);
                }
                next.yaw = self.steer_heading(t.yaw, s.eta[5], rate, dt);
                if self.mode == Mode::PosHold {
                    let v = horizontal_velocity(&a, &p, s.eta[5]);
                    for (i, vi) in v.into_iter().enumerate() {
                        let limit = self.pilot_rate_limit(i);
                        let vi = vi.clamp(-limit, limit);
                        if vi != 0.0 {
                            let lead = self.lead(i, vi);
                            next.position[i] = advance(t.position[i], vi, dt, s.eta[i], lead);
                        }
                    }
                } else {
                    // Not flown in ALT_HOLD: the target says where the vehicle is.
                    next.position.x = s.eta[0];
                    next.position.y = s.eta[1];
                }
                if next != t {
                    let flown = self.mode.flown_axes();
                    let _ = self.propose_target_on(next, flown, "MANUAL_CONTROL");
                }
            }
            _ => {}
        }
    }

    /// The command of a mode the pilot flies without a target (MANUAL, STABILIZE), or the
    /// pilot's share of a target mode's (the forward and lateral sticks in ALT_HOLD); `None`
    /// when the mode takes nothing from the sticks.
    pub(super) fn pilot_wrench(&self) -> Option<Vector6<f64>> {
        let a = self.pilot_axes();
        let p = &self.params.pilot;
        let sat = self.law.saturation();
        let boxed = [sat[0], sat[1], sat[2], 0.0, 0.0, sat[3]];
        match self.mode {
            Mode::Manual => Some(manual_wrench(&a, &self.law.model().axis_capacity(), p)),
            Mode::Stabilize => {
                let w = manual_wrench(&a, &boxed, p);
                Some(Vector6::new(w[0], w[1], w[2], 0.0, 0.0, 0.0))
            }
            Mode::AltHold => {
                let w = manual_wrench(&a, &boxed, p);
                Some(Vector6::new(w[0], w[1], 0.0, 0.0, 0.0, 0.0))
            }
            _ => None,
        }
    }

    /// STABILIZE's heading target (the heading when it started, until the yaw stick moves it).
    pub(super) fn stabilize_target(&mut self, sample: &StateSample) -> Target {
        let yaw = *self.pilot.heading.get_or_insert(sample.eta[5]);
        Target {
            position: Vector3::new(sample.eta[0], sample.eta[1], sample.eta[2]),
            yaw,
        }
    }

    /// Forgets STABILIZE's heading (a mode change or arming starts from the vehicle's).
    pub(super) fn reset_pilot_heading(&mut self) {
        self.pilot.reset_heading();
    }

    /// The pilot-input failsafe: said once, the sticks neutral, and with FS_PILOT_INPUT 2 a
    /// disarm.
    pub(super) fn check_pilot_input(&mut self) {
        let p = self.params.pilot.clone();
        if !self.pilot.times_out(self.now, &p) {
            return;
        }
        self.say(MavSeverity::MAV_SEVERITY_CRITICAL, "Lost manual control");
        if p.input_action == PilotInputAction::Disarm {
            let _ = self.set_armed(false);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(x: i16, y: i16, z: i16, r: i16) -> PilotInput {
        PilotInput { x, y, z, r }
    }

    #[test]
    fn manual_full_stick_at_the_default_gain_is_half_of_each_axis() {
        let p = PilotParams::default();
        let cap = [40.0, 40.0, 60.0, 5.0, 5.0, 10.0];
        let a = axis_inputs(&input(1000, -1000, 1000, 1000), &p);
        let w = manual_wrench(&a, &cap, &p);
        assert!(
            (w[0] - 20.0).abs() < 1e-9 && (w[1] + 20.0).abs() < 1e-9,
            "{w}"
        );
        assert!((w[2] + 30.0).abs() < 1e-9, "throttle up is -z: {w}");
        assert!((w[5] - 5.0).abs() < 1e-9, "{w}");
        let n = manual_wrench(&axis_inputs(&PilotInput::NEUTRAL, &p), &cap, &p);
        assert_eq!(n, Vector6::zeros());
    }

    #[test]
    fn climb_rate_has_a_dead_zone_and_reaches_the_pilot_speeds() {
        let p = PilotParams {
            gain_default: 1.0,
            ..PilotParams::default()
        };
        let rate = |z| climb_rate(&axis_inputs(&input(0, 0, z, 0), &p), &p);
        assert_eq!(rate(500), 0.0);
        assert_eq!(rate(590), 0.0, "inside THR_DZ");
        assert!((rate(1000) - 5.0).abs() < 1e-9);
        assert!((rate(0) + 5.0).abs() < 1e-9);
        assert!(rate(800) > 0.0 && rate(800) < 5.0);
    }

    #[test]
    fn yaw_rate_is_acro_yaw_p_times_the_stick_angle() {
        let p = PilotParams::default();
        // Default gain 0.5: full stick is norm 0.5 -> 2250 cdeg * 4.5 = 101.25 deg/s.
        let r = yaw_rate(&axis_inputs(&input(0, 0, 500, 1000), &p), &p);
        assert!((r.to_degrees() - 101.25).abs() < 1e-9, "{}", r.to_degrees());
        assert_eq!(yaw_rate(&axis_inputs(&PilotInput::NEUTRAL, &p), &p), 0.0);
    }

    #[test]
    fn poshold_sticks_move_in_the_body_frame() {
        let p = PilotParams::default();
        let a = axis_inputs(&input(1000, 0, 500, 0), &p);
        let v = horizontal_velocity(&a, &p, std::f64::consts::FRAC_PI_2);
        // Facing east, forward is +y at half of PILOT_SPEED (2 m/s).
        assert!(v[0].abs() < 1e-12 && (v[1] - 1.0).abs() < 1e-12, "{v:?}");
    }

    #[test]
    fn failsafe_needs_input_first_fires_once_and_rearms_on_input() {
        let p = PilotParams::default();
        let mut pilot = Pilot::default();
        let t = Duration::from_secs_f64;
        assert!(!pilot.times_out(t(100.0), &p), "no input heard yet");
        pilot.input = Some(input(500, 0, 500, 0));
        pilot.heard_at = Some(t(1.0));
        assert!(!pilot.times_out(t(3.9), &p));
        assert_eq!(pilot.sticks(t(3.9), 3.0).x, 500);
        assert!(pilot.times_out(t(4.1), &p));
        assert!(!pilot.times_out(t(5.0), &p), "once");
        assert_eq!(pilot.sticks(t(4.1), 3.0), PilotInput::NEUTRAL);
        let off = PilotParams {
            input_action: PilotInputAction::Disabled,
            ..p
        };
        let mut quiet = Pilot {
            heard_at: Some(t(0.0)),
            ..Pilot::default()
        };
        assert!(!quiet.times_out(t(10.0), &off));
    }
}
