//! Replay protection of the signing layer: our signing clock (10 us since 2015-01-01, never
//! going back), the last accepted timestamp of each signed stream, and the file beside the key
//! where both survive a restart (written back periodically and at shutdown, as ArduPilot keeps
//! its signing timestamp with the key), so that a frame captured before a restart is still a
//! replay after it.

use super::key::write_private;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// A new stream whose first timestamp is this far behind our clock is a replay (10 us units:
/// one minute, as the MAVLink signing spec says).
pub(super) const NEW_STREAM_WINDOW: u64 = 60 * 100_000;

/// At most this many signed streams are remembered; past it the oldest is forgotten (only
/// validly signed frames create streams, so only key holders can fill it).
const MAX_STREAMS: usize = 4096;

/// A signed stream: (link id, system id, component id).
pub(super) type Stream = (u8, u32, u8);

/// Our signing clock and the streams seen.
#[derive(Debug, Default)]
pub(super) struct Replay {
    /// The last timestamp we used or accepted.
    timestamp: u64,
    /// Last accepted timestamp per stream, with its insertion order.
    streams: HashMap<Stream, (u64, u64)>,
    order: u64,
    /// Whether anything changed since the state was last written.
    dirty: bool,
}

/// The replay state file of a key file: beside it, with `.replay` appended.
pub fn replay_file(key_file: &Path) -> PathBuf {
    let mut name = key_file.as_os_str().to_os_string();
    name.push(".replay");
    PathBuf::from(name)
}

impl Replay {
    /// A clock at `now`, no streams.
    pub(super) fn new() -> Self {
        Self {
            timestamp: now_timestamp(),
            ..Self::default()
        }
    }

    /// Accepts `ts` on `stream` if it is newer than the stream's last one (or, for a stream not
    /// seen yet, at most a minute behind our clock); `false`: a replay.
    pub(super) fn accept(&mut self, stream: Stream, ts: u64) -> bool {
        self.timestamp = self.timestamp.max(now_timestamp());
        match self.streams.get(&stream) {
            Some(&(last, _)) if ts <= last => return false,
            None if ts.saturating_add(NEW_STREAM_WINDOW) < self.timestamp => return false,
            _ => {}
        }
        if self.streams.len() >= MAX_STREAMS && !self.streams.contains_key(&stream) {
            if let Some(oldest) = self
                .streams
                .iter()
                .min_by_key(|(_, &(_, order))| order)
                .map(|(k, _)| *k)
            {
                self.streams.remove(&oldest);
            }
        }
        self.order += 1;
        self.streams.insert(stream, (ts, self.order));
        self.timestamp = self.timestamp.max(ts);
        self.dirty = true;
        true
    }

    /// The timestamp for the next frame we sign: never behind the last one used, accepted or
    /// restored.
    pub(super) fn next_outgoing(&mut self) -> u64 {
        self.timestamp = self.timestamp.max(now_timestamp());
        let ts = self.timestamp;
        self.timestamp += 1;
        self.dirty = true;
        ts
    }

    /// A new key: its streams start afresh; the clock moves on to `initial` if it is ahead.
    pub(super) fn new_key(&mut self, initial: u64) {
        self.streams.clear();
        self.timestamp = self.timestamp.max(initial & 0xFFFF_FFFF_FFFF);
        self.dirty = true;
    }

    /// The state as text (`timestamp T`, then `stream LINK SYSID COMPID TS` lines) if it
    /// changed since the last call.
    pub(super) fn take_snapshot(&mut self) -> Option<String> {
        if !std::mem::take(&mut self.dirty) {
            return None;
        }
        let mut text = format!("timestamp {}\n", self.timestamp);
        for (&(link, sys, comp), &(ts, _)) in &self.streams {
            text.push_str(&format!("stream {link} {sys} {comp} {ts}\n"));
        }
        Some(text)
    }

    /// Takes in a state written by [`Replay::take_snapshot`]: the clock moves on to its
    /// timestamp, and its streams are known with their last timestamps.
    pub(super) fn restore(&mut self, text: &str) -> Result<(), String> {
        for (n, line) in text.lines().enumerate() {
            let bad = || format!("line {}: {line:?}", n + 1);
            let words: Vec<&str> = line.split_whitespace().collect();
            match words.as_slice() {
                [] => {}
                ["timestamp", t] => {
                    let t: u64 = t.parse().map_err(|_| bad())?;
                    self.timestamp = self.timestamp.max(t);
                }
                ["stream", link, sys, comp, ts] => {
                    let stream = (
                        link.parse().map_err(|_| bad())?,
                        sys.parse().map_err(|_| bad())?,
                        comp.parse().map_err(|_| bad())?,
                    );
                    let ts: u64 = ts.parse().map_err(|_| bad())?;
                    self.order += 1;
                    self.streams.insert(stream, (ts, self.order));
                    self.timestamp = self.timestamp.max(ts);
                }
                _ => return Err(bad()),
            }
        }
        Ok(())
    }
}

/// Writes a snapshot into `path` (privately and atomically, as the key).
pub(super) fn write(path: &Path, text: &str) -> std::io::Result<()> {
    write_private(path, text.as_bytes())
}

/// Our signing clock now: 10 us units since 2015-01-01 GMT (0 if the clock is before that).
pub(super) fn now_timestamp() -> u64 {
    let now = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_micros())
        .unwrap_or(0);
    (now.saturating_sub(1_420_070_400u128 * 1_000_000) / 10) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_restored_state_refuses_what_was_seen_before_and_keeps_the_clock_ahead() {
        let mut before = Replay::new();
        let now = now_timestamp();
        assert!(before.accept((1, 255, 190), now));
        assert!(before.accept((1, 255, 190), now + 5));
        let ahead = before.next_outgoing() + 1_000_000;
        before.new_key(ahead);
        assert!(before.accept((1, 255, 190), now + 6));
        let text = before.take_snapshot().expect("changed");
        assert!(before.take_snapshot().is_none(), "nothing new");

        let mut after = Replay::new();
        after.restore(&text).unwrap();
        assert!(!after.accept((1, 255, 190), now + 6), "replayed");
        assert!(after.accept((1, 255, 190), now + 7));
        assert!(after.next_outgoing() >= ahead, "outgoing never goes back");
        assert!(after.restore("stream 1 2").is_err());
    }
}
