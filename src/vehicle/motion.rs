//! Moving setpoints: a target that moves at a commanded rate, one step per state sample, every
//! step proposed through the acceptance point (so each is decided by the certificate and the
//! run-time checks). Two kinds: a GUIDED velocity / yaw-rate target (`guided_velocity`) and an
//! AUTO leg flown at the DO_CHANGE_SPEED speed (`mission`).
//!
//! The motion never owns the target: it keeps the target it last put in force, and when the
//! target in force is another one (a new position target, a mode's hold, a failsafe) or the
//! vehicle is disarmed, the motion is over. A refused step ends it too, the last accepted
//! target staying in force (the vehicle holds there).

use super::{Mode, Vehicle};
use crate::axis::Axis;
use crate::certificate::Assumption;
use crate::control::{Stamp, StateSample, Target};
use crate::model::wrap_angle;
use mavlink::dialects::common::MavSeverity;
use nalgebra::Vector3;
use std::time::Duration;

/// How the yaw of a moving setpoint changes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum YawMotion {
    /// Kept where it is.
    Keep,
    /// Set to this heading (rad).
    Angle(f64),
    /// Turned at this rate (rad/s).
    Rate(f64),
}

/// What moves the setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// A GUIDED velocity target: world NED velocity (m/s), the yaw's motion, and when (bridge
    /// clock) the target last arrived (it stops after [`VELOCITY_TIMEOUT`] without a new one).
    Velocity {
        /// m/s, NED.
        velocity: Vector3<f64>,
        /// The yaw's motion.
        yaw: YawMotion,
        /// When the target last arrived.
        refreshed: Duration,
    },
    /// An AUTO leg: toward `goal` at `speed` m/s.
    Leg {
        /// Where the leg ends.
        goal: Target,
        /// m/s along the leg.
        speed: f64,
    },
}

/// ArduSub stops a velocity target that is not renewed for 3 s (`ArduSub/mode_guided.cpp`,
/// GUIDED_POSVEL_TIMEOUT_MS).
pub const VELOCITY_TIMEOUT: Duration = Duration::from_secs(3);

impl Motion {
    /// The setpoint `dt` seconds after `from`, and whether a leg has reached its goal.
    pub fn next(&self, from: &Target, dt: f64) -> (Target, bool) {
        match *self {
            Self::Velocity { velocity, yaw, .. } => {
                let yaw = match yaw {
                    YawMotion::Keep => from.yaw,
                    YawMotion::Angle(a) => a,
                    YawMotion::Rate(r) => from.yaw + r * dt,
                };
                let t = Target {
                    position: from.position + velocity * dt,
                    yaw: wrap_angle(yaw),
                };
                (t, false)
            }
            Self::Leg { goal, speed } => {
                let d = goal.position - from.position;
                let step = speed * dt;
                if d.norm() <= step {
                    return (goal, true);
                }
                let t = Target {
                    position: from.position + d * (step / d.norm()),
                    yaw: goal.yaw,
                };
                (t, false)
            }
        }
    }
}

/// A motion in progress and its bookkeeping.
#[derive(Debug, Clone, Copy)]
pub(super) struct Moving {
    pub motion: Motion,
    /// The stamp of the sample the last step was taken on.
    last: Option<Stamp>,
    /// The target the motion last put in force.
    set: Target,
}

impl Moving {
    /// A motion starting from the target in force `from`.
    pub fn new(motion: Motion, from: Target) -> Self {
        Self {
            motion,
            last: None,
            set: from,
        }
    }
}

impl Moving {
    /// Replaces the motion (a renewed velocity target), moving on from `from` (the target in
    /// force) with the step timing kept.
    pub fn renew(&mut self, motion: Motion, from: Option<Target>) {
        self.motion = motion;
        if let Some(t) = from {
            self.set = t;
        }
    }
}

/// The largest speed on each axis (x, y, z in m/s, yaw in rad/s) the certificate's assumptions
/// allow: `None` where it names no bound.
pub fn certified_speeds(assumptions: &[Assumption]) -> [Option<f64>; 4] {
    let mut out = [None; 4];
    let mut put = |i: usize, b: f64| out[i] = Some(out[i].map_or(b, |o: f64| o.min(b)));
    for a in assumptions {
        match *a {
            Assumption::Speed { axis, bound } => {
                let i = match axis {
                    Axis::X => 0,
                    Axis::Y => 1,
                    Axis::Z => 2,
                    Axis::Yaw => 3,
                };
                put(i, bound);
            }
            Assumption::CoupledYawRate { bound } => put(3, bound),
            _ => {}
        }
    }
    out
}

/// Checks a commanded world velocity and yaw rate against the certified speeds; the error says
/// which axis and both figures.
pub fn check_speeds(
    velocity: &Vector3<f64>,
    yaw_rate: f64,
    bounds: &[Option<f64>; 4],
) -> Result<(), String> {
    let asked = [velocity.x, velocity.y, velocity.z, yaw_rate];
    for (i, (v, b)) in asked.iter().zip(bounds).enumerate() {
        if let Some(b) = b {
            if v.abs() > *b {
                let (name, unit) = match i {
                    0 => ("x", "m/s"),
                    1 => ("y", "m/s"),
                    2 => ("z", "m/s"),
                    _ => ("yaw", "rad/s"),
                };
                return Err(format!(
                    "{name} speed {:.2} {unit} above the certified {b:.2}",
                    v.abs()
                ));
            }
        }
    }
    Ok(())
}

