//! Pure: how much each ground-station sender may ask of the control side. A sender is a peer
//! of one link ([`Sender`]: a UDP source address, a TCP client, a serial link's one peer). A
//! proven sender (its heartbeat passed the security layer: an allowed system id, signed when
//! signing is on; a link's configured `udpout`/`tcpout` peer; a serial link's peer) has a
//! share of its own; all unproven senders of a link share one, so a flood from any number of
//! spoofed ports costs the control side at most one share more, and never takes a proven
//! station's: a proven station is limited only by its own traffic. Two limits (what they
//! refuse is dropped and counted by the caller):
//!
//! - **Messages**: at most [`PER_SENDER`] a second handed to the control side (after a burst
//!   of as many). What comes faster waits in its share's queue ([`PER_SHARE_QUEUE`]) and goes
//!   on as the share earns its tokens back; only what overflows that queue is dropped and
//!   counted. So a station that asks and waits for each answer (a TIMESYNC or mission-item
//!   ping-pong, a few hundred a second on loopback) is slowed to the rate, never loses a
//!   request and waits for no timeout, while a flood loses what is beyond it. Why: under a
//!   flood of valid messages (50,000 a second from 16 ports, `benches/flood.rs`) the control
//!   thread handled every admitted message, a few µs each, so it was busy all the time and a
//!   state sample waited behind the messages in hand (13.8 ms p99 on two shared cores).
//!   Bounding what reaches the control thread per sender bounds that work at its cause.
//!   [`PER_SENDER`] is about what a 57600-baud telemetry radio carries, the link ArduPilot's
//!   ground-station messages come over; a ground station's own traffic (heartbeat, commands,
//!   parameter, mission and FTP requests, each waiting for its answer) stays below it. (A
//!   limit that dropped instead of queueing broke tests/realtime_delay.rs: pymavlink's
//!   TIMESYNC loop there asks again as soon as its answer comes, about 4,000 times a second,
//!   until GCS_RTT_MS comes, and its request after the first 250 got no reply.)
//! - **Lists**: one PARAM_REQUEST_LIST, and one MISSION_REQUEST_LIST of each mission type, per
//!   [`LIST_EVERY`] (QGroundControl asks for the mission, fence and rally lists at once): their
//!   answers are many times their size (PARAM_REQUEST_LIST: every parameter, about 2.7 KB for
//!   14 bytes with 73 parameters), so a sender repeating them would turn the link into an
//!   amplifier. A station's repeats cost only its own share, so strangers cannot use up the
//!   real station's lists. (MAVLink FTP and mission items are answered one message per
//!   request: the message limit bounds them.)

use crate::link::Sender;
use mavlink::dialects::common::MavMessage;
use std::collections::{HashMap, VecDeque};
use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// Messages a second per proven sender, and for all unproven senders of a link together.
pub const PER_SENDER: f64 = 250.0;
/// A share holds this many tokens (a burst after a quiet second).
const BURST: f64 = PER_SENDER;
/// Messages of one share waiting for its tokens; beyond, they are dropped and counted.
pub const PER_SHARE_QUEUE: usize = 64;
/// One list request of each kind per share per this period.
pub const LIST_EVERY: Duration = Duration::from_secs(1);
/// At most this many shares are remembered (proven senders come and go); past it the stalest
/// share with nothing queued is forgotten (it starts afresh, with a full share, if it comes
/// back); when every share has messages queued, the newcomer's message is dropped.
const MAX_SHARES: usize = 64;

/// Whose share a message takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Share {
    /// A proven sender of a link (its address; `None`: a serial link's peer).
    Proven(usize, Option<SocketAddr>),
    /// All unproven senders of a link.
    Unproven(usize),
}

/// Why a message will not reach the control side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limited {
    /// Its share's queue is full: its sender is far over [`PER_SENDER`].
    Rate,
    /// A list request of the same kind from the same share within [`LIST_EVERY`].
    List,
}

/// One share's tokens, waiting messages and list requests.
#[derive(Debug)]
struct Account<T> {
    tokens: f64,
    /// When the tokens were last topped up.
    at: Instant,
    queue: VecDeque<T>,
    /// When each kind of list was last taken ([`list_kind`]).
    lists: Vec<(u32, Instant)>,
}

impl<T> Account<T> {
    fn top_up(&mut self, now: Instant) {
        let elapsed = now.saturating_duration_since(self.at).as_secs_f64();
        self.tokens = (self.tokens + elapsed * PER_SENDER).min(BURST);
        self.at = now;
    }

    /// When the first waiting message will have its token (`None`: none waits).
    fn due(&self) -> Option<Instant> {
        self.queue.front()?;
        let missing = (1.0 - self.tokens).max(0.0);
        Some(self.at + Duration::from_secs_f64(missing / PER_SENDER))
    }
}

/// Every share's account; `T` is what is handed on (an admitted message and its sender).
#[derive(Debug)]
pub struct InboundLimiter<T> {
    accounts: HashMap<Share, Account<T>>,
    /// Messages waiting in all shares.
    waiting: usize,
}

