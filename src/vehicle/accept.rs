//! The single target-acceptance point. Every position target — SET_POSITION_TARGET_*, a mode's
//! hold or surface target, a mission item, DO_REPOSITION — is decided here, with the same
//! preconditions and the same certificate check, and the outcome is always said.

use super::{Dest, Vehicle};
use crate::control::Target;
use mavlink::dialects::common::MavSeverity;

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
}

/// Decides whether a target may be flown from the current state (the DOA certificate).
pub trait TargetGate: Send {
    /// `Ok(figure)` to accept (the figure is reported), `Err(reason)` to refuse.
    fn decide(&self, query: &GateQuery) -> Result<String, String>;
}

impl Vehicle {
    /// Proposes `target` from `source`. On acceptance it becomes the active target and is
    /// echoed at once; on refusal nothing changes. Either way a STATUSTEXT says what happened.
    pub fn propose_target(&mut self, target: Target, source: &str) -> Result<(), String> {
        let result = self.judge(&target);
        match &result {
            Ok(figure) => {
                self.target = Some(target);
                self.counters.targets_accepted += 1;
                let p = target.position;
                self.say(
                    MavSeverity::MAV_SEVERITY_INFO,
                    &format!(
                        "Target accepted ({source}): {:.2} {:.2} {:.2} yaw {:.0}deg; {figure}",
                        p.x,
                        p.y,
                        p.z,
                        target.yaw.to_degrees()
                    ),
                );
                self.echo_target();
            }
            Err(reason) => {
                let reason = format!("{source}: {reason}");
                self.refuse_target(&reason);
            }
        }
        result.map(|_| ())
    }

    fn judge(&self, target: &Target) -> Result<String, String> {
        if !target.position.iter().all(|x| x.is_finite()) || !target.yaw.is_finite() {
            return Err("target has a NaN or infinite field".into());
        }
        if self.plant_fs.active {
            return Err("plant link lost".into());
        }
        let Some(state) = self.fresh_state() else {
            return Err("no fresh vehicle state".into());
        };
        if let Some(reason) = &self.delay_reason {
            return Err(format!("delay failsafe: {reason}"));
        }
        let eta_dot = state.eta_dot();
        let query = GateQuery {
            error: target.error(&state.eta),
            velocity: [eta_dot[0], eta_dot[1], eta_dot[2], eta_dot[5]],
            delay: self.delay.delay(),
            delay_rate: self.delay.rate(),
        };
        self.gate.decide(&query)
    }

    /// Whether a message to `dest` is waiting (for tests of the outbox).
    pub fn has_outgoing(&self, dest: Dest) -> bool {
        self.outbox.iter().any(|(d, _)| *d == dest)
    }
}