impl Vehicle {
    /// The certified speed bounds of the gate in force.
    pub(super) fn certified_speeds(&self) -> [Option<f64>; 4] {
        certified_speeds(&self.acceptance.assumptions())
    }

    /// Starts `motion` from the target in force (none: nothing to move from, refused).
    pub(super) fn start_motion(&mut self, motion: Motion) -> Result<(), String> {
        let from = self
            .acceptance
            .target()
            .ok_or("no target in force to move from")?;
        self.motion = Some(Moving::new(motion, from));
        Ok(())
    }

    /// Whether an AUTO leg is still moving toward its goal.
    pub(super) fn leg_moving(&self) -> bool {
        matches!(
            self.motion,
            Some(Moving {
                motion: Motion::Leg { .. },
                ..
            })
        )
    }

    /// One step of the motion in progress on the sample `s`.
    pub(super) fn motion_on_sample(&mut self, s: &StateSample) {
        let Some(mut m) = self.motion else {
            return;
        };
        let wanted_mode = match m.motion {
            Motion::Velocity { .. } => Mode::Guided,
            Motion::Leg { .. } => Mode::Auto,
        };
        if !self.armed || self.mode != wanted_mode || self.acceptance.target() != Some(m.set) {
            tracing::debug!(
                armed = self.armed,
                mode = self.mode.name(),
                "moving setpoint ended: the target in force is another one"
            );
            self.motion = None; // something else owns the target now
            return;
        }
        if let Motion::Velocity { refreshed, .. } = m.motion {
            if self.now.saturating_sub(refreshed) > VELOCITY_TIMEOUT {
                self.motion = None;
                self.say(
                    MavSeverity::MAV_SEVERITY_INFO,
                    "Velocity target timed out: holding",
                );
                return;
            }
        }
        let Some(last) = m.last else {
            m.last = Some(s.stamp);
            self.motion = Some(m);
            return;
        };
        let dt = s.stamp.secs_since(last).max(0.0);
        let (next, arrived) = m.motion.next(&m.set, dt);
        let source = match m.motion {
            Motion::Velocity { .. } => "velocity target".to_string(),
            Motion::Leg { .. } => format!("mission item {} leg", self.mission.current()),
        };
        match self.propose_step(next, &source) {
            Ok(_) => {
                m.last = Some(s.stamp);
                m.set = next;
                if arrived {
                    tracing::debug!("moving setpoint arrived after a step of {dt:.3} s");
                }
                self.motion = (!arrived).then_some(m);
            }
            Err(refusal) => {
                self.motion = None;
                match m.motion {
                    Motion::Velocity { .. } => self.say(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        "Velocity target stopped: holding",
                    ),
                    Motion::Leg { .. } => self.pause_mission(&refusal.to_string()),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, yaw: f64) -> Target {
        Target {
            position: Vector3::new(x, 0.0, 1.0),
            yaw,
        }
    }

    #[test]
    fn a_leg_moves_at_its_speed_and_ends_on_the_goal() {
        let m = Motion::Leg {
            goal: at(1.0, 0.5),
            speed: 0.5,
        };
        let (t, done) = m.next(&at(0.0, 0.0), 0.2);
        assert!((t.position.x - 0.1).abs() < 1e-12 && !done);
        let (t, done) = m.next(&at(0.95, 0.0), 0.2);
        assert_eq!((t, done), (at(1.0, 0.5), true));
    }

    #[test]
    fn a_velocity_moves_the_position_and_turns_the_yaw() {
        let m = Motion::Velocity {
            velocity: Vector3::new(0.2, -0.1, 0.0),
            yaw: YawMotion::Rate(0.5),
            refreshed: Duration::ZERO,
        };
        let (t, done) = m.next(&at(1.0, 3.0), 0.5);
        assert!(!done);
        assert!((t.position - Vector3::new(1.1, -0.05, 1.0)).norm() < 1e-12);
        assert!((t.yaw - wrap_angle(3.25)).abs() < 1e-12, "wrapped");
    }

    #[test]
    fn speeds_above_the_certified_bounds_are_named() {
        let a = [
            Assumption::Speed {
                axis: Axis::X,
                bound: 0.8,
            },
            Assumption::CoupledYawRate { bound: 0.3 },
        ];
        let b = certified_speeds(&a);
        assert_eq!(b, [Some(0.8), None, None, Some(0.3)]);
        assert!(check_speeds(&Vector3::new(0.5, 9.0, 0.0), 0.1, &b).is_ok());
        let e = check_speeds(&Vector3::new(-1.0, 0.0, 0.0), 0.0, &b).unwrap_err();
        assert!(
            e.contains("x speed 1.00 m/s above the certified 0.80"),
            "{e}"
        );
        let e = check_speeds(&Vector3::zeros(), 0.5, &b).unwrap_err();
        assert!(e.contains("yaw"), "{e}");
    }
}