impl<T> Default for InboundLimiter<T> {
    fn default() -> Self {
        Self {
            accounts: HashMap::new(),
            waiting: 0,
        }
    }
}

/// A list request's kind: PARAM_REQUEST_LIST, or MISSION_REQUEST_LIST by mission type;
/// `None` for every other message.
pub fn list_kind(m: &MavMessage) -> Option<u32> {
    match m {
        MavMessage::PARAM_REQUEST_LIST(_) => Some(0),
        MavMessage::MISSION_REQUEST_LIST(m) => Some(1 + m.mission_type as u32),
        _ => None,
    }
}

impl<T> InboundLimiter<T> {
    /// Takes `item` (a message from `sender` on link `link`, a list request of kind `list`
    /// ([`list_kind`]) or none) in at `now`: queued in its share, to be taken by
    /// [`InboundLimiter::ready`], or refused.
    pub fn offer(
        &mut self,
        link: usize,
        sender: Sender,
        list: Option<u32>,
        item: T,
        now: Instant,
    ) -> Result<(), Limited> {
        let share = if sender.proven {
            Share::Proven(link, sender.addr)
        } else {
            Share::Unproven(link)
        };
        if !self.accounts.contains_key(&share) && self.accounts.len() >= MAX_SHARES {
            let stalest = self
                .accounts
                .iter()
                .filter(|(_, a)| a.queue.is_empty())
                .min_by_key(|(_, a)| a.at)
                .map(|(k, _)| *k);
            match stalest {
                Some(k) => {
                    self.accounts.remove(&k);
                }
                None => return Err(Limited::Rate),
            }
        }
        let a = self.accounts.entry(share).or_insert(Account {
            tokens: BURST,
            at: now,
            queue: VecDeque::new(),
            lists: Vec::new(),
        });
        a.top_up(now);
        if a.queue.len() >= PER_SHARE_QUEUE {
            return Err(Limited::Rate);
        }
        if let Some(kind) = list {
            a.lists
                .retain(|(_, t)| now.saturating_duration_since(*t) < LIST_EVERY);
            if a.lists.iter().any(|(k, _)| *k == kind) {
                return Err(Limited::List);
            }
            a.lists.push((kind, now));
        }
        a.queue.push_back(item);
        self.waiting += 1;
        Ok(())
    }

    /// Takes every waiting message whose share has a token at `now` (each share's in order).
    pub fn ready(&mut self, now: Instant, mut take: impl FnMut(T)) {
        if self.waiting == 0 {
            return;
        }
        for a in self.accounts.values_mut() {
            if a.queue.is_empty() {
                continue;
            }
            a.top_up(now);
            while a.tokens >= 1.0 {
                let Some(item) = a.queue.pop_front() else {
                    break;
                };
                a.tokens -= 1.0;
                self.waiting -= 1;
                take(item);
            }
        }
    }

