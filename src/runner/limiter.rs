//! Pure: how many ground-station messages a second each sender may hand the control side. A
//! proven sender ([`crate::link::peers`]: an admitted heartbeat, i.e. an allowed system id and
//! signed when signing is on; or the link's configured `udpout` peer) has a bucket of its own;
//! all unproven senders share one, so a flood from any number of spoofed ports costs the
//! control side at most [`PER_SENDER`] a second more, and never takes a proven station's
//! share: a proven station is limited only by its own traffic. What is over the rate is
//! dropped and counted.
//!
//! Why: under a flood of valid messages (50,000 a second from 16 ports, `benches/flood.rs`)
//! the control thread handled every admitted message, a few µs each, so it was busy all the
//! time and a state sample waited behind the messages in hand and for the CPU the thread
//! had used (13.8 ms p99 on two shared cores). Bounding what reaches the control thread per
//! sender bounds that work at its cause. [`PER_SENDER`] is about what a 57600-baud telemetry
//! radio carries, the link ArduPilot's ground-station messages come over; a ground station's
//! own traffic (heartbeat, commands, parameter, mission and FTP requests, each waiting for
//! its answer) stays far below it.

use crate::link::Sender;
use std::collections::HashMap;
use std::net::SocketAddr;
use std::time::Instant;

/// Messages a second per proven sender, and for all unproven senders together.
pub const PER_SENDER: f64 = 250.0;
/// A bucket holds this many messages (a burst after a quiet second).
const BURST: f64 = PER_SENDER;
/// At most this many buckets are kept (proven senders come and go); past it the stalest goes.
const MAX_BUCKETS: usize = 64;

/// One sender's tokens and when they were last topped up.
#[derive(Debug, Clone, Copy)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

/// The buckets: `Some(addr)` for a proven sender, `None` for all unproven senders together.
#[derive(Debug, Default)]
pub struct InboundLimiter {
    buckets: HashMap<Option<SocketAddr>, Bucket>,
}

impl InboundLimiter {
    /// Whether one more message from `sender` (address, proven) may go to the control side at
    /// `now`. A link without addresses (serial) is not limited here.
    pub fn allow(&mut self, sender: Option<Sender>, now: Instant) -> bool {
        let Some(Sender { addr, proven }) = sender else {
            return true;
        };
        let key = proven.then_some(addr);
        if !self.buckets.contains_key(&key) && self.buckets.len() >= MAX_BUCKETS {
            if let Some(stalest) = self
                .buckets
                .iter()
                .min_by_key(|(_, b)| b.at)
                .map(|(k, _)| *k)
            {
                self.buckets.remove(&stalest);
            }
        }
        let b = self.buckets.entry(key).or_insert(Bucket {
            tokens: BURST,
            at: now,
        });
        b.tokens = (b.tokens + now.duration_since(b.at).as_secs_f64() * PER_SENDER).min(BURST);
        b.at = now;
        if b.tokens >= 1.0 {
            b.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn from(port: u16, proven: bool) -> Option<Sender> {
        Some(Sender {
            addr: SocketAddr::from(([127, 0, 0, 1], port)),
            proven,
        })
    }

    #[test]
    fn unproven_senders_share_one_rate_and_never_take_a_proven_stations() {
        let t0 = Instant::now();
        let mut lim = InboundLimiter::default();
        let (mut flood, mut station) = (0, 0);
        // One second: 50,000 messages from 1,000 unproven ports, 50 from a proven station.
        for i in 0..50_000u32 {
            let now = t0 + Duration::from_micros(u64::from(i) * 20);
            if lim.allow(from(1000 + (i % 1000) as u16, false), now) {
                flood += 1;
            }
            if i % 1000 == 0 && lim.allow(from(1, true), now) {
                station += 1;
            }
        }
        assert_eq!(station, 50, "every message of the proven station");
        assert!(
            flood <= (BURST + PER_SENDER) as u32 + 1,
            "{flood} of the flood"
        );
        assert!(
            flood >= PER_SENDER as u32,
            "{flood}: the unproven pool still flows"
        );
    }

    #[test]
    fn a_proven_sender_over_its_rate_is_limited_and_a_serial_link_is_not() {
        let t0 = Instant::now();
        let mut lim = InboundLimiter::default();
        let passed = (0..1000).filter(|_| lim.allow(from(7, true), t0)).count();
        assert_eq!(passed, BURST as usize);
        assert!(lim.allow(from(7, true), t0 + Duration::from_millis(10)));
        assert!((0..1000).all(|_| lim.allow(None, t0)));
    }
}
