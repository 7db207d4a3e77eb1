//! The single target-acceptance point. Every position target — SET_POSITION_TARGET_*, a mode's
//! hold or surface target, a mission item, DO_REPOSITION — is decided here, with the same
//! preconditions and the same certificate check; a refusal is said (at most once a second per
//! reason: `quiet`), an acceptance is answered by the target echo.
//!
//! The target in force is a private field of [`Acceptance`], written only by a decision that
//! accepted it, by a failsafe's override, and by [`Acceptance::stand_by`] where nothing is flown.

use super::decision::{GateAcceptance, GateDecision, TargetRefusal};
use super::failsafe::FailsafeCause;
use super::Vehicle;
use crate::certificate::Assumption;
use crate::control::{StateSample, Target};
use mavlink::dialects::common::MavSeverity;
use std::fmt;

/// What the certificate is asked about a target: the state relative to it, and the link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateQuery {
    /// e0 = eta - X_d on x, y, z (m) and yaw (rad, wrapped).
    pub error: [f64; 4],
    /// eta_dot on x, y, z (m/s) and yaw (rad/s), world frame.
    pub velocity: [f64; 4],
    /// Measured round-trip delay d(t) (s), if known.
    pub delay: Option<f64>,
    /// Measured delay rate d_dot (s/s), if known.
    pub delay_rate: Option<f64>,
    /// The vehicle's heading (rad): an underactuated vehicle's certificate judges the
    /// horizontal error along and across its body axes.
    pub heading: f64,
}

/// Decides whether a target may be flown from the current state (the DOA certificate).
pub trait TargetGate: Send {
    /// Accepted (with the figure to report) or refused (with the reason).
    fn decide(&self, query: &GateQuery) -> GateDecision;

    /// The assumptions the gate's verdicts rest on, for the run-time assumption monitor
    /// (none: the monitor checks the delay bounds of the params).
    fn assumptions(&self) -> Vec<Assumption> {
        Vec::new()
    }
}

/// How far (m) a target may lie from the reported x or y while those are not observed.
pub const HORIZONTAL_TOLERANCE: f64 = 0.01;

/// What the vehicle knows when a target is proposed.
#[derive(Debug, Clone, Copy)]
pub(super) struct Conditions {
    /// The plant-link failsafe is active.
    pub plant_lost: bool,
    /// The latest state, if fresh.
    pub state: Option<StateSample>,
    /// What the certificate failsafe latched on, if it is active.
    pub delay_failsafe: Option<FailsafeCause>,
    /// Measured round-trip delay (s).
    pub delay: Option<f64>,
    /// Measured delay rate (s/s).
    pub delay_rate: Option<f64>,
    /// The shallowest target depth accepted (m, NED z; 0 is the surface).
    pub min_depth: f64,
    /// The vehicle's x and y are observed (a position source); without one only targets at the
    /// reported x and y (depth and heading changes) are taken.
    pub horizontal_observed: bool,
    /// The axes (x, y, z, yaw) the law flies on the target: the certificate is asked about
    /// these only (an axis the pilot drives is neither the law's nor the certificate's).
    pub flown: [bool; 4],
}

/// The gate that decides targets and the target in force.
pub(super) struct Acceptance {
    gate: Box<dyn TargetGate>,
    target: Option<Target>,
}

impl Acceptance {
    /// No target yet; `gate` decides.
    pub(super) fn new(gate: Box<dyn TargetGate>) -> Self {
        Self { gate, target: None }
    }

    /// The target in force.
    pub(super) fn target(&self) -> Option<Target> {
        self.target
    }

    /// Puts a re-certified gate in force; the target stays.
    pub(super) fn replace_gate(&mut self, gate: Box<dyn TargetGate>) {
        self.gate = gate;
    }

    /// The assumptions of the gate in force.
    pub(super) fn assumptions(&self) -> Vec<Assumption> {
        self.gate.assumptions()
    }

    /// Decides `target` under `now`; an accepted target is in force at once, a refused one
    /// changes nothing.
    pub(super) fn decide(
        &mut self,
        target: Target,
        now: &Conditions,
    ) -> Result<GateAcceptance, TargetRefusal> {
        let accepted = self.judge(&target, now)?;
        self.target = Some(target);
        Ok(accepted)
    }

    /// A failsafe's target (or none), in force without the gate: safety actions are the way
    /// out when the certificate's assumptions no longer hold.
    pub(super) fn override_by_failsafe(&mut self, target: Option<Target>) {
        self.target = target;
    }

    /// A target that is not flown, without the gate: none for a mode without position control,
    /// or the target a position mode entered while disarmed keeps until arming decides it.
    /// Returns the target it replaces.
    pub(super) fn stand_by(&mut self, target: Option<Target>) -> Option<Target> {
        std::mem::replace(&mut self.target, target)
    }

