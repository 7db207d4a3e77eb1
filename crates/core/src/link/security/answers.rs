//! Pure: per-station rate limits on the requests whose answer is much larger than the request
//! (PARAM_REQUEST_LIST: every parameter; MISSION_REQUEST_LIST: a mission download), so that
//! one station cannot turn the link into an amplifier by repeating them. A station is its
//! system id (signed, when signing is on); all stations together are bounded too, so spoofing
//! many system ids does not multiply the answers.

use std::collections::HashMap;
use std::time::{Duration, Instant};

/// One list request per station and kind per this period.
pub(super) const LIST_EVERY: Duration = Duration::from_secs(1);
/// At most this many list requests of all stations per [`LIST_EVERY`].
const LIST_BURST: usize = 4;
/// At most this many stations are remembered (the oldest forgotten first).
const MAX_STATIONS: usize = 64;

/// When each station's last list request of each kind was admitted.
#[derive(Debug, Default)]
pub(super) struct ListLimiter {
    last: HashMap<(u32, u32), Instant>,
    recent: Vec<Instant>,
}

impl ListLimiter {
    /// Whether a list request of kind `kind` from `sysid` at `now` is answered.
    pub(super) fn allow(&mut self, sysid: u32, kind: u32, now: Instant) -> bool {
        self.recent
            .retain(|t| now.saturating_duration_since(*t) < LIST_EVERY);
        if self.recent.len() >= LIST_BURST {
            return false;
        }
        let key = (sysid, kind);
        if let Some(t) = self.last.get(&key) {
            if now.saturating_duration_since(*t) < LIST_EVERY {
                return false;
            }
        }
        if self.last.len() >= MAX_STATIONS && !self.last.contains_key(&key) {
            if let Some(oldest) = self.last.iter().min_by_key(|(_, t)| **t).map(|(k, _)| *k) {
                self.last.remove(&oldest);
            }
        }
        self.last.insert(key, now);
        self.recent.push(now);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_station_gets_one_list_a_period_and_all_of_them_a_few() {
        let t0 = Instant::now();
        let mut l = ListLimiter::default();
        assert!(l.allow(255, 21, t0));
        assert!(!l.allow(255, 21, t0 + LIST_EVERY / 2), "repeated");
        assert!(l.allow(255, 43, t0), "another kind");
        assert!(l.allow(255, 21, t0 + LIST_EVERY));
        // Many spoofed system ids within one period: only a few answered.
        let answered = (1..=200)
            .filter(|s| l.allow(*s, 21, t0 + LIST_EVERY + Duration::from_millis(1)))
            .count();
        assert!(answered < LIST_BURST, "{answered}");
    }
}
