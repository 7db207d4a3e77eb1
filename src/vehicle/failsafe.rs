//! The failsafes (plant link lost, delay outside the certified bounds, ground-station heartbeat
//! lost) as a pure state machine: [`Failsafes::check`] takes what the vehicle observed and returns
//! [`FailsafeEvent`]s, what to say and which action to run; the [`Vehicle`] applies them, in order.
//!
//! Any assumption of the certificate broken (`monitor`: d > d2, the delay rate, the age of the
//! force, a stall of the bridge, a speed, the tilt, the gains, ...) acts at once, with one
//! STATUSTEXT that names the assumption and the configured action: there is no grace above a
//! certified bound. `delay_grace` only delays the action for d < d1, which the `global`
//! certificate does not assume. [`LoopWatch`] watches the bridge's own period from its clock.
//! Hold holds where the vehicle is when the failsafe fires.

use super::monitor::{Breach, Observation};
use super::target::{hold_at, surface_at};
use super::{Mode, Vehicle};
use crate::control::{DelayMonitor, Violation};
use crate::params::{FailsafeAction, FailsafeParams};
use mavlink::dialects::common::MavSeverity;
use std::collections::BTreeSet;
use std::time::Duration;

/// Why the certificate failsafe fires.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FailsafeCause {
    /// An assumption of the certificate is broken: acted on at once.
    Broken(Breach),
    /// d < d1, which the `global` certificate does not assume: acted on after `delay_grace`.
    BelowD1(Violation),
}

impl FailsafeCause {
    /// Whether the action runs at once (a certified assumption broken).
    fn at_once(&self) -> bool {
        matches!(self, Self::Broken(_))
    }
}

impl std::fmt::Display for FailsafeCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Broken(b) => b.fmt(f),
            Self::BelowD1(v) => v.fmt(f),
        }
    }
}

/// Bookkeeping for one condition.
#[derive(Debug, Clone, Copy, Default)]
struct Condition {
    /// Since when (bridge clock) the condition holds; None when it does not.
    bad_since: Option<Duration>,
    /// Since when it has been fine again while still latched.
    ok_since: Option<Duration>,
    /// Latched: announced and not yet cleared.
    active: bool,
    /// The configured action has run.
    acted: bool,
}

/// What a [`Failsafes::check`] asks the vehicle to do.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum FailsafeEvent {
    /// A failsafe begins: say this at CRITICAL.
    Announced(String),
    /// A failsafe is over: say this at INFO.
    Cleared(&'static str),
    /// Run `action` for the failsafe `what` (only on an armed vehicle if `only_if_armed`).
    Act {
        /// The configured action.
        action: FailsafeAction,
        /// The failsafe, as the STATUSTEXT names it.
        what: &'static str,
        /// Whether a disarmed vehicle skips the action.
        only_if_armed: bool,
    },
}

/// The three failsafes' latches, and the ground-station heartbeat they watch.
#[derive(Debug, Default)]
pub(super) struct Failsafes {
    plant: Condition,
    delay: Condition,
    gcs: Condition,
    /// What the certificate failsafe latched on, for refusals.
    delay_violation: Option<FailsafeCause>,
    /// The ground station whose heartbeat counts, and when it was last heard.
    gcs_heartbeat: Option<(u8, Duration)>,
}

/// The bridge's own period: when it last ran, and a stall not yet handed to the failsafes.
#[derive(Debug, Default)]
pub(super) struct LoopWatch {
    last: Option<Duration>,
    stall: Option<Violation>,
}

impl LoopWatch {
    /// The bridge runs at `now`; with the plant link `live`, a gap since it last ran beyond the
    /// monitor's limit is a stall (kept until [`LoopWatch::take`]).
    pub(super) fn observe(&mut self, now: Duration, live: bool, delay: &DelayMonitor) {
        if let Some(last) = self.last.filter(|_| live) {
            let gap = now.saturating_sub(last).as_secs_f64();
            if let Some(v) = delay.stall_violation(gap) {
                self.stall = Some(v);
            }
        }
        self.last = Some(now);
    }

    /// The stall seen since the last call, if any.
    pub(super) fn take(&mut self) -> Option<Violation> {
        self.stall.take()
    }
}

impl Failsafes {
    /// Why a failsafe is active (the first of plant link, delay, ground station), if one is.
    pub(super) fn active_reason(&self) -> Option<String> {
        if self.plant.active {
            return Some("plant link lost".into());
        }
        if self.delay.active {
            return Some(match self.delay_violation {
                Some(v) => v.to_string(),
                None => "certificate".into(),
            });
        }
        self.gcs.active.then(|| "GCS heartbeat lost".into())
    }