    fn judge(&self, target: &Target, now: &Conditions) -> Result<GateAcceptance, TargetRefusal> {
        if !target.position.iter().all(|x| x.is_finite()) || !target.yaw.is_finite() {
            return Err(TargetRefusal::NonFinite);
        }
        if target.position.z < now.min_depth {
            return Err(TargetRefusal::AboveSurface {
                z: target.position.z,
                min: now.min_depth,
            });
        }
        if now.plant_lost {
            return Err(TargetRefusal::PlantLinkLost);
        }
        let Some(state) = now.state else {
            return Err(TargetRefusal::NoFreshState);
        };
        if let Some(v) = now.delay_failsafe {
            return Err(TargetRefusal::Failsafe(v));
        }
        let moves_horizontally = (now.flown[0] || now.flown[1])
            && ((target.position.x - state.eta[0]).abs() > HORIZONTAL_TOLERANCE
                || (target.position.y - state.eta[1]).abs() > HORIZONTAL_TOLERANCE);
        if !now.horizontal_observed && moves_horizontally {
            return Err(TargetRefusal::HorizontalUnobserved);
        }
        let eta_dot = state.eta_dot();
        let only_flown =
            |v: [f64; 4]| std::array::from_fn(|i| if now.flown[i] { v[i] } else { 0.0 });
        let query = GateQuery {
            error: only_flown(target.error(&state.eta)),
            velocity: only_flown([eta_dot[0], eta_dot[1], eta_dot[2], eta_dot[5]]),
            delay: now.delay,
            delay_rate: now.delay_rate,
            heading: state.eta[5],
        };
        self.gate.decide(&query).map_err(TargetRefusal::Gate)
    }
}

impl Vehicle {
    /// Proposes `target` from `source`. On acceptance it becomes the active target and is
    /// echoed at once (POSITION_TARGET_*), and the certificate's verdict is returned; on refusal
    /// nothing changes and a STATUSTEXT says why.
    pub fn propose_target(
        &mut self,
        target: Target,
        source: &str,
    ) -> Result<GateAcceptance, TargetRefusal> {
        self.decide_target(target, [true; 4], source, true)
    }

    /// [`Self::propose_target`] for a target the law flies on the axes `flown` only (x, y, z,
    /// yaw; ALT_HOLD's depth and heading): the certificate is asked about those axes.
    pub(super) fn propose_target_on(
        &mut self,
        target: Target,
        flown: [bool; 4],
        source: &str,
    ) -> Result<GateAcceptance, TargetRefusal> {
        self.decide_target(target, flown, source, true)
    }

    /// A step of a moving setpoint (`motion`): decided exactly as [`Vehicle::propose_target`]
    /// decides, not echoed (the POSITION_TARGET streams show it; an echo per state sample would
    /// fill the link).
    pub(super) fn propose_step(
        &mut self,
        target: Target,
        source: &str,
    ) -> Result<GateAcceptance, TargetRefusal> {
        self.decide_target(target, [true; 4], source, false)
    }

    fn decide_target(
        &mut self,
        target: Target,
        flown: [bool; 4],
        source: &str,
        echo: bool,
    ) -> Result<GateAcceptance, TargetRefusal> {
        let now = Conditions {
            flown,
            plant_lost: self.failsafes.plant_lost(),
            state: self.fresh_state(),
            delay_failsafe: self.failsafes.delay_violation(),
            delay: self.delay.delay(),
            delay_rate: self.delay.rate(),
            min_depth: self.params.control.min_target_depth,
            horizontal_observed: self.horizontal_observed,
        };
        match self.acceptance.decide(target, &now) {
            Ok(accepted) => {
                // No STATUSTEXT: the POSITION_TARGET echo is the answer (at 20 Hz of setpoints a
                // text each would fill a radio link); the log keeps the decision.
                self.counters.targets_accepted += 1;
                let p = target.position;
                tracing::debug!(
                    "Target accepted ({source}): {:.2} {:.2} {:.2} yaw {:.0}deg; {accepted}",
                    p.x,
                    p.y,
                    p.z,
                    target.yaw.to_degrees()
                );
                if echo {
                    self.echo_target();
                }
                Ok(accepted)
            }
            Err(refusal) => {
                self.refuse_target(format_args!("{source}: {refusal}"));
                Err(refusal)
            }
        }
    }

    /// Counts and says a refused target, at most once a second per reason (the repeats are
    /// counted and said with the next one: `quiet`).
    pub(super) fn refuse_target(&mut self, reason: impl fmt::Display) {
        self.counters.targets_refused += 1;
        let text = format!("Target refused: {reason}");
        if let Some(said) = self.refusals.offer(&text, self.now) {
            self.say(MavSeverity::MAV_SEVERITY_WARNING, &said);
        } else {
            tracing::debug!("{text}");
        }
    }
}
