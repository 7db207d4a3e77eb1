//! The plant link: state samples in (stale, restarted, echoes for the delay monitor), and for
//! each one control step out, sent at once with the sample's stamp.

use super::{Dest, Latest, Vehicle};
use crate::contract::{self, WireCommand};
use crate::control::StateSample;
use mavlink::dialects::common::{MavMessage, MavSeverity};
use mavlink::MavHeader;
use nalgebra::Vector3;
use std::time::Duration;

impl Vehicle {
    /// Handles a message from the vehicle.
    pub fn handle_plant(&mut self, now: Duration, _header: &MavHeader, msg: &MavMessage) {
        self.now = self.now.max(now);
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
            _ => {}
        }
    }

    fn on_sample(&mut self, sample: StateSample) {
        if let Some(l) = self.latest {
            if sample.stamp <= l.sample.stamp {
                // Older than what we have: reordered or duplicated. A vehicle clock that jumped
                // back by more than a few seconds, or any older stamp after the link was silent
                // for longer than the plant timeout (no link reorders across that), is a
                // restarted vehicle, not reordering.
                let silent = self.now.saturating_sub(l.at).as_secs_f64()
                    > self.params.failsafe.plant_timeout;
                if l.sample.stamp.secs_since(sample.stamp) < 5.0 && !silent {
                    self.counters.stale_samples += 1;
                    self.pending_echo = None;
                    return;
                }
                self.say(MavSeverity::MAV_SEVERITY_WARNING, "Vehicle clock restarted");
                self.delay.reset();
            }
        }
        if let Some(echo) = self.pending_echo.take() {
            self.delay.observe(&echo);
        }
        self.latest = Some(Latest {
            sample,
            at: self.now,
        });
        if self.home.is_none() {
            self.home = Some(Vector3::new(sample.eta[0], sample.eta[1], sample.eta[2]));
        }
        self.mission_on_sample(&sample);
        self.control_step(&sample);
    }

    /// One control cycle: the PD law on this sample (or zero thrust), sent at once with the
    /// sample's stamp.
    fn control_step(&mut self, sample: &StateSample) {
        let flying =
            self.armed && self.mode.is_position_controlled() && !self.failsafes.plant_lost();
        let cmd = match (flying, self.acceptance.target()) {
            (true, Some(t)) => self.law.step(sample, &t),
            _ => self.law.idle(),
        };
        self.counters.control_steps += 1;
        let wire = WireCommand {
            origin: sample.stamp,
            thrusts: cmd.thrusts.clone(),
            armed: flying,
        };
        let m = contract::command_message(&wire, self.law.model());
        self.last_command = Some(cmd);
        self.send(Dest::Plant, m);
    }
}
