//! The order AUTO runs a mission's items in, as ArduPilot's mission library does
//! (`libraries/AP_Mission/AP_Mission.cpp`): one navigation item at a time
//! (`advance_current_nav_cmd`, done when `verify_command` says so) and, beside it, the do and
//! condition items that come before it in the plan (`advance_current_do_cmd`,
//! `get_next_do_cmd`). When a navigation item is done the search for the next one starts the
//! first do item it passes and the navigation item it ends on; each further do item starts when
//! the one before it is done. So a plan WAYPOINT A, CONDITION_DELAY 5, DO_CHANGE_SPEED,
//! WAYPOINT B flies to B as soon as A is reached and changes the speed 5 s later, on the way to
//! B (`ArduSub/commands_logic.cpp`: `do_wait_delay`, `verify_wait_delay`). When the
//! navigation item is done before its do items, the ones still waiting are dropped, as ArduPilot
//! drops them. DO_JUMP is followed by both searches (`get_next_cmd`) and counted only by the
//! navigation one.

use super::items::{self, Action};
use super::{Item, Progress};
use crate::control::{Stamp, StateSample};
use crate::vehicle::{Dest, Vehicle};
use mavlink::dialects::common::*;

/// Items passed over (do items, skipped items, jumps) in one search for a navigation item: more
/// is a loop of jumps with nothing to fly, and pauses the mission.
const MAX_PASSED: usize = 1000;

/// DO_JUMPs followed in one search for the next item (`AP_Mission::get_next_cmd`: 64).
const MAX_JUMPS: usize = 64;

/// The do or condition item running beside the navigation item.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Side {
    /// None: those before the navigation item are done (or were dropped).
    Done,
    /// A CONDITION_DELAY: the do items after item `seq` wait until `seconds` have passed since
    /// the first state sample after it started.
    Delay {
        /// The CONDITION_DELAY item.
        seq: u16,
        /// When the wait began (vehicle clock).
        since: Option<Stamp>,
        /// How long it lasts (s).
        seconds: f64,
    },
}

/// What a search for the next item found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    /// The item at this index (never a DO_JUMP).
    Item(u16),
    /// The DO_JUMP at this index jumps outside the mission.
    BadJump(u16),
    /// Past the last item, or a loop of jumps with no other item.
    End,
}

/// The first item at or after `from` that is not a DO_JUMP, following each DO_JUMP that has
/// repeats left (param2 times, -1 for ever) to its item param1 (`AP_Mission::get_next_cmd`).
/// With `count` the jumps taken are counted in `jumps` (by index), as the search for the next
/// navigation item does; the search for do items only looks.
pub fn next_cmd(items: &[Item], from: u16, jumps: &mut [u16], count: bool) -> Next {
    let mut seq = from;
    for _ in 0..MAX_JUMPS {
        let Some(item) = items.get(usize::from(seq)) else {
            return Next::End;
        };
        if item.command != MavCmd::MAV_CMD_DO_JUMP {
            return Next::Item(seq);
        }
        let (to, times) = (item.params[0], item.params[1]);
        if !(to.is_finite() && to >= 1.0 && (to as usize) < items.len()) {
            return Next::BadJump(seq);
        }
        let done = jumps.get(usize::from(seq)).copied().unwrap_or(0);
        if times < 0.0 {
            seq = to as u16;
        } else if f32::from(done) < times {
            if count {
                if let Some(d) = jumps.get_mut(usize::from(seq)) {
                    *d = d.saturating_add(1);
                }
            }
            seq = to as u16;
        } else {
            seq += 1;
        }
    }
    Next::End
}

/// The next do or condition item at or after `from`, or none once the search reaches a
/// navigation item or the end (`AP_Mission::get_next_do_cmd`).
pub fn next_do(items: &[Item], from: u16, jumps: &mut [u16]) -> Option<u16> {
    match next_cmd(items, from, jumps, false) {
        Next::Item(seq) if !items::is_nav(items[usize::from(seq)].command) => Some(seq),
        _ => None,
    }
}