    /// Whether any failsafe is active (HEARTBEAT shows CRITICAL).
    pub(super) fn any_active(&self) -> bool {
        self.delay.active || self.plant.active || self.gcs.active
    }

    /// Whether the plant-link failsafe is active (no thrust, no targets).
    pub(super) fn plant_lost(&self) -> bool {
        self.plant.active
    }

    /// Why the certificate failsafe is active, if it is.
    pub(super) fn delay_violation(&self) -> Option<FailsafeCause> {
        self.delay_violation
    }

    /// A ground-station heartbeat from `sysid` at `now`. With an allow-list (`allowed`), the
    /// allowed ground stations' heartbeats count; without one, only the ground station seen
    /// first. Another system's heartbeats (a companion, a stranger) must not keep it quiet.
    pub(super) fn gcs_heartbeat(
        &mut self,
        sysid: u8,
        now: Duration,
        allowed: Option<&BTreeSet<u8>>,
    ) {
        let counts = match allowed {
            Some(allowed) => allowed.contains(&sysid),
            None => self.gcs_heartbeat.is_none_or(|(first, _)| first == sysid),
        };
        if counts {
            self.gcs_heartbeat = Some((sysid, now));
        }
    }

    /// The allow-list changed to `ids`: a station that may no longer command no longer keeps
    /// the GCS failsafe quiet; the failsafe waits for an allowed one's heartbeat, as after a
    /// start.
    pub(super) fn allow_only(&mut self, ids: &BTreeSet<u8>) {
        if let Some((sysid, _)) = self.gcs_heartbeat {
            if !ids.contains(&sysid) {
                self.gcs_heartbeat = None;
            }
        }
    }

    /// Advances the failsafes to `now`: `last_sample_at` is when the latest state sample
    /// arrived, `violation` the assumption broken now (if any).
    pub(super) fn check(
        &mut self,
        now: Duration,
        last_sample_at: Option<Duration>,
        violation: Option<FailsafeCause>,
        fs: &FailsafeParams,
    ) -> Vec<FailsafeEvent> {
        let mut events = Vec::new();
        let secs_since = |t: Duration| now.saturating_sub(t).as_secs_f64();
        // Plant link: no state sample for plant_timeout.
        let plant_lost = last_sample_at.is_some_and(|at| secs_since(at) > fs.plant_timeout);
        if plant_lost && !self.plant.active {
            self.plant.active = true;
            events.push(FailsafeEvent::Announced(format!(
                "Failsafe: plant link lost (no state for {:.1}s)",
                fs.plant_timeout
            )));
        } else if !plant_lost && self.plant.active && last_sample_at.is_some() {
            self.plant.active = false;
            events.push(FailsafeEvent::Cleared("Failsafe cleared: plant link back"));
        }
        // The certificate's assumptions (and d1).
        if let Some(v) = violation {
            let since = *self.delay.bad_since.get_or_insert(now);
            self.delay.ok_since = None;
            if !self.delay.active {
                self.delay.active = true;
                self.delay_violation = Some(v);
                events.push(FailsafeEvent::Announced(format!(
                    "Failsafe: {v}; action {:?}",
                    fs.delay_action
                )));
            }
            let at_once = v.at_once();
            if !self.delay.acted && (at_once || secs_since(since) >= fs.delay_grace) {
                self.delay.acted = true;
                events.push(FailsafeEvent::Act {
                    action: fs.delay_action,
                    what: "certificate",
                    only_if_armed: true,
                });
            }
        } else if self.delay.active {
            self.delay.bad_since = None;
            let ok = *self.delay.ok_since.get_or_insert(now);
            if secs_since(ok) >= fs.delay_clear {
                self.delay = Condition::default();
                self.delay_violation = None;
                events.push(FailsafeEvent::Cleared(
                    "Failsafe cleared: certificate assumptions hold",
                ));
            }
        }
        // Ground-station heartbeat (only after one was seen).
        if let Some((sysid, at)) = self.gcs_heartbeat {
            let lost = secs_since(at) > fs.gcs_timeout;
            if lost && !self.gcs.active && fs.gcs_action != FailsafeAction::Disabled {
                self.gcs.active = true;
                events.push(FailsafeEvent::Announced(format!(
                    "Failsafe: GCS {sysid} heartbeat lost"
                )));
                events.push(FailsafeEvent::Act {
                    action: fs.gcs_action,
                    what: "GCS",
                    only_if_armed: true,
                });
            } else if !lost && self.gcs.active {
                self.gcs = Condition::default();
                events.push(FailsafeEvent::Cleared(
                    "Failsafe cleared: GCS heartbeat back",
                ));
            }
        }
        events
    }
}

