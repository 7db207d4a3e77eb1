//! Missions: the upload/download/clear protocol (MISSION_COUNT, MISSION_WRITE_PARTIAL_LIST,
//! MISSION_REQUEST_INT, MISSION_ITEM_INT or float MISSION_ITEM, MISSION_ACK, MISSION_CLEAR_ALL,
//! MISSION_SET_CURRENT), flying the ArduSub mission items in AUTO, and QGroundControl's legacy
//! guided goto (MISSION_ITEM with current = 2).
//!
//! ArduPilot's convention holds: item 0 is home and is never flown; AUTO starts at item 1. Each
//! item's target goes through [`Vehicle::propose_target`]; a refused one pauses the mission in
//! place (the previous target stays) with a STATUSTEXT. Items are stored as they arrived and
//! survive mode changes. Hold and delay times run on the vehicle's clock (the state stamps).
//!
//! This file holds the stored mission and its items; `items` which commands are stored and
//! what AUTO does with each, `protocol` the exchange with the ground station, `sequence` the
//! order AUTO runs them in (ArduPilot's: do and condition items beside the navigation item),
//! `auto` flying each.

mod auto;
pub mod items;
mod protocol;
mod sequence;

pub use sequence::Side;

use super::geo::{alt_ref, AltRef, Origin};
use super::{Mode, Vehicle};
use crate::control::Stamp;
use mavlink::dialects::common::*;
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
    /// Command (see [`items::action`]).
    pub command: MavCmd,
    /// Autocontinue flag as sent.
    pub autocontinue: u8,
    /// param1..param4 as the command defines them (NAV_WAYPOINT: hold s, acceptance radius m,
    /// pass radius, yaw deg).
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

/// The frames ArduPilot stores a location in (terrain frames too: AUTO then skips the item, as
/// ArduSub's `start_command` does any frame but above-home).
#[allow(deprecated)]
fn is_global(frame: MavFrame) -> bool {
    use MavFrame::*;
    matches!(
        frame,
        MAV_FRAME_MISSION
            | MAV_FRAME_GLOBAL
            | MAV_FRAME_GLOBAL_INT
            | MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    )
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

    /// Whether the item is stored, with ArduPilot's upload checks (`AP_Mission.cpp`,
    /// `mavlink_int_to_mission_cmd`): a command its mission library does not know is
    /// UNSUPPORTED; a location must be in a global frame (or, here, MAV_FRAME_LOCAL_NED), with a
    /// valid latitude, longitude and a finite altitude. Anything ArduSub stores is stored, even if
    /// AUTO then skips it. `seq` 0 (home) is stored whatever it holds.
    fn check(&self, seq: u16) -> Result<(), MavMissionResult> {
        use MavMissionResult::*;
        if seq == 0 {
            return Ok(());
        }
        if items::action(self.command).is_none() {
            return Err(MAV_MISSION_UNSUPPORTED);
        }
        if !items::has_location(self.command) {
            return Ok(());
        }
        if !is_local(self.frame) && !is_global(self.frame) {
            return Err(MAV_MISSION_UNSUPPORTED_FRAME);
        }
        // LOCATION_ALT_MAX_M in ArduPilot's AP_Common/Location.h.
        if !self.z.is_finite() || self.z.abs() >= 83_000.0 {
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
        // MAV_FRAME_MISSION holds an absolute altitude, as ArduPilot reads it (AP_Mission.cpp).
        let r = alt_ref(self.frame)
            .or((self.frame == MavFrame::MAV_FRAME_MISSION).then_some(AltRef::Msl))
            .ok_or_else(|| format!("frame {:?} unsupported", self.frame))?;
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
    /// Waiting `seconds` on the current target (NAV_DELAY), since the first
    /// sample after the item started.
    Waiting {
        /// When the wait began.
        since: Option<Stamp>,
        /// How long it lasts (s).
        seconds: f64,
    },
    /// An item's target was refused: holding the previous target.
    Paused,
    /// The last item was reached: holding there.
    Complete,
}

#[derive(Debug, Clone)]
struct Upload {
    /// The first item sent (0, or a partial list's start).
    first: u16,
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
    /// The leg speed set by DO_CHANGE_SPEED (m/s); none: each waypoint is proposed whole.
    speed: Option<f64>,
    /// Jumps made so far by each DO_JUMP item (by index), since the mission started.
    jumps: Vec<u16>,
    /// The do or condition item running beside the navigation item.
    side: Side,
}

impl Default for Mission {
    fn default() -> Self {
        Self {
            items: Vec::new(),
            upload: None,
            current: 1,
            progress: Progress::Idle,
            id: 0,
            speed: None,
            jumps: Vec::new(),
            side: Side::Done,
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

    /// The do or condition item running beside the navigation item.
    pub fn side(&self) -> Side {
        self.side
    }

    /// The leg speed DO_CHANGE_SPEED set (m/s), if any.
    pub fn speed(&self) -> Option<f64> {
        self.speed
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
    /// MISSION_CURRENT: the item AUTO flies next and the mission's state.
    pub(super) fn mission_current(&self) -> MavMessage {
        let state = match (self.mission.flyable(), self.mission.progress) {
            (false, _) => MissionState::MISSION_STATE_NO_MISSION,
            (true, Progress::Idle) => MissionState::MISSION_STATE_NOT_STARTED,
            (true, Progress::Flying { .. } | Progress::Waiting { .. }) => {
                MissionState::MISSION_STATE_ACTIVE
            }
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
}