impl Vehicle {
    /// Starts the navigation item at or after the current one (`advance_current_nav_cmd`):
    /// the first do item passed on the way starts before it, the others after it, in turn.
    pub(super) fn fly_current(&mut self) {
        let n = self.mission.items.len();
        if self.mission.jumps.len() != n {
            self.mission.jumps = vec![0; n];
        }
        // The previous navigation item is over: its do items are dropped, its progress ended.
        self.mission.side = Side::Done;
        self.mission.progress = Progress::Idle;
        let mut first_do: Option<u16> = None;
        let mut from = self.mission.current;
        for _ in 0..MAX_PASSED {
            let seq = match next_cmd(&self.mission.items, from, &mut self.mission.jumps, true) {
                Next::Item(seq) => seq,
                Next::BadJump(seq) => {
                    self.bad_jump(seq);
                    from = seq + 1;
                    continue;
                }
                Next::End => {
                    self.complete_mission();
                    return;
                }
            };
            from = seq + 1;
            let item = self.mission.items[usize::from(seq)];
            if !items::is_nav(item.command) {
                if first_do.is_none() {
                    first_do = Some(seq);
                    self.start_side(seq, &item);
                }
                continue;
            }
            self.mission.current = seq;
            if self.start_nav(seq, &item) {
                if let (Some(d), Side::Done) = (first_do, self.mission.side) {
                    self.advance_side(d + 1);
                }
                return;
            }
            // Done at once (skipped, a zero delay): the search goes on, its do items dropped.
            if self.mission.side == Side::Done {
                first_do = None;
            }
        }
        self.pause_mission("DO_JUMP loop with nothing to fly");
    }

    /// Starts navigation item `seq`: true when it is flown or waited on (or the mission paused),
    /// false when it is done at once.
    fn start_nav(&mut self, seq: u16, item: &Item) -> bool {
        let Some(action) = items::action(item.command) else {
            return false; // never stored
        };
        match action {
            Action::Waypoint
            | Action::LoiterTime
            | Action::LoiterUnlimited
            | Action::ReturnToLaunch => {
                if self.fly_to(seq, item, action) {
                    return true;
                }
            }
            Action::Delay => {
                let seconds = f64::from(item.params[0]);
                if seconds.is_finite() && seconds > 0.0 {
                    self.mission.progress = Progress::Waiting {
                        since: None,
                        seconds,
                    };
                    let mc = self.mission_current();
                    self.send(Dest::Gcs, mc);
                    return true;
                }
                if seconds < 0.0 {
                    // ArduSub's NAV_DELAY to a time of day (param2..4, UTC).
                    self.say(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        &format!("Mission item {seq}: NAV_DELAY to a UTC time not flown"),
                    );
                }
            }
            _ => self.skip(item),
        }
        self.item_reached(seq);
        false
    }

    /// Starts do or condition item `seq` beside the navigation item: true when it is done at
    /// once (DO_CHANGE_SPEED, DO_SET_HOME, a skipped command), false for a CONDITION_DELAY
    /// that waits.
    fn start_side(&mut self, seq: u16, item: &Item) -> bool {
        match items::action(item.command) {
            Some(Action::ConditionDelay) => {
                let seconds = f64::from(item.params[0]);
                if seconds.is_finite() && seconds > 0.0 {
                    self.mission.side = Side::Delay {
                        seq,
                        since: None,
                        seconds,
                    };
                    return false;
                }
            }
            Some(Action::ChangeSpeed) => self.change_speed(item),
            Some(Action::SetHome) => self.mission_set_home(item),
            Some(_) => self.skip(item),
            None => {}
        }
        self.item_reached(seq);
        true
    }

    /// Runs the do items from `from` on, until one waits or a navigation item comes.
    fn advance_side(&mut self, mut from: u16) {
        self.mission.side = Side::Done;
        for _ in 0..MAX_PASSED {
            let Some(seq) = next_do(&self.mission.items, from, &mut self.mission.jumps) else {
                return;
            };
            let item = self.mission.items[usize::from(seq)];
            if !self.start_side(seq, &item) {
                return;
            }
            from = seq + 1;
        }
    }

