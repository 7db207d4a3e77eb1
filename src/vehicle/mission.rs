//! Missions: the upload/download/clear protocol (MISSION_COUNT, MISSION_REQUEST_INT,
//! MISSION_ITEM_INT or float MISSION_ITEM, MISSION_ACK, MISSION_CLEAR_ALL), flying NAV_WAYPOINT
//! items in AUTO, and QGroundControl's legacy guided goto (MISSION_ITEM with current = 2).
//!
//! ArduPilot's convention holds: item 0 is home and is never flown; AUTO starts at item 1. Each
//! item's target goes through [`Vehicle::propose_target`]; a refused one pauses the mission in
//! place (the previous target stays) with a STATUSTEXT. Items are stored as they arrived and
//! survive mode changes. Waypoint hold times run on the vehicle's clock (the state stamps).

use super::geo::{alt_ref, Origin};
use super::{Dest, Mode, Vehicle};
use crate::control::{Stamp, StateSample, Target};
use crate::model::wrap_angle;
use mavlink::dialects::common::*;
use mavlink::MavHeader;
use nalgebra::Vector3;
use std::time::Duration;

/// Largest mission accepted (items, home included).
pub const MAX_ITEMS: usize = 200;
/// Acceptance radius (m) of a waypoint whose param2 is 0.
pub const DEFAULT_RADIUS: f64 = 0.2;
/// An upload that has not advanced for this long re-requests the item it waits for.
const UPLOAD_RETRY: Duration = Duration::from_secs(1);
/// Re-requests before an upload is abandoned.
const UPLOAD_TRIES: u32 = 5;

/// One stored item, in MISSION_ITEM_INT's encoding (x, y as degE7 for global frames, m * 1e4 for
/// local ones).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Item {
    /// Coordinate frame.
    pub frame: MavFrame,
    /// Command (NAV_WAYPOINT for every flown item).
    pub command: MavCmd,
    /// Autocontinue flag as sent.
    pub autocontinue: u8,
    /// param1..param4 (NAV_WAYPOINT: hold s, acceptance radius m, pass radius, yaw deg).
    pub params: [f32; 4],
    /// Latitude (degE7) or local x (m * 1e4).
    pub x: i32,
    /// Longitude (degE7) or local y (m * 1e4).
    pub y: i32,
    /// Altitude (m) or local z (m, down).
    pub z: f32,
}

fn is_local(frame: MavFrame) -> bool {
    matches!(frame, MavFrame::MAV_FRAME_LOCAL_NED)
}

impl Item {
    fn from_int(m: &MISSION_ITEM_INT_DATA) -> Self {
        Self {
            frame: m.frame,
            command: m.command,
            autocontinue: m.autocontinue,
            params: [m.param1, m.param2, m.param3, m.param4],
            x: m.x,
            y: m.y,
            z: m.z,
        }
    }

    fn from_float(m: &MISSION_ITEM_DATA) -> Result<Self, MavMissionResult> {
        let scale = if is_local(m.frame) { 1e4 } else { 1e7 };
        let conv = |v: f32, bad| {
            let s = f64::from(v) * scale;
            if s.is_finite() && s.abs() < f64::from(i32::MAX) {
                Ok(s.round() as i32)
            } else {
                Err(bad)
            }
        };
        Ok(Self {
            frame: m.frame,
            command: m.command,
            autocontinue: m.autocontinue,
            params: [m.param1, m.param2, m.param3, m.param4],
            x: conv(m.x, MavMissionResult::MAV_MISSION_INVALID_PARAM5_X)?,
            y: conv(m.y, MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y)?,
            z: m.z,
        })
    }

