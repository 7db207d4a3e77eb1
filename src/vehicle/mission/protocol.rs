//! The mission protocol with the ground station: upload (MISSION_COUNT, or
//! MISSION_WRITE_PARTIAL_LIST for a range of items, then MISSION_ITEM_INT or float MISSION_ITEM,
//! with retries), download, clear, MISSION_SET_CURRENT, and MISSION_ACK.

use super::{mission_type_ok, Item, Progress, Side, Upload, MAX_ITEMS, UPLOAD_RETRY, UPLOAD_TRIES};
use crate::vehicle::{for_us, sender, Dest, Mode, Vehicle};
use mavlink::dialects::common::*;
use mavlink::MavHeader;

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

    // ------------------------------------------------------------ upload

    /// The station an upload message (MISSION_COUNT, MISSION_WRITE_PARTIAL_LIST) comes from, if
    /// it is addressed to us and of a type we keep; one of another type is answered
    /// MAV_MISSION_UNSUPPORTED.
    fn upload_sender(
        &mut self,
        h: &MavHeader,
        target: (u8, u8),
        t: MavMissionType,
    ) -> Option<(u8, u8)> {
        if !for_us(target.0, target.1) {
            return None;
        }
        let from = sender(h);
        if !mission_type_ok(t) {
            self.mission_ack(from, MavMissionResult::MAV_MISSION_UNSUPPORTED, t);
            return None;
        }
        Some(from)
    }

    pub(in crate::vehicle) fn handle_mission_count(
        &mut self,
        h: &MavHeader,
        m: &MISSION_COUNT_DATA,
    ) {
        let target = (m.target_system, m.target_component);
        let Some(from) = self.upload_sender(h, target, m.mission_type) else {
            return;
        };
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
            first: 0,
            count: m.count,
            items: Vec::with_capacity(usize::from(m.count)),
            from,
            last: self.now,
            tries: 0,
        });
        self.request_item(0, from);
    }

    /// MISSION_WRITE_PARTIAL_LIST: items start..=end are sent again and replace the stored ones
    /// (end = the item count appends one), as ArduPilot's MissionItemProtocol takes it; a range
    /// it rejects is said ("Flight plan update rejected") and answered with MAV_MISSION_ERROR.
    pub(in crate::vehicle) fn handle_mission_write_partial_list(
        &mut self,
        h: &MavHeader,
        m: &MISSION_WRITE_PARTIAL_LIST_DATA,
    ) {
        let target = (m.target_system, m.target_component);
        let Some(from) = self.upload_sender(h, target, m.mission_type) else {
            return;
        };
        let stored = self.mission.items.len() as i32;
        let (start, end) = (i32::from(m.start_index), i32::from(m.end_index));
        if start < 0 || start > stored || end > stored || end < start || end as usize >= MAX_ITEMS {
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!("Flight plan update rejected: items {start}..{end} of {stored}"),
            );
            self.mission_ack(from, MavMissionResult::MAV_MISSION_ERROR, m.mission_type);
            return;
        }
        self.mission.upload = Some(Upload {
            first: start as u16,
            count: (end - start + 1) as u16,
            items: Vec::with_capacity((end - start + 1) as usize),
            from,
            last: self.now,
            tries: 0,
        });
        self.request_item(start as u16, from);
    }

    pub(in crate::vehicle) fn handle_mission_item_int(
        &mut self,
        h: &MavHeader,
        m: &MISSION_ITEM_INT_DATA,
    ) {
        if !for_us(m.target_system, m.target_component) {
            return;
        }
        self.mission_item(h, m.seq, m.current, m.mission_type, Ok(Item::from_int(m)));
    }

    pub(in crate::vehicle) fn handle_mission_item(&mut self, h: &MavHeader, m: &MISSION_ITEM_DATA) {
        if !for_us(m.target_system, m.target_component) {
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
        let from = sender(h);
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
        let expected = up.first + up.items.len() as u16;
        if !mission_type_ok(t) {
            self.mission_ack(from, MavMissionResult::MAV_MISSION_UNSUPPORTED, t);
            return;
        }
        if seq != expected {
            // ArduPilot: say so and keep waiting for the expected item.
            self.mission_ack(from, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, t);
            return;
        }
        // The refusal names the item and its command (MISSION_ACK itself cannot).
        let named = item
            .as_ref()
            .map(|i| format!(" ({:?})", i.command))
            .unwrap_or_default();
        let item = match item.and_then(|i| i.check(seq).map(|()| i)) {
            Ok(i) => i,
            Err(e) => {
                self.mission.upload = None;
                self.say(
                    MavSeverity::MAV_SEVERITY_WARNING,
                    &format!("Mission item {seq}{named} refused: {e:?}"),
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
            let next = up.first + up.items.len() as u16;
            self.request_item(next, from);
            return;
        }
        let done = self.mission.upload.take().expect("checked above");
        if done.first == 0 {
            self.mission.items = done.items;
        } else {
            // A partial write replaces its range (and may append one item at the end).
            for (i, item) in done.items.into_iter().enumerate() {
                let at = usize::from(done.first) + i;
                match self.mission.items.get_mut(at) {
                    Some(slot) => *slot = item,
                    None => self.mission.items.push(item),
                }
            }
        }
        let n = self.mission.items.len();
        self.mission.jumps = vec![0; n];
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
    pub(in crate::vehicle) fn mission_tick(&mut self) {
        let now = self.now;
        let Some(up) = self.mission.upload.as_mut() else {
            return;
        };
        if now.saturating_sub(up.last) < UPLOAD_RETRY {
            return;
        }
        up.tries += 1;
        up.last = now;
        let (seq, from, tries) = (up.first + up.items.len() as u16, up.from, up.tries);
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

    pub(in crate::vehicle) fn handle_mission_request_list(
        &mut self,
        h: &MavHeader,
        m: &MISSION_REQUEST_LIST_DATA,
    ) {
        if !for_us(m.target_system, m.target_component) {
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
    pub(in crate::vehicle) fn handle_mission_request(
        &mut self,
        h: &MavHeader,
        target: (u8, u8),
        seq: u16,
        t: MavMissionType,
        int: bool,
    ) {
        if !for_us(target.0, target.1) {
            return;
        }
        let to = sender(h);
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

    pub(in crate::vehicle) fn handle_mission_clear_all(
        &mut self,
        h: &MavHeader,
        m: &MISSION_CLEAR_ALL_DATA,
    ) {
        if !for_us(m.target_system, m.target_component) {
            return;
        }
        let from = sender(h);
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
        self.mission.side = Side::Done;
    }

    /// MISSION_SET_CURRENT / MAV_CMD_DO_SET_MISSION_CURRENT: fly item `seq` next.
    pub(in crate::vehicle) fn set_mission_current(&mut self, seq: u16) -> Result<(), String> {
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
}