impl Vehicle {
    /// Runs the assumption monitor and the failsafes on what the vehicle observed by now and
    /// applies their events.
    pub(super) fn check_failsafes(&mut self) {
        let last_sample_at = self.latest.map(|l| l.at);
        // A stall, or a gap between samples so long that the force in force is older than d2:
        // both measure on the bridge's clock, meaningless when the vehicle's clock stands still.
        let gap = last_sample_at
            .filter(|_| !self.lockstep)
            .map(|at| self.now.saturating_sub(at).as_secs_f64());
        let stall = self.watch.take().filter(|_| !self.lockstep);
        let clock = stall.or_else(|| gap.and_then(|g| self.delay.gap_violation(g)));
        // The motion is the certificate's only while the law flies a decided target: armed in
        // a position-controlled mode. Disarmed or in MANUAL (a buoyant vehicle rising faster
        // than the certified speed, say) it is no breach; the delay, the gains and the model
        // are checked always, so arming stays refused while they are broken.
        let flying = self.armed && self.mode.is_position_controlled();
        let sample = self.latest.map(|l| l.sample).filter(|_| flying);
        let status = self.monitor.evaluate(&Observation {
            delay: &self.delay,
            clock,
            state: sample.as_ref(),
            flown: self.mode.flown_axes(),
            law: &self.law,
        });
        self.cert_use = status.use_fraction;
        // d < d1 is no assumption of `global`; it keeps its grace.
        let below_d1 = match self.delay.violation() {
            Some(v @ Violation::BelowD1 { .. }) => Some(FailsafeCause::BelowD1(v)),
            _ => None,
        };
        let violation = status.breach.map(FailsafeCause::Broken).or(below_d1);
        let events =
            self.failsafes
                .check(self.now, last_sample_at, violation, &self.params.failsafe);
        self.check_pilot_input();
        for event in events {
            match event {
                FailsafeEvent::Announced(text) => {
                    self.say(MavSeverity::MAV_SEVERITY_CRITICAL, &text);
                }
                FailsafeEvent::Cleared(text) => self.say(MavSeverity::MAV_SEVERITY_INFO, text),
                FailsafeEvent::Act {
                    action,
                    what,
                    only_if_armed,
                } => {
                    if self.armed || !only_if_armed {
                        self.run_failsafe_action(action, what);
                    }
                }
            }
        }
    }