    fn to_int(self, seq: u16, current: bool, to: (u8, u8)) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            param1: self.params[0],
            param2: self.params[1],
            param3: self.params[2],
            param4: self.params[3],
            x: self.x,
            y: self.y,
            z: self.z,
            seq,
            command: self.command,
            target_system: to.0,
            target_component: to.1,
            frame: self.frame,
            current: u8::from(current),
            autocontinue: self.autocontinue,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }
    }

    fn to_float(self, seq: u16, current: bool, to: (u8, u8)) -> MISSION_ITEM_DATA {
        let scale = if is_local(self.frame) { 1e-4 } else { 1e-7 };
        MISSION_ITEM_DATA {
            param1: self.params[0],
            param2: self.params[1],
            param3: self.params[2],
            param4: self.params[3],
            x: (f64::from(self.x) * scale) as f32,
            y: (f64::from(self.y) * scale) as f32,
            z: self.z,
            seq,
            command: self.command,
            target_system: to.0,
            target_component: to.1,
            frame: self.frame,
            current: u8::from(current),
            autocontinue: self.autocontinue,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }
    }

    /// Whether this endpoint can fly the item; `seq` 0 (home) is stored whatever it holds.
    fn check(&self, seq: u16) -> Result<(), MavMissionResult> {
        use MavMissionResult::*;
        if seq == 0 {
            return Ok(());
        }
        if self.command != MavCmd::MAV_CMD_NAV_WAYPOINT {
            return Err(MAV_MISSION_UNSUPPORTED);
        }
        if !is_local(self.frame) && alt_ref(self.frame).is_none() {
            return Err(MAV_MISSION_UNSUPPORTED_FRAME);
        }
        let [hold, radius, _, yaw] = self.params;
        if !hold.is_finite() || hold < 0.0 {
            return Err(MAV_MISSION_INVALID_PARAM1);
        }
        if !radius.is_finite() || radius < 0.0 {
            return Err(MAV_MISSION_INVALID_PARAM2);
        }
        if yaw.is_infinite() {
            return Err(MAV_MISSION_INVALID_PARAM4);
        }
        if !self.z.is_finite() {
            return Err(MAV_MISSION_INVALID_PARAM7);
        }
        if !is_local(self.frame) {
            if self.x.unsigned_abs() > 900_000_000 {
                return Err(MAV_MISSION_INVALID_PARAM5_X);
            }
            if self.y.unsigned_abs() > 1_800_000_000 {
                return Err(MAV_MISSION_INVALID_PARAM6_Y);
            }
        }
        Ok(())
    }

    /// The local position of the item (global frames need the origin).
    pub fn position(&self, origin: Option<&Origin>) -> Result<Vector3<f64>, String> {
        if is_local(self.frame) {
            return Ok(Vector3::new(
                f64::from(self.x) * 1e-4,
                f64::from(self.y) * 1e-4,
                f64::from(self.z),
            ));
        }
        let r = alt_ref(self.frame).ok_or_else(|| format!("frame {:?} unsupported", self.frame))?;
        let o = origin.ok_or("no global origin: send SET_GPS_GLOBAL_ORIGIN first")?;
        o.to_local(
            f64::from(self.x) * 1e-7,
            f64::from(self.y) * 1e-7,
            f64::from(self.z),
            r,
        )
    }
}

/// Where AUTO is in the mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    /// Not flying the mission (another mode, or not started).
    Idle,
    /// Flying to item `current`; since when (vehicle clock) it has been within its radius.
    Flying {
        /// When the vehicle first came within the acceptance radius.
        inside_since: Option<Stamp>,
    },
    /// An item's target was refused: holding the previous target.
    Paused,
    /// The last item was reached: holding there.
    Complete,
}

#[derive(Debug, Clone)]
struct Upload {
    count: u16,
    items: Vec<Item>,
    from: (u8, u8),
    last: Duration,
    tries: u32,
}

/// The stored mission, an upload in progress and AUTO's progress.
#[derive(Debug, Clone)]
pub struct Mission {
    items: Vec<Item>,
    upload: Option<Upload>,
    /// The item AUTO flies (or will fly) next; 1 after an upload.
    current: u16,
    progress: Progress,
    /// Opaque id of the stored mission (changes with every upload or clear).
    id: u32,
}

impl Default for Mission {
    fn default() -> Self {
        Self {
            items: Vec::new(),
            upload: None,
            current: 1,
            progress: Progress::Idle,
            id: 0,
        }
    }
}

impl Mission {
    /// The stored items (home first).
    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// The item AUTO flies next.
    pub fn current(&self) -> u16 {
        self.current
    }

    /// AUTO's progress.
    pub fn progress(&self) -> Progress {
        self.progress
    }

    /// Whether there is anything to fly (an item after home).
    pub fn flyable(&self) -> bool {
        self.items.len() >= 2
    }
}

fn mission_type_ok(t: MavMissionType) -> bool {
    t == MavMissionType::MAV_MISSION_TYPE_MISSION
}

