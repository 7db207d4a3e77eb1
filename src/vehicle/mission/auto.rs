//! Flying each mission item in AUTO as ArduSub does (`ArduSub/commands_logic.cpp`):
//! navigation items through the acceptance point, reached within their radius for their hold
//! time (a leg flown at the DO_CHANGE_SPEED speed moves its setpoint along the leg, each step
//! decided, `motion`); NAV_DELAY held on the vehicle's clock; DO_CHANGE_SPEED (at once, the leg
//! in flight too), DO_SET_HOME; items ArduSub would skip skipped with its text. The order they
//! run in, CONDITION_DELAY beside the navigation item, is `sequence`'s. And QGroundControl's
//! legacy guided go-to.

use super::items::{self, Action};
use super::{Item, Progress, DEFAULT_RADIUS};
use crate::control::{StateSample, Target};
use crate::model::wrap_angle;
use crate::vehicle::motion::{Motion, Moving};
use crate::vehicle::{ids, Dest, Mode, Vehicle};
use mavlink::dialects::common::*;
use nalgebra::Vector3;

/// The share of a certified speed bound a mission leg may use on each axis: the rest is room
/// for the vehicle's tracking overshoot, which the run-time speed check would otherwise flag.
pub const LEG_BOUND_SHARE: f64 = 0.8;

impl Vehicle {
    // ------------------------------------------------------------ flying

    /// Starts (or resumes) the mission at the current item; a completed mission restarts at 1.
    pub(in crate::vehicle) fn start_mission(&mut self) {
        if !self.armed || !self.mission.flyable() {
            return;
        }
        if self.mission.progress == Progress::Complete
            || usize::from(self.mission.current) >= self.mission.items.len()
        {
            self.mission.current = 1;
        }
        if self.mission.current == 1 {
            // A fresh start: jump counts and the leg speed start over (AP_Mission::start).
            self.mission.jumps = vec![0; self.mission.items.len()];
            self.mission.speed = None;
        }
        self.fly_current();
    }

    /// Leaves AUTO's progress (the mode changed); the current item is kept.
    pub(in crate::vehicle) fn stop_mission(&mut self) {
        self.mission.progress = Progress::Idle;
        if self.leg_moving() {
            self.motion = None;
        }
    }

    /// Pauses the mission at the current item (the target in force stays), saying why.
    pub(in crate::vehicle) fn pause_mission(&mut self, reason: &str) {
        self.mission.progress = Progress::Paused;
        let seq = self.mission.current;
        self.say(
            MavSeverity::MAV_SEVERITY_WARNING,
            &format!("Mission paused at item {seq}: {reason}"),
        );
        let mc = self.mission_current();
        self.send(Dest::Gcs, mc);
    }

