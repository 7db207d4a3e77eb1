//! The plant link: state samples in (stale, restarted, jumped ahead, echoes for the delay
//! monitor), and one control step per [`Vehicle::step`]: the runner first hands over every
//! message already queued, then asks for one command, computed from the newest sample and sent
//! with its stamp and the maximum command age the vehicle must enforce. Queued samples are
//! never answered one by one: a command computed from a sample that had been waiting would fly
//! old state.

use super::{Dest, Latest, Mode, Vehicle};
use crate::contract::{self, WireCommand};
use crate::control::{StateSample, ThrustCommand};
use mavlink::dialects::common::{MavMessage, MavSeverity};
use mavlink::MavHeader;
use nalgebra::Vector3;
use std::time::Duration;

/// A vehicle stamp that moves further from the bridge's clock than this (s), back or ahead, is
/// not the link reordering: back it is a restarted vehicle, ahead a sample that is refused.
pub const STAMP_JUMP_S: f64 = 5.0;

impl Vehicle {
    /// Handles a message from the vehicle. A state sample only updates the state: the command
    /// for it is computed by the next [`Vehicle::step`].
    pub fn handle_plant(&mut self, now: Duration, _header: &MavHeader, msg: &MavMessage) {
        self.advance_clock(now);
        match msg {
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => self.answer_timesync(Dest::Plant, t),
            MavMessage::TIMESYNC(t) => self.pending_echo = contract::parse_echo(t),
            MavMessage::ODOMETRY(o) => match contract::parse_state(o) {
                Ok(sample) => self.on_sample(sample),
                Err(e) => {
                    self.counters.bad_samples += 1;
                    tracing::debug!("state sample refused: {e}");
                }
            },
            other => self.on_vehicle_telemetry(other),
        }
    }

    /// One control step, after the runner has handed over every queued plant message: the
    /// failsafes are checked first (their action runs before the command is computed), then one
    /// command from the newest sample if a new one arrived since the last step.
    pub fn step(&mut self, now: Duration) {
        self.advance_clock(now);
        let Some(latest) = self.latest.filter(|_| self.step_due) else {
            return;
        };
        self.step_due = false;
        self.check_failsafes();
        self.control_step(&latest.sample);
    }

    fn on_sample(&mut self, sample: StateSample) {
        if let Some(l) = self.latest {
            // How far the vehicle's clock moved beyond the bridge's since the latest sample.
            let bridge_secs = self.now.saturating_sub(l.at).as_secs_f64();
            if sample.stamp <= l.sample.stamp {
                // Older than what we have: reordered or duplicated. A vehicle clock that jumped
                // back by more than a few seconds, or any older stamp after the link was silent
                // for longer than the plant timeout (no link reorders across that), is a
                // restarted vehicle, not reordering.
                let silent = bridge_secs > self.params.failsafe.plant_timeout;
                if l.sample.stamp.secs_since(sample.stamp) < STAMP_JUMP_S && !silent {
                    self.counters.stale_samples += 1;
                    self.pending_echo = None;
                    return;
                }
                self.on_vehicle_restart(&sample);
            } else if sample.stamp.secs_since(l.sample.stamp) - bridge_secs > STAMP_JUMP_S {
                // Ahead of the bridge's own clock by more than any link explains: refused and
                // counted, never adopted (one forged sample must not make every genuine one look
                // stale).
                self.counters.jumped_samples += 1;
                self.pending_echo = None;
                if !self.refusing_jump {
                    self.refusing_jump = true;
                    self.say(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        &format!(
                            "State sample refused: stamp {:.1}s ahead of the link",
                            sample.stamp.secs_since(l.sample.stamp) - bridge_secs
                        ),
                    );
                }
                return;
            }
        }
        self.refusing_jump = false;
        if let Some(echo) = self.pending_echo.take() {
            self.delay.observe(&echo);
        }
        self.latest = Some(Latest {
            sample,
            at: self.now,
        });
        if self.home.is_none() {
            self.home = Some(Vector3::new(sample.eta[0], sample.eta[1], sample.eta[2]));
            self.emit_stream(super::ids::HOME_POSITION);
        }
        self.motion_on_sample(&sample);
        self.mission_on_sample(&sample);
        self.step_due = true;
    }

    /// The vehicle restarted (its clock went back): what the bridge knew of its commands and
    /// delays is void, and an armed bridge disarms, so that the new vehicle gets no thrust
    /// until it is armed again on purpose; the target stands by as a hold where it is now.
    fn on_vehicle_restart(&mut self, sample: &StateSample) {
        self.say(MavSeverity::MAV_SEVERITY_WARNING, "Vehicle clock restarted");
        self.delay.reset();
        self.pending_echo = None;
        if self.armed {
            self.armed = false;
            self.say(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "Vehicle restarted: disarmed (arm again to fly)",
            );
        }
        if self.mode.is_position_controlled() {
            self.acceptance
                .stand_by(Some(super::target::hold_at(sample)));
        }
        self.stop_mission();
    }

    /// The PD law on this sample (or zero thrust), sent at once with the sample's stamp and the
    /// maximum age the vehicle may fly it at (d2: the certificate's bound on the age of the
    /// state behind the force in force).
    fn control_step(&mut self, sample: &StateSample) {
        let flying = self.armed && self.mode.is_offered() && !self.failsafes.plant_lost();
        let pilot = self.pilot_wrench();
        let cmd = match (flying, self.mode, self.acceptance.target()) {
            (false, ..) => self.law.idle(),
            (true, Mode::Manual, _) => {
                // ArduSub's MANUAL: the sticks straight to the thrusters.
                let wrench = pilot.unwrap_or_default();
                ThrustCommand {
                    tau: [0.0; 4],
                    thrusts: self.law.model().allocate(&wrench),
                    wrench,
                }
            }
            (true, Mode::Stabilize, _) => {
                let t = self.stabilize_target(sample);
                let pilot = pilot.unwrap_or_default();
                self.law
                    .step_axes(sample, &t, super::pilot::STABILIZE_AXES, &pilot)
            }
            (true, m, Some(t)) if m.is_position_controlled() => {
                let pilot = pilot.unwrap_or_default();
                self.law.step_axes(sample, &t, m.flown_axes(), &pilot)
            }
            _ => self.law.idle(),
        };
        self.counters.control_steps += 1;
        let wire = WireCommand {
            origin: sample.stamp,
            thrusts: cmd.thrusts.clone(),
            armed: flying,
            max_age_us: Some(self.max_command_age_us()),
        };
        let m = contract::command_message(&wire, self.law.model());
        self.last_command = Some(cmd);
        self.send(Dest::Plant, m);
    }

    /// The maximum command age announced to the vehicle (µs): d2.
    pub(super) fn max_command_age_us(&self) -> u64 {
        (self.params.delay.d2 * 1e6).round() as u64
    }
}