impl Vehicle {
    fn mission_ack(&mut self, to: (u8, u8), result: MavMissionResult, t: MavMissionType) {
        let m = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: to.0,
            target_component: to.1,
            mavtype: result,
            mission_type: t,
            opaque_id: self.mission.id,
        });
        self.send(Dest::Gcs, m);
    }

    fn request_item(&mut self, seq: u16, to: (u8, u8)) {
        let m = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: to.0,
            target_component: to.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        self.send(Dest::Gcs, m);
    }

    pub(super) fn mission_current(&self) -> MavMessage {
        let state = match (self.mission.flyable(), self.mission.progress) {
            (false, _) => MissionState::MISSION_STATE_NO_MISSION,
            (true, Progress::Idle) => MissionState::MISSION_STATE_NOT_STARTED,
            (true, Progress::Flying { .. }) => MissionState::MISSION_STATE_ACTIVE,
            (true, Progress::Paused) => MissionState::MISSION_STATE_PAUSED,
            (true, Progress::Complete) => MissionState::MISSION_STATE_COMPLETE,
        };
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.mission.current,
            total: self.mission.items.len().saturating_sub(1) as u16,
            mission_state: state,
            mission_mode: u8::from(self.mode == Mode::Auto),
            mission_id: self.mission.id,
            ..Default::default()
        })
    }

    // ------------------------------------------------------------ upload

    pub(super) fn handle_mission_count(&mut self, h: &MavHeader, m: &MISSION_COUNT_DATA) {
        if !super::for_us(m.target_system, m.target_component) {
            return;
        }
        let from = super::sender(h);
        if !mission_type_ok(m.mission_type) {
            self.mission_ack(
                from,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                m.mission_type,
            );
            return;
        }
        if usize::from(m.count) > MAX_ITEMS {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!("Mission of {} items refused: at most {MAX_ITEMS}", m.count),
            );
            self.mission_ack(from, MavMissionResult::MAV_MISSION_NO_SPACE, m.mission_type);
            return;
        }
        if m.count == 0 {
            self.clear_mission();
            self.mission_ack(from, MavMissionResult::MAV_MISSION_ACCEPTED, m.mission_type);
            return;
        }
        self.mission.upload = Some(Upload {
            count: m.count,
            items: Vec::with_capacity(usize::from(m.count)),
            from,
            last: self.now,
            tries: 0,
        });
        self.request_item(0, from);
    }

    pub(super) fn handle_mission_item_int(&mut self, h: &MavHeader, m: &MISSION_ITEM_INT_DATA) {
        if !super::for_us(m.target_system, m.target_component) {
            return;
        }
        self.mission_item(h, m.seq, m.current, m.mission_type, Ok(Item::from_int(m)));
    }

    pub(super) fn handle_mission_item(&mut self, h: &MavHeader, m: &MISSION_ITEM_DATA) {
        if !super::for_us(m.target_system, m.target_component) {
            return;
        }
        self.mission_item(h, m.seq, m.current, m.mission_type, Item::from_float(m));
    }

    fn mission_item(
        &mut self,
        h: &MavHeader,
        seq: u16,
        current: u8,
        t: MavMissionType,
        item: Result<Item, MavMissionResult>,
    ) {
        let from = super::sender(h);
        if current == 2 {
            let r = match item {
                Ok(item) => self.guided_goto(&item),
                Err(e) => e,
            };
            self.mission_ack(from, r, t);
            return;
        }
        let Some(up) = &self.mission.upload else {
            self.mission_ack(from, MavMissionResult::MAV_MISSION_ERROR, t);
            return;
        };
        let expected = up.items.len() as u16;
        if !mission_type_ok(t) {
            self.mission_ack(from, MavMissionResult::MAV_MISSION_UNSUPPORTED, t);
            return;
        }
        if seq != expected {
            // ArduPilot: say so and keep waiting for the expected item.
            self.mission_ack(from, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, t);
            return;
        }
        let item = match item.and_then(|i| i.check(seq).map(|()| i)) {
            Ok(i) => i,
            Err(e) => {
                self.mission.upload = None;
                self.say(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("Mission item {seq} refused: {e:?}"),
                );
                self.mission_ack(from, e, t);
                return;
            }
        };
        let now = self.now;
        let up = self.mission.upload.as_mut().expect("checked above");
        up.items.push(item);
        up.last = now;
        up.tries = 0;
        if up.items.len() < usize::from(up.count) {
            let next = up.items.len() as u16;
            self.request_item(next, from);
            return;
        }
        let done = self.mission.upload.take().expect("checked above");
        let n = done.items.len();
        self.mission.items = done.items;
        self.mission.id = self.mission.id.wrapping_add(1).max(1);
        self.mission.current = 1;
        if self.mode == Mode::Auto {
            self.start_mission();
        } else {
            self.mission.progress = Progress::Idle;
        }
        self.say(
            MavSeverity::MAV_SEVERITY_INFO,
            &format!("Mission stored: {} waypoints", n.saturating_sub(1)),
        );
        self.mission_ack(from, MavMissionResult::MAV_MISSION_ACCEPTED, t);
        let mc = self.mission_current();
        self.send(Dest::Gcs, mc);
    }

    /// Re-requests a stalled upload's item, and abandons it after a few tries.
    pub(super) fn mission_tick(&mut self) {
        let now = self.now;
        let Some(up) = self.mission.upload.as_mut() else {
            return;
        };
        if now.saturating_sub(up.last) < UPLOAD_RETRY {
            return;
        }
        up.tries += 1;
        up.last = now;
        let (seq, from, tries) = (up.items.len() as u16, up.from, up.tries);
        if tries > UPLOAD_TRIES {
            self.mission.upload = None;
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!("Mission upload abandoned waiting for item {seq}"),
            );
            self.mission_ack(
                from,
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                MavMissionType::MAV_MISSION_TYPE_MISSION,
            );
        } else {
            self.request_item(seq, from);
        }
    }

    // ------------------------------------------------------------ download and clear

    pub(super) fn handle_mission_request_list(
        &mut self,
        h: &MavHeader,
        m: &MISSION_REQUEST_LIST_DATA,
    ) {
        if !super::for_us(m.target_system, m.target_component) {
            return;
        }
        let count = if mission_type_ok(m.mission_type) {
            self.mission.items.len() as u16
        } else {
            0 // no fence, no rally points
        };
        let c = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: h.system_id as u8,
            target_component: h.component_id,
            mission_type: m.mission_type,
            opaque_id: self.mission.id,
        });
        self.send(Dest::Gcs, c);
    }

    /// MISSION_REQUEST_INT (`int = true`) or MISSION_REQUEST: one stored item.
    pub(super) fn handle_mission_request(
        &mut self,
        h: &MavHeader,
        target: (u8, u8),
        seq: u16,
        t: MavMissionType,
        int: bool,
    ) {
        if !super::for_us(target.0, target.1) {
            return;
        }
        let to = super::sender(h);
        let Some(item) = self.mission.items.get(usize::from(seq)).copied() else {
            self.mission_ack(to, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, t);
            return;
        };
        if !mission_type_ok(t) {
            self.mission_ack(to, MavMissionResult::MAV_MISSION_UNSUPPORTED, t);
            return;
        }
        let current = seq == self.mission.current;
        let m = if int {
            MavMessage::MISSION_ITEM_INT(item.to_int(seq, current, to))
        } else {
            MavMessage::MISSION_ITEM(item.to_float(seq, current, to))
        };
        self.send(Dest::Gcs, m);
    }

    pub(super) fn handle_mission_clear_all(&mut self, h: &MavHeader, m: &MISSION_CLEAR_ALL_DATA) {
        if !super::for_us(m.target_system, m.target_component) {
            return;
        }
        let from = super::sender(h);
        let ok = matches!(
            m.mission_type,
            MavMissionType::MAV_MISSION_TYPE_MISSION | MavMissionType::MAV_MISSION_TYPE_ALL
        );
        if ok {
            self.clear_mission();
            self.mission_ack(from, MavMissionResult::MAV_MISSION_ACCEPTED, m.mission_type);
        } else {
            self.mission_ack(
                from,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                m.mission_type,
            );
        }
    }

    fn clear_mission(&mut self) {
        self.mission.items.clear();
        self.mission.upload = None;
        self.mission.current = 1;
        self.mission.id = self.mission.id.wrapping_add(1).max(1);
        if self.mode == Mode::Auto && matches!(self.mission.progress, Progress::Flying { .. }) {
            self.say(MavSeverity::MAV_SEVERITY_INFO, "Mission cleared: holding");
        }
        self.mission.progress = Progress::Idle;
    }

    /// MISSION_SET_CURRENT / MAV_CMD_DO_SET_MISSION_CURRENT: fly item `seq` next.
    pub(super) fn set_mission_current(&mut self, seq: u16) -> Result<(), String> {
        if seq == 0 || usize::from(seq) >= self.mission.items.len() {
            return Err(format!(
                "Mission item {seq} does not exist (1..{})",
                self.mission.items.len().saturating_sub(1)
            ));
        }
        self.mission.current = seq;
        if self.mode == Mode::Auto && self.armed {
            self.fly_current();
        }
        let mc = self.mission_current();
        self.send(Dest::Gcs, mc);
        Ok(())
    }

    // ------------------------------------------------------------ flying

    /// Starts (or resumes) the mission at the current item; a completed mission restarts at 1.
    pub(super) fn start_mission(&mut self) {
        if !self.armed || !self.mission.flyable() {
            return;
        }
        if self.mission.progress == Progress::Complete
            || usize::from(self.mission.current) >= self.mission.items.len()
        {
            self.mission.current = 1;
        }
        self.fly_current();
    }

    /// Leaves AUTO's progress (the mode changed); the current item is kept.
    pub(super) fn stop_mission(&mut self) {
        self.mission.progress = Progress::Idle;
    }

    fn fly_current(&mut self) {
        let seq = self.mission.current;
        let Some(item) = self.mission.items.get(usize::from(seq)).copied() else {
            return;
        };
        let source = format!("mission item {seq}");
        let yaw_deg = item.params[3];
        let yaw = if yaw_deg.is_nan() {
            self.default_yaw()
        } else {
            wrap_angle(f64::from(yaw_deg).to_radians())
        };
        let proposed = item.position(self.origin.as_ref()).and_then(|position| {
            self.propose_target(Target { position, yaw }, &source)
                .map_err(|refusal| refusal.to_string())
        });
        match proposed {
            Ok(()) => {
                self.mission.progress = Progress::Flying { inside_since: None };
                let mc = self.mission_current();
                self.send(Dest::Gcs, mc);
            }
            Err(reason) => {
                self.mission.progress = Progress::Paused;
                self.say(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("Mission paused at item {seq}: {reason}"),
                );
            }
        }
    }

    /// On every state sample in AUTO: waypoint reached (within its radius for its hold time)?
    pub(super) fn mission_on_sample(&mut self, s: &StateSample) {
        if self.mode != Mode::Auto || !self.armed {
            return;
        }
        let Progress::Flying { inside_since } = self.mission.progress else {
            return;
        };
        let seq = self.mission.current;
        let (Some(item), Some(target)) = (
            self.mission.items.get(usize::from(seq)).copied(),
            self.acceptance.target(),
        ) else {
            return;
        };
        let radius = if item.params[1] > 0.0 {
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
        if s.stamp.secs_since(since) < f64::from(item.params[0]) {
            return;
        }
        self.send(
            Dest::Gcs,
            MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq }),
        );
        if usize::from(seq) + 1 < self.mission.items.len() {
            self.mission.current = seq + 1;
            self.fly_current();
        } else {
            self.mission.progress = Progress::Complete;
            self.say(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!("Mission complete: holding at item {seq}"),
            );
            let mc = self.mission_current();
            self.send(Dest::Gcs, mc);
        }
    }

    /// QGroundControl's legacy "go to": a MISSION_ITEM with current = 2, flown as a GUIDED target.
    fn guided_goto(&mut self, item: &Item) -> MavMissionResult {
        use MavMissionResult::*;
        if self.mode != Mode::Guided {
            self.refuse_target(&format!("go-to needs GUIDED (mode {})", self.mode.name()));
            return MAV_MISSION_ERROR;
        }
        if !self.armed {
            self.refuse_target("go-to: not armed");
            return MAV_MISSION_ERROR;
        }
        if let Err(e) = item.check(1) {
            self.refuse_target(&format!("go-to item: {e:?}"));
            return e;
        }
        let position = match item.position(self.origin.as_ref()) {
            Ok(p) => p,
            Err(e) => {
                self.refuse_target(&format!("go-to: {e}"));
                return MAV_MISSION_DENIED;
            }
        };
        let yaw = if item.params[3].is_nan() {
            self.acceptance.target().map(|t| t.yaw).unwrap_or(0.0)
        } else {
            wrap_angle(f64::from(item.params[3]).to_radians())
        };
        match self.propose_target(Target { position, yaw }, "go-to") {
            Ok(()) => MAV_MISSION_ACCEPTED,
            Err(_) => MAV_MISSION_DENIED,
        }
    }
}