    /// On every state sample while the mission runs: a CONDITION_DELAY over lets the do items
    /// after it run (`verify_wait_delay`).
    pub(super) fn side_on_sample(&mut self, s: &StateSample) {
        if !matches!(
            self.mission.progress,
            Progress::Flying { .. } | Progress::Waiting { .. }
        ) {
            return;
        }
        let Side::Delay {
            seq,
            since,
            seconds,
        } = self.mission.side
        else {
            return;
        };
        let since = since.unwrap_or(s.stamp);
        self.mission.side = Side::Delay {
            seq,
            since: Some(since),
            seconds,
        };
        if s.stamp.secs_since(since) >= seconds {
            self.item_reached(seq);
            self.advance_side(seq + 1);
        }
    }

    /// An item ArduSub skips, with its text.
    fn skip(&mut self, item: &Item) {
        self.say(
            MavSeverity::MAV_SEVERITY_WARNING,
            &format!("Skipping invalid cmd #{}", items::number(item.command)),
        );
    }

    fn bad_jump(&mut self, seq: u16) {
        let to = self.mission.items[usize::from(seq)].params[0];
        self.say(
            MavSeverity::MAV_SEVERITY_WARNING,
            &format!("Mission item {seq}: bad DO_JUMP target {to}"),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(command: MavCmd, p1: f32, p2: f32) -> Item {
        Item {
            frame: MavFrame::MAV_FRAME_MISSION,
            command,
            autocontinue: 1,
            params: [p1, p2, 0.0, 0.0],
            x: 0,
            y: 0,
            z: 0.0,
        }
    }

    fn wp() -> Item {
        item(MavCmd::MAV_CMD_NAV_WAYPOINT, 0.0, 0.0)
    }

    #[test]
    fn the_search_follows_jumps_and_only_the_navigation_search_counts_them() {
        use MavCmd::*;
        // 0 home, 1 WP, 2 CONDITION_DELAY, 3 DO_JUMP to 1 once, 4 WP.
        let items = [
            wp(),
            wp(),
            item(MAV_CMD_CONDITION_DELAY, 5.0, 0.0),
            item(MAV_CMD_DO_JUMP, 1.0, 1.0),
            wp(),
        ];
        let mut jumps = [0; 5];
        assert_eq!(next_cmd(&items, 3, &mut jumps, false), Next::Item(1));
        assert_eq!(jumps, [0; 5], "looking does not count");
        assert_eq!(next_cmd(&items, 3, &mut jumps, true), Next::Item(1));
        assert_eq!(jumps[3], 1);
        assert_eq!(
            next_cmd(&items, 3, &mut jumps, true),
            Next::Item(4),
            "spent"
        );
        assert_eq!(next_cmd(&items, 5, &mut jumps, true), Next::End);
        let bad = [wp(), item(MAV_CMD_DO_JUMP, 9.0, 1.0)];
        assert_eq!(next_cmd(&bad, 1, &mut [0; 2], true), Next::BadJump(1));
        let forever = [wp(), item(MAV_CMD_DO_JUMP, 1.0, -1.0)];
        assert_eq!(
            next_cmd(&forever, 1, &mut [0; 2], true),
            Next::End,
            "a loop"
        );
    }

    #[test]
    fn the_do_search_stops_at_the_next_navigation_item() {
        use MavCmd::*;
        // 0 home, 1 WP A, 2 CONDITION_DELAY, 3 DO_CHANGE_SPEED, 4 WP B, 5 DO_SET_HOME.
        let items = [
            wp(),
            wp(),
            item(MAV_CMD_CONDITION_DELAY, 5.0, 0.0),
            item(MAV_CMD_DO_CHANGE_SPEED, 1.0, 0.5),
            wp(),
            item(MAV_CMD_DO_SET_HOME, 1.0, 0.0),
        ];
        let mut jumps = [0; 6];
        assert_eq!(
            next_do(&items, 1, &mut jumps),
            None,
            "A is a navigation item"
        );
        assert_eq!(next_do(&items, 2, &mut jumps), Some(2));
        assert_eq!(next_do(&items, 3, &mut jumps), Some(3));
        assert_eq!(next_do(&items, 4, &mut jumps), None, "not past B");
        assert_eq!(next_do(&items, 5, &mut jumps), Some(5));
        assert_eq!(next_do(&items, 6, &mut jumps), None);
    }
}