    /// Runs a failsafe action. Safety actions set their target directly: they are the way out
    /// when the certificate's assumptions no longer hold, so they do not ask the gate.
    fn run_failsafe_action(&mut self, action: FailsafeAction, what: &str) {
        match action {
            FailsafeAction::Disabled | FailsafeAction::Warn => {}
            FailsafeAction::Disarm => {
                let _ = self.set_armed(false);
            }
            FailsafeAction::Hold => {
                // Where the vehicle is now, not the target it was flying to (ArduSub's POSHOLD).
                let hold = self.latest.map(|l| hold_at(&l.sample));
                self.acceptance.override_by_failsafe(hold);
                self.mode = Mode::PosHold;
            }
            FailsafeAction::Surface => {
                if let Some(l) = self.latest {
                    let up = surface_at(&l.sample, self.surface_depth());
                    self.acceptance.override_by_failsafe(Some(up));
                    self.mode = Mode::Surface;
                }
            }
        }
        self.say(
            MavSeverity::MAV_SEVERITY_CRITICAL,
            &format!("Failsafe {what}: action {action:?}"),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> FailsafeParams {
        FailsafeParams {
            gcs_action: FailsafeAction::Hold,
            gcs_timeout: 5.0,
            delay_action: FailsafeAction::Surface,
            delay_grace: 1.0,
            delay_clear: 2.0,
            plant_timeout: 1.0,
        }
    }

    fn at(secs: f64) -> Duration {
        Duration::from_secs_f64(secs)
    }

    #[test]
    fn plant_link_loss_is_announced_once_and_cleared_by_a_sample() {
        let mut f = Failsafes::default();
        let p = params();
        assert!(f.check(at(0.5), Some(at(0.0)), None, &p).is_empty());
        let events = f.check(at(1.5), Some(at(0.0)), None, &p);
        assert!(
            matches!(&events[..], [FailsafeEvent::Announced(t)] if t.contains("plant link lost"))
        );
        assert!(f.plant_lost() && f.any_active());
        assert!(
            f.check(at(2.0), Some(at(0.0)), None, &p).is_empty(),
            "latched"
        );
        let events = f.check(at(2.0), Some(at(2.0)), None, &p);
        assert_eq!(
            events,
            [FailsafeEvent::Cleared("Failsafe cleared: plant link back")]
        );
        assert!(!f.any_active());
    }

    #[test]
    fn below_d1_acts_once_after_its_grace_and_clears_after_its_clear_time() {
        let mut f = Failsafes::default();
        let p = params();
        let v = FailsafeCause::BelowD1(Violation::BelowD1 {
            delay: 0.01,
            d1: 0.02,
        });
        let events = f.check(at(10.0), Some(at(10.0)), Some(v), &p);
        assert!(matches!(&events[..], [FailsafeEvent::Announced(_)]));
        assert_eq!(f.delay_violation(), Some(v));
        let act = FailsafeEvent::Act {
            action: FailsafeAction::Surface,
            what: "certificate",
            only_if_armed: true,
        };
        assert_eq!(f.check(at(11.0), Some(at(11.0)), Some(v), &p), [act]);
        assert!(
            f.check(at(12.0), Some(at(12.0)), Some(v), &p).is_empty(),
            "acts once"
        );
        assert!(
            f.check(at(12.5), Some(at(12.5)), None, &p).is_empty(),
            "not yet clear"
        );
        assert_eq!(
            f.check(at(14.5), Some(at(14.5)), None, &p),
            [FailsafeEvent::Cleared(
                "Failsafe cleared: certificate assumptions hold"
            )]
        );
        assert_eq!(f.delay_violation(), None);
    }

    #[test]
    fn a_certified_assumption_broken_acts_at_once_whatever_the_grace() {
        use crate::axis::Axis;
        use crate::certificate::Assumption;
        use crate::vehicle::monitor::Found;
        let p = params();
        let delay = |v| Breach {
            assumption: Assumption::DelayBound { d1: 0.0, d2: 0.2 },
            found: Found::Delay(v),
        };
        let certified = [
            delay(Violation::AboveD2 {
                delay: 0.207,
                d2: 0.2,
            }),
            delay(Violation::RateAboveMu2 {
                rate: 0.3,
                mu2: 0.1,
            }),
            delay(Violation::ForceAge { age: 0.21, d2: 0.2 }),
            delay(Violation::Stall {
                gap: 2.0,
                limit: 0.3,
            }),
            Breach {
                assumption: Assumption::Speed {
                    axis: Axis::X,
                    bound: 0.6,
                },
                found: Found::Value(0.9),
            },
        ];
        for b in certified {
            let mut f = Failsafes::default();
            let v = FailsafeCause::Broken(b);
            let events = f.check(at(10.0), Some(at(10.0)), Some(v), &p);
            assert!(
                matches!(
                    &events[..],
                    [FailsafeEvent::Announced(t), FailsafeEvent::Act { .. }]
                        if t.contains(&b.assumption.name()) && t.contains("action Surface")
                ),
                "{v}: {events:?}"
            );
            assert_eq!(f.active_reason(), Some(v.to_string()));
        }
    }

    #[test]
    fn gcs_heartbeat_loss_acts_only_on_an_armed_vehicle_and_only_the_counted_station() {
        let mut f = Failsafes::default();
        let p = params();
        assert!(
            f.check(at(100.0), None, None, &p).is_empty(),
            "none seen yet"
        );
        f.gcs_heartbeat(255, at(0.0), None);
        f.gcs_heartbeat(7, at(4.0), None); // not the first seen: does not count
        let events = f.check(at(5.5), None, None, &p);
        assert_eq!(events.len(), 2, "{events:?}");
        assert!(matches!(&events[0], FailsafeEvent::Announced(t) if t.contains("GCS 255")));
        assert_eq!(
            events[1],
            FailsafeEvent::Act {
                action: FailsafeAction::Hold,
                what: "GCS",
                only_if_armed: true,
            }
        );
        f.gcs_heartbeat(255, at(6.0), None);
        assert_eq!(
            f.check(at(6.0), None, None, &p),
            [FailsafeEvent::Cleared(
                "Failsafe cleared: GCS heartbeat back"
            )]
        );
        f.allow_only(&[42].into_iter().collect());
        assert!(f.check(at(60.0), None, None, &p).is_empty(), "forgotten");
    }
}