    pub(super) fn item_reached(&mut self, seq: u16) {
        self.send(
            Dest::Gcs,
            MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq }),
        );
    }

    pub(super) fn complete_mission(&mut self) {
        self.mission.progress = Progress::Complete;
        self.mission.side = super::Side::Done;
        self.say(
            MavSeverity::MAV_SEVERITY_INFO,
            &format!("Mission complete: holding at item {}", self.mission.current),
        );
        let mc = self.mission_current();
        self.send(Dest::Gcs, mc);
    }

    /// DO_CHANGE_SPEED: param2 m/s for the legs from now on (ArduSub's do_change_speed takes a
    /// positive speed and ignores the rest), the leg in flight included (as ArduSub's
    /// `wp_nav.set_speed_xy`). Each leg flies it within the certified speed bounds along its
    /// own direction ([`Vehicle::leg_speed`]).
    pub(super) fn change_speed(&mut self, item: &Item) {
        let v = f64::from(item.params[1]);
        if !(v.is_finite() && v > 0.0) {
            return;
        }
        self.mission.speed = Some(v);
        self.say(
            MavSeverity::MAV_SEVERITY_INFO,
            &format!("Mission speed {v:.2} m/s"),
        );
        if matches!(self.mission.progress, Progress::Flying { .. }) {
            self.respeed_leg(v);
        }
    }

    /// The leg in flight at the new mission speed `v`: a moving setpoint goes on from where it
    /// is; a waypoint proposed whole is flown again from where the vehicle is, along the leg.
    fn respeed_leg(&mut self, v: f64) {
        let seq = self.mission.current;
        let (Some(set), Some(s)) = (self.acceptance.target(), self.fresh_state()) else {
            return;
        };
        if let Some(Moving {
            motion: Motion::Leg { goal, .. },
            ..
        }) = self.motion
        {
            let speed = self.leg_speed(seq, &set.position, &goal.position, v);
            if let Some(m) = self.motion.as_mut() {
                m.renew(Motion::Leg { goal, speed }, None);
            }
            return;
        }
        let here = Target {
            position: Vector3::new(s.eta[0], s.eta[1], s.eta[2]),
            yaw: set.yaw,
        };
        if (here.position - set.position).norm() < 1e-9 {
            return;
        }
        let speed = self.leg_speed(seq, &here.position, &set.position, v);
        if self
            .propose_target(here, &format!("mission item {seq}"))
            .is_ok()
            && self.start_motion(Motion::Leg { goal: set, speed }).is_ok()
        {
            self.say(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!("Mission item {seq}: on at {speed:.2} m/s"),
            );
        }
    }

    /// The speed of a leg from `from` to `to` at the mission speed `v`: lowered, if need be,
    /// until every axis's share is within [`LEG_BOUND_SHARE`] of its certified speed bound
    /// (said once per leg), so that the vehicle tracking the setpoint stays inside the speeds
    /// the certificate and the run-time checks assume.
    fn leg_speed(&mut self, seq: u16, from: &Vector3<f64>, to: &Vector3<f64>, v: f64) -> f64 {
        let d = to - from;
        if d.norm() == 0.0 {
            return v;
        }
        let u = d / d.norm();
        let bounds = self.certified_speeds();
        let mut limit = v;
        for (i, b) in bounds[..3].iter().enumerate() {
            if let Some(b) = b {
                if u[i].abs() > 1e-9 {
                    limit = limit.min(LEG_BOUND_SHARE * b / u[i].abs());
                }
            }
        }
        if limit < v {
            let (name, b) = (0..3)
                .filter_map(|i| bounds[i].map(|b| (i, b)))
                .filter(|(i, _)| u[*i].abs() > 1e-9)
                .min_by(|a, b| (a.1 / u[a.0].abs()).total_cmp(&(b.1 / u[b.0].abs())))
                .map(|(i, b)| (["x", "y", "z"][i], b))
                .unwrap_or(("?", 0.0));
            self.say(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!(
                    "Mission item {seq}: leg at {limit:.2} m/s, not {v:.2} ({name} speed certified to {b:.2})"
                ),
            );
        }
        limit
    }

    /// DO_SET_HOME in a mission: here (param1 = 1) or at the item's location.
    pub(super) fn mission_set_home(&mut self, item: &Item) {
        let home = if item.params[0] == 1.0 {
            self.fresh_state()
                .map(|s| Vector3::new(s.eta[0], s.eta[1], s.eta[2]))
                .ok_or_else(|| "no vehicle state".to_string())
        } else {
            item.position(self.origin.as_ref())
        };
        match home {
            Ok(h) => {
                self.home = Some(h);
                self.emit_stream(ids::HOME_POSITION);
            }
            Err(e) => self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!("Mission DO_SET_HOME: {e}"),
            ),
        }
    }

    /// Flies to a navigation item; false when it is skipped (as ArduSub skips it).
    pub(super) fn fly_to(&mut self, seq: u16, item: &Item, action: Action) -> bool {
        let source = format!("mission item {seq}");
        let goal = match self.item_goal(item, action) {
            Ok(g) => g,
            Err(Skip(why)) => {
                self.say(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("Mission item {seq} skipped: {why}"),
                );
                return false;
            }
            Err(Pause(why)) => {
                self.pause_mission(&why);
                return true;
            }
        };
        let p = goal.position;
        if let (Some(v), Some(from)) = (self.mission.speed, self.acceptance.target()) {
            // Along the leg at the mission speed: each step is decided (motion).
            let speed = self.leg_speed(seq, &from.position, &p, v);
            if self.start_motion(Motion::Leg { goal, speed }).is_ok() {
                self.say(
                    MavSeverity::MAV_SEVERITY_INFO,
                    &format!(
                        "Mission item {seq}: to {:.2} {:.2} {:.2} at {speed:.2} m/s",
                        p.x, p.y, p.z
                    ),
                );
                self.flying();
                return true;
            }
        }
        match self.propose_target(goal, &source) {
            Ok(accepted) => {
                // A new leg is a state change, said once per item (as ArduSub's "Mission: N
                // WP"), with the certificate's verdict: a setpoint stream's acceptances are not.
                self.say(
                    MavSeverity::MAV_SEVERITY_INFO,
                    &format!(
                        "Target accepted ({source}): {:.2} {:.2} {:.2} yaw {:.0}deg; {accepted}",
                        p.x,
                        p.y,
                        p.z,
                        goal.yaw.to_degrees()
                    ),
                );
                self.flying();
            }
            Err(refusal) => self.pause_mission(&refusal.to_string()),
        }
        true
    }

    fn flying(&mut self) {
        self.mission.progress = Progress::Flying { inside_since: None };
        let mc = self.mission_current();
        self.send(Dest::Gcs, mc);
    }

    /// The target of a navigation item: RTL flies home; a global item at latitude and
    /// longitude 0 keeps the current x and y, at altitude 0 the current depth (ArduSub's
    /// do_nav_wp); the yaw is param4 for the items that have one, else kept.
    fn item_goal(&self, item: &Item, action: Action) -> Result<Target, GoalError> {
        let keep_yaw = self.default_yaw();
        if action == Action::ReturnToLaunch {
            let home = self.home.ok_or(Pause("no home".into()))?;
            return Ok(Target {
                position: home,
                yaw: keep_yaw,
            });
        }
        #[allow(deprecated)]
        if matches!(
            item.frame,
            MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
        ) {
            // ArduSub's start_command: "BAD NAV AltFrame", the item is skipped.
            return Err(Skip(format!("frame {:?} not flown", item.frame)));
        }
        let mut position = item.position(self.origin.as_ref()).map_err(Pause)?;
        if !super::is_local(item.frame) {
            let here = self.acceptance.target().map(|t| t.position).or(self
                .fresh_state()
                .map(|s| Vector3::new(s.eta[0], s.eta[1], s.eta[2])));
            if let Some(here) = here {
                if item.x == 0 && item.y == 0 {
                    position.x = here.x;
                    position.y = here.y;
                }
                if item.z == 0.0 {
                    position.z = here.z;
                }
            }
        }
        let yaw_param = match item.command {
            MavCmd::MAV_CMD_NAV_WAYPOINT | MavCmd::MAV_CMD_NAV_LOITER_UNLIM => item.params[3],
            _ => f32::NAN,
        };
        let yaw = if yaw_param.is_finite() {
            wrap_angle(f64::from(yaw_param).to_radians())
        } else {
            keep_yaw
        };
        Ok(Target { position, yaw })
    }

    /// On every state sample in AUTO: the current item done (reached within its radius for its
    /// hold time, or its delay over)?
    pub(in crate::vehicle) fn mission_on_sample(&mut self, s: &StateSample) {
        if self.mode != Mode::Auto || !self.armed {
            return;
        }
        self.side_on_sample(s);
        let seq = self.mission.current;
        match self.mission.progress {
            Progress::Waiting { since, seconds } => {
                let since = since.unwrap_or(s.stamp);
                self.mission.progress = Progress::Waiting {
                    since: Some(since),
                    seconds,
                };
                if s.stamp.secs_since(since) >= seconds {
                    self.item_done(seq);
                }
            }
            Progress::Flying { inside_since } => {
                if self.leg_moving() {
                    return; // the setpoint is still on its way
                }
                let (Some(item), Some(target)) = (
                    self.mission.items.get(usize::from(seq)).copied(),
                    self.acceptance.target(),
                ) else {
                    return;
                };
                let action = items::action(item.command);
                let radius = if action == Some(Action::Waypoint) && item.params[1] > 0.0 {
                    f64::from(item.params[1])
                } else {
                    DEFAULT_RADIUS
                };
                let here = Vector3::new(s.eta[0], s.eta[1], s.eta[2]);
                if (here - target.position).norm() > radius {
                    self.mission.progress = Progress::Flying { inside_since: None };
                    return;
                }
                let since = inside_since.unwrap_or(s.stamp);
                self.mission.progress = Progress::Flying {
                    inside_since: Some(since),
                };
                let hold = match action {
                    Some(Action::LoiterUnlimited) => return, // held until the mission changes
                    Some(Action::ReturnToLaunch) => 0.0,
                    _ => f64::from(item.params[0]).max(0.0),
                };
                if s.stamp.secs_since(since) >= hold {
                    self.item_done(seq);
                }
            }
            _ => {}
        }
    }

    /// Navigation item `seq` is done: on to the next (`sequence`), or the mission is complete.
    fn item_done(&mut self, seq: u16) {
        self.item_reached(seq);
        if usize::from(seq) + 1 < self.mission.items.len() {
            self.mission.current = seq + 1;
            self.fly_current();
        } else {
            self.complete_mission();
        }
    }

    /// QGroundControl's legacy "go to": a MISSION_ITEM with current = 2, flown as a GUIDED target.
    pub(super) fn guided_goto(&mut self, item: &Item) -> MavMissionResult {
        use MavMissionResult::*;
        if self.mode != Mode::Guided {
            self.refuse_target(format!("go-to needs GUIDED (mode {})", self.mode.name()));
            return MAV_MISSION_ERROR;
        }
        if !self.armed {
            self.refuse_target("go-to: not armed");
            return MAV_MISSION_ERROR;
        }
        if item.command != MavCmd::MAV_CMD_NAV_WAYPOINT {
            self.refuse_target(format!("go-to item: {:?}", item.command));
            return MAV_MISSION_UNSUPPORTED;
        }
        if let Err(e) = item.check(1) {
            self.refuse_target(format!("go-to item: {e:?}"));
            return e;
        }
        let position = match item.position(self.origin.as_ref()) {
            Ok(p) => p,
            Err(e) => {
                self.refuse_target(format!("go-to: {e}"));
                return MAV_MISSION_DENIED;
            }
        };
        let yaw = if item.params[3].is_nan() {
            self.acceptance.target().map(|t| t.yaw).unwrap_or(0.0)
        } else {
            wrap_angle(f64::from(item.params[3]).to_radians())
        };
        match self.propose_target(Target { position, yaw }, "go-to") {
            Ok(_) => MAV_MISSION_ACCEPTED,
            Err(_) => MAV_MISSION_DENIED,
        }
    }
}

/// Why a navigation item has no target.
enum GoalError {
    /// Skipped, as ArduSub skips it.
    Skip(String),
    /// Cannot be flown now (no origin, no home): the mission pauses.
    Pause(String),
}
use GoalError::{Pause, Skip};