    /// When the next waiting message will have its token (`None`: nothing waits).
    pub fn next_due(&self) -> Option<Instant> {
        if self.waiting == 0 {
            return None;
        }
        self.accounts.values().filter_map(Account::due).min()
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{
        MavMissionType, HEARTBEAT_DATA, MISSION_REQUEST_LIST_DATA, PARAM_REQUEST_LIST_DATA,
        TIMESYNC_DATA,
    };

    fn from(port: u16, proven: bool) -> Sender {
        Sender {
            addr: Some(SocketAddr::from(([127, 0, 0, 1], port))),
            proven,
        }
    }

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    fn param_list() -> MavMessage {
        MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        })
    }

    fn mission_list(t: MavMissionType) -> MavMessage {
        MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: t,
        })
    }

    /// Offers `m` from `sender` on `link` and takes what is ready at once: how many went on.
    fn through(
        lim: &mut InboundLimiter<u16>,
        link: usize,
        sender: Sender,
        m: &MavMessage,
        now: Instant,
    ) -> Result<usize, Limited> {
        let tag = sender.addr.map_or(0, |a| a.port());
        lim.offer(link, sender, list_kind(m), tag, now)?;
        let mut n = 0;
        lim.ready(now, |_| n += 1);
        Ok(n)
    }

    #[test]
    fn unproven_senders_share_one_rate_and_never_take_a_proven_stations() {
        let t0 = Instant::now();
        let mut lim = InboundLimiter::default();
        let (mut flood, mut station) = (0, 0);
        // One second: 50,000 messages from 1,000 unproven ports, 50 from a proven station.
        for i in 0..50_000u32 {
            let now = t0 + Duration::from_micros(u64::from(i) * 20);
            let port = 1000 + (i % 1000) as u16;
            let _ = lim.offer(0, from(port, false), None, port, now);
            if i % 1000 == 0 {
                lim.offer(0, from(1, true), None, 1, now).unwrap();
            }
            lim.ready(now, |tag| match tag {
                1 => station += 1,
                _ => flood += 1,
            });
        }
        assert_eq!(station, 50, "every message of the proven station, at once");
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
    fn a_station_asking_and_waiting_faster_than_its_rate_is_slowed_and_loses_nothing() {
        // A TIMESYNC loop that asks again as soon as its answer comes, 4,000 times a second if
        // it could (pymavlink in tests/realtime_delay.rs): every request is answered, at the
        // share's rate once its burst is spent.
        let t0 = Instant::now();
        let mut lim = InboundLimiter::default();
        let ask = MavMessage::TIMESYNC(TIMESYNC_DATA::default());
        let station = from(14550, true);
        let (mut now, mut answered) = (t0, 0u32);
        while now < t0 + Duration::from_secs(3) {
            lim.offer(0, station, list_kind(&ask), 0, now)
                .expect("one request outstanding is never refused");
            let mut got = false;
            while !got {
                lim.ready(now, |_| got = true);
                if !got {
                    now = lim.next_due().expect("the request waits for its token");
                }
            }
            answered += 1;
            now += Duration::from_micros(250);
        }
        let most = BURST + 3.0 * PER_SENDER + 1.0;
        assert!(
            f64::from(answered) >= 3.0 * PER_SENDER && f64::from(answered) <= most,
            "{answered} answers in 3 s"
        );
    }

    #[test]
    fn a_share_over_its_rate_queues_then_drops_and_each_link_has_its_own_pool() {
        let t0 = Instant::now();
        let mut lim = InboundLimiter::default();
        let burst: usize = (0..BURST as usize)
            .map(|_| through(&mut lim, 0, from(7, true), &heartbeat(), t0).unwrap())
            .sum();
        assert_eq!(burst, BURST as usize);
        for _ in 0..PER_SHARE_QUEUE {
            assert_eq!(through(&mut lim, 0, from(7, true), &heartbeat(), t0), Ok(0));
        }
        assert_eq!(
            lim.offer(0, from(7, true), None, 7, t0),
            Err(Limited::Rate),
            "its queue is full"
        );
        let due = lim.next_due().unwrap();
        assert!(due > t0 && due <= t0 + Duration::from_secs_f64(1.0 / PER_SENDER));
        let mut later = 0;
        lim.ready(t0 + Duration::from_millis(40), |_| later += 1);
        assert_eq!(later, 10, "released as the tokens come back");
        // The same address on another link, and a serial link's peer, have shares of their own.
        assert_eq!(through(&mut lim, 1, from(7, true), &heartbeat(), t0), Ok(1));
        let serial = Sender {
            addr: None,
            proven: true,
        };
        assert_eq!(through(&mut lim, 2, serial, &heartbeat(), t0), Ok(1));
        // Link 0's unproven pool spent: link 1's still flows.
        for _ in 0..1000 {
            let _ = through(&mut lim, 0, from(9, false), &heartbeat(), t0);
        }
        assert_eq!(
            through(&mut lim, 0, from(10, false), &heartbeat(), t0),
            Err(Limited::Rate)
        );
        assert_eq!(
            through(&mut lim, 1, from(10, false), &heartbeat(), t0),
            Ok(1)
        );
    }

    #[test]
    fn lists_are_one_per_kind_and_share_a_second_and_strangers_spend_only_their_pool() {
        let t0 = Instant::now();
        let mut lim = InboundLimiter::default();
        // Strangers from many ports: one parameter list a second between them all.
        let answered = (0..200u16)
            .filter(|p| {
                let now = t0 + Duration::from_millis(u64::from(*p));
                through(&mut lim, 0, from(2000 + p, false), &param_list(), now) == Ok(1)
            })
            .count();
        assert_eq!(answered, 1);
        // The real station gets its parameter list and QGC's three mission lists at once.
        let station = from(1, true);
        assert_eq!(through(&mut lim, 0, station, &param_list(), t0), Ok(1));
        for t in [
            MavMissionType::MAV_MISSION_TYPE_MISSION,
            MavMissionType::MAV_MISSION_TYPE_FENCE,
            MavMissionType::MAV_MISSION_TYPE_RALLY,
        ] {
            assert_eq!(through(&mut lim, 0, station, &mission_list(t), t0), Ok(1));
        }
        // A repeat within the period is refused, and taken again after it.
        assert_eq!(
            through(&mut lim, 0, station, &param_list(), t0 + LIST_EVERY / 2),
            Err(Limited::List)
        );
        assert_eq!(
            through(&mut lim, 0, station, &param_list(), t0 + LIST_EVERY),
            Ok(1)
        );
    }

    #[test]
    fn shares_beyond_the_bound_forget_the_stalest_idle_one() {
        let t0 = Instant::now();
        let mut lim = InboundLimiter::default();
        for p in 0..(MAX_SHARES as u16 * 2) {
            let now = t0 + Duration::from_millis(u64::from(p));
            assert_eq!(
                through(&mut lim, 0, from(p, true), &heartbeat(), now),
                Ok(1)
            );
        }
        assert_eq!(lim.accounts.len(), MAX_SHARES);
        assert!(lim.next_due().is_none(), "nothing waits");
    }
}
