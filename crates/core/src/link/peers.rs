//! Pure: the peers a `udpin` link answers, kept so that nobody can crowd a ground station out.
//!
//! A peer is *proven* once a heartbeat it sent passed the link's security layer (an allowed
//! system id, and signed when signing is on): at most [`MAX_PROVEN`] of them are kept, and a
//! live proven peer is never evicted (a newcomer waits until one has been silent for
//! [`PEER_TTL`]). Every other sender is *unproven* and shares a small pool of
//! [`MAX_UNPROVEN`] places, the oldest evicted first, so that a station that has not sent its
//! first heartbeat yet still hears its answers, but a flood of spoofed source addresses only
//! ever displaces itself.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// How long a peer keeps getting our traffic after it went quiet.
pub const PEER_TTL: Duration = Duration::from_secs(30);
/// At most this many proven peers.
pub const MAX_PROVEN: usize = 8;
/// At most this many unproven peers.
pub const MAX_UNPROVEN: usize = 4;

/// The peers of one link.
#[derive(Debug, Default)]
pub struct Peers {
    proven: Vec<(SocketAddr, Instant)>,
    unproven: Vec<(SocketAddr, Instant)>,
}

impl Peers {
    /// `from` sent a datagram at `now`.
    pub fn heard(&mut self, from: SocketAddr, now: Instant) {
        self.expire(now);
        if let Some(p) = self.proven.iter_mut().find(|(a, _)| *a == from) {
            p.1 = now;
            return;
        }
        self.unproven.retain(|(a, _)| *a != from);
        if self.unproven.len() >= MAX_UNPROVEN {
            self.unproven.remove(0);
        }
        self.unproven.push((from, now));
    }

    /// `from` proved itself at `now` (an admitted heartbeat). `false` when the proven pool is
    /// full of live peers: it stays unproven.
    pub fn prove(&mut self, from: SocketAddr, now: Instant) -> bool {
        self.expire(now);
        if let Some(p) = self.proven.iter_mut().find(|(a, _)| *a == from) {
            p.1 = now;
            return true;
        }
        if self.proven.len() >= MAX_PROVEN {
            return false;
        }
        self.unproven.retain(|(a, _)| *a != from);
        self.proven.push((from, now));
        true
    }

    /// Whether `addr` is a proven peer.
    pub fn is_proven(&self, addr: SocketAddr) -> bool {
        self.proven.iter().any(|(a, _)| *a == addr)
    }

    /// Every peer to send to, proven first.
    pub fn all(&self) -> impl Iterator<Item = SocketAddr> + '_ {
        self.proven.iter().chain(&self.unproven).map(|(a, _)| *a)
    }

    fn expire(&mut self, now: Instant) {
        let live = |(_, t): &(SocketAddr, Instant)| now.duration_since(*t) < PEER_TTL;
        self.proven.retain(live);
        self.unproven.retain(live);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn a_flood_of_unproven_senders_never_evicts_a_proven_peer() {
        let t0 = Instant::now();
        let mut peers = Peers::default();
        peers.heard(addr(1), t0);
        assert!(peers.prove(addr(1), t0));
        for port in 100..1000 {
            peers.heard(addr(port), t0 + Duration::from_millis(u64::from(port)));
        }
        let all: Vec<_> = peers.all().collect();
        assert_eq!(all.len(), 1 + MAX_UNPROVEN);
        assert_eq!(all[0], addr(1));
        assert!(all.contains(&addr(999)), "the newest unproven is heard");
    }

    #[test]
    fn a_full_proven_pool_admits_a_newcomer_only_once_a_peer_fell_silent() {
        let t0 = Instant::now();
        let mut peers = Peers::default();
        for port in 0..MAX_PROVEN as u16 {
            assert!(peers.prove(addr(port), t0));
        }
        assert!(!peers.prove(addr(500), t0 + Duration::from_secs(1)));
        assert!(!peers.is_proven(addr(500)));
        for port in 1..MAX_PROVEN as u16 {
            peers.heard(addr(port), t0 + PEER_TTL / 2);
        }
        assert!(peers.prove(addr(500), t0 + PEER_TTL));
        assert!(!peers.is_proven(addr(0)), "the silent one expired");
    }
}
