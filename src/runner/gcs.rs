//! The ground-station side: serves every ground-station link ([`GcsEndpoint`]). Each link's
//! receiver runs in a task of its own that reads, decodes and admits (security layer) its
//! datagrams or bytes and hands each admitted message on through one bounded queue, which the
//! links take turns to fill (a flood on one link does not starve another's). Here each message
//! is routed as ArduPilot routes between its channels ([`Router`]): handed to the control side
//! (bounded queue) when it is for the vehicle or broadcast, forwarded unchanged to the other
//! links its target was seen on, never back. What the control side says is encoded, signed per
//! link and sent: telemetry to every peer of every link, an answer to the station that asked
//! only (its link and peer: [`Asker`]), as ArduPilot answers on the channel a request came in
//! on, so the answers to a flood go to the flood. It runs on the caller's runtime, never on the
//! control thread: a flood costs this side its time, not the control loop's.
//!
//! Fairness here: telemetry first (the heartbeat and the streams are never behind a flood),
//! then inbound messages and answers in turn (one queued answer after each message taken in),
//! so a flood of requests neither starves the answers to the real station nor the reading of
//! its messages. Each sender may hand the control side only so much ([`InboundLimiter`]:
//! [`super::limiter::PER_SENDER`] messages a second and one list of each kind a second;
//! proven stations each a share of their own, unproven senders one per link between them), so
//! a valid flood costs the control thread a bounded time and strangers cannot use up the real
//! station's lists. A link lost for good is opened again every [`REOPEN_EVERY`] if it has a
//! [`GcsEndpoint::reopen`] address (a serial device); the signing replay state is written back
//! every [`REPLAY_SAVE_EVERY`], and the tlog records every link.

use super::control::{Answer, Asked, Asker};
use super::limiter::{list_kind, InboundLimiter, Limited};
use super::{QueueCounters, REOPEN_EVERY, REPLAY_SAVE_EVERY};
use crate::link::routing::{Envelope, Router};
use crate::link::security::Notice;
use crate::link::tlog::Tlog;
use crate::link::{Encoder, Inbound, Link, LinkAddr, LinkError, LinkRx, LinkTx, Security, Sender};
use crate::vehicle::{COMPONENT_ID, SYSTEM_ID};
use mavlink::dialects::common::MavMessage;
use mavlink::Message as _;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Instant;
use tokio::sync::mpsc;
use tokio::task::JoinSet;
use tokio::time::{sleep_until, MissedTickBehavior};

/// Admitted messages of all links waiting to be routed; the links' receivers take turns to
/// fill it, and wait (each holding at most one message) while it is full.
const INBOUND_EVENTS: usize = 64;

/// One ground-station link of a run.
pub struct GcsEndpoint {
    /// The open link (with its security layer on).
    pub link: Link,
    /// Where to open it again when it is lost for good (a serial device unplugged): the run
    /// goes on without it meanwhile. `None`: such a loss ends the run.
    pub reopen: Option<LinkAddr>,
}

/// The ground-station side's queues to and from the control side.
pub(super) struct Queues {
    pub to_control: mpsc::Sender<Asked>,
    pub notices: mpsc::UnboundedSender<Notice>,
    pub telemetry: mpsc::Receiver<MavMessage>,
    pub answers: mpsc::Receiver<Answer>,
    pub counters: Arc<QueueCounters>,
}

/// The ground-station side of a run.
pub(super) struct GcsSide<'a> {
    pub endpoints: Vec<GcsEndpoint>,
    pub queues: Queues,
    pub tlog: Option<&'a Tlog>,
    /// The links' security layer (shared state: one of them is enough to save and to ask).
    pub security: Option<Arc<Security>>,
}

/// What a link's receiver task reports. Nearly every event is a message: it is not boxed.
#[allow(clippy::large_enum_variant)]
enum Event {
    /// A message of link `.0` and its sender there.
    Message(usize, Inbound, Sender),
    /// Lost for good, being opened again.
    Down(usize, LinkError),
    /// Open again: its new sending half.
    Back(usize, LinkTx),
    /// Lost for good, with no way back: the run ends.
    Lost(LinkError),
}

impl GcsSide<'_> {
    /// Serves the links until one fails for good (never, for those with a reopen address).
    pub async fn run(mut self) -> Result<(), LinkError> {
        let mut enc = Encoder::new(SYSTEM_ID, COMPONENT_ID);
        let mut replay_save = tokio::time::interval(REPLAY_SAVE_EVERY);
        replay_save.set_missed_tick_behavior(MissedTickBehavior::Delay);
        replay_save.reset();
        let (events_tx, mut events) = mpsc::channel(INBOUND_EVENTS);
        // Dropped with this future: every receiver task ends with the run.
        let mut receivers = JoinSet::new();
        let mut txs = Vec::new();
        for (i, GcsEndpoint { link, reopen }) in
            std::mem::take(&mut self.endpoints).into_iter().enumerate()
        {
            let security = link.security().cloned();
            txs.push(Some(link.tx));
            receivers.spawn(receive(i, link.rx, reopen, security, events_tx.clone()));
        }
        drop(events_tx);
        let mut router = Router::new(SYSTEM_ID, COMPONENT_ID, txs.len(), Instant::now());
        let mut limiter = InboundLimiter::<Asked>::default();
        loop {
            let due = limiter.next_due();
            tokio::select! {
                biased;
                Some(m) = self.queues.telemetry.recv() => {
                    self.send(&mut enc, &m, &txs, (0..txs.len()).collect());
                }
                // Messages that waited for their sender's share, before new ones are read.
                _ = sleep_until(due.unwrap_or_else(Instant::now).into()), if due.is_some() => {
                    self.hand_on(&mut limiter);
                }
                _ = replay_save.tick() => {
                    if let Some(sec) = self.security.clone() {
                        tokio::task::spawn_blocking(move || save_replay_state(&sec));
                    }
                }
                Some(ev) = events.recv() => match ev {
                    Event::Message(i, m, sender) => {
                        self.take_in(&mut router, &mut limiter, &txs, i, m, sender);
                        if let Ok(a) = self.queues.answers.try_recv() {
                            self.answer(&mut enc, &a, &txs);
                        }
                    }
                    Event::Down(i, e) => {
                        tracing::error!(cause = %e, link = i, "ground-station link lost: controlling on, reopening it");
                        txs[i] = None;
                    }
                    Event::Back(i, tx) => txs[i] = Some(tx),
                    Event::Lost(e) => return Err(e),
                },
                Some(a) = self.queues.answers.recv() => self.answer(&mut enc, &a, &txs),
            }
            self.pass_notices();
        }
    }

    /// One admitted message from `sender` on link `from`: recorded, routed (forwarded to
    /// other links unchanged, dropped and counted beyond their forwarding budget), and passed
    /// on to the control side with its sender if it is for the vehicle, unless its sender is
    /// over its share ([`InboundLimiter`]) or the queue is full (dropped and counted).
    fn take_in(
        &mut self,
        router: &mut Router,
        limiter: &mut InboundLimiter<Asked>,
        txs: &[Option<LinkTx>],
        from: usize,
        m: Inbound,
        sender: Sender,
    ) {
        if let Some(log) = self.tlog {
            log.record(&m.frame);
        }
        let d = router.route(from, &envelope(&m), Instant::now());
        for i in d.forward {
            if let Some(tx) = &txs[i] {
                tx.forward_frame(&m.frame);
            }
        }
        if !d.over_budget.is_empty() {
            self.queues
                .counters
                .forward_dropped
                .fetch_add(d.over_budget.len() as u64, Ordering::Relaxed);
        }
        if !d.local {
            return;
        }
        let list = list_kind(&m.message);
        let asked = Asked {
            inbound: m,
            from: Asker {
                link: from,
                addr: sender.addr,
            },
        };
        let counters = &self.queues.counters;
        match limiter.offer(from, sender, list, asked, Instant::now()) {
            Ok(()) => self.hand_on(limiter),
            Err(Limited::Rate) => {
                counters
                    .inbound_rate_limited
                    .fetch_add(1, Ordering::Relaxed);
            }
            Err(Limited::List) => {
                counters.lists_refused.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Hands the control side every message whose sender's share allows it now (dropped and
    /// counted when its queue is full).
    fn hand_on(&self, limiter: &mut InboundLimiter<Asked>) {
        limiter.ready(Instant::now(), |asked| {
            if self.queues.to_control.try_send(asked).is_err() {
                self.queues
                    .counters
                    .inbound_dropped
                    .fetch_add(1, Ordering::Relaxed);
            }
        });
    }

    /// Passes on what the security layer has to say (a key change, a refusal: produced while
    /// receiving, also for messages it consumed or refused).
    fn pass_notices(&self) {
        if let Some(sec) = &self.security {
            for notice in sec.take_notices() {
                let _ = self.queues.notices.send(notice);
            }
        }
    }

    /// An answer goes to the station that asked only: its link (if it is up) and its peer there.
    fn answer(&self, enc: &mut Encoder, a: &Answer, txs: &[Option<LinkTx>]) {
        let Some(tx) = txs.get(a.to.link).and_then(Option::as_ref) else {
            return;
        };
        let frame = enc.encode(&a.message);
        // Logged as it went on the wire: after signing.
        if let (Some(log), Some(wire)) = (self.tlog, tx.send_frame_to(&frame, a.to.addr)) {
            log.record(&wire);
        }
    }

    /// Encodes `m` once and sends it to every peer of `links`, signed by each link's layer.
    fn send(&self, enc: &mut Encoder, m: &MavMessage, txs: &[Option<LinkTx>], links: Vec<usize>) {
        let frame = enc.encode(m);
        let mut logged = false;
        for tx in links.into_iter().filter_map(|i| txs[i].as_ref()) {
            let wire = tx.send_frame(&frame);
            // Logged once, as it went on the wire: after signing.
            if let (Some(log), Some(wire), false) = (self.tlog, wire, logged) {
                log.record(&wire);
                logged = true;
            }
        }
    }
}

/// What the router needs to know of a message.
fn envelope(m: &Inbound) -> Envelope {
    Envelope {
        // A frame carries one byte; the header's wider field never holds more.
        system_id: u8::try_from(m.header.system_id).unwrap_or(0),
        component_id: m.header.component_id,
        target_system: m.message.target_system_id(),
        target_component: m.message.target_component_id(),
        heartbeat: matches!(m.message, MavMessage::HEARTBEAT(_)),
        link_local: matches!(m.message, MavMessage::RADIO_STATUS(_)),
        len: m.frame.len(),
    }
}

/// Link `i`'s receiver: hands every admitted message on (waiting its turn while the queue is
/// full), logs transient errors, and reopens the link when it is lost for good if it can.
async fn receive(
    i: usize,
    mut rx: LinkRx,
    reopen_at: Option<LinkAddr>,
    security: Option<Arc<Security>>,
    events: mpsc::Sender<Event>,
) {
    loop {
        match rx.recv().await {
            Ok(m) => {
                // Read at once: the next message may come from another peer.
                let sender = rx.last_sender();
                if events.send(Event::Message(i, m, sender)).await.is_err() {
                    return;
                }
            }
            Err(e) if e.is_fatal() => {
                let Some(addr) = &reopen_at else {
                    let _ = events.send(Event::Lost(e)).await;
                    return;
                };
                if events.send(Event::Down(i, e)).await.is_err() {
                    return;
                }
                let link = loop {
                    tokio::time::sleep(REOPEN_EVERY).await;
                    if let Some(link) = reopen(addr, &security).await {
                        break link;
                    }
                };
                rx = link.rx;
                if events.send(Event::Back(i, link.tx)).await.is_err() {
                    return;
                }
            }
            Err(e) => tracing::warn!(cause = %e, link = i, "link error"),
        }
    }
}

/// Opens a ground-station link at `addr` again, with the security layer it had.
async fn reopen(addr: &LinkAddr, security: &Option<Arc<Security>>) -> Option<Link> {
    match Link::open(addr).await {
        Ok(mut link) => {
            if let Some(sec) = security {
                link.secure(sec.clone());
            }
            tracing::warn!(link = %addr, "ground-station link back");
            Some(link)
        }
        Err(e) => {
            tracing::debug!(cause = %e, "ground-station link still gone");
            None
        }
    }
}

/// Writes a link's signing replay state back (if it changed); a failure is logged.
pub(super) fn save_replay_state(security: &Security) {
    if let Err(e) = security.save_replay_state() {
        tracing::error!(cause = %e, "signing replay state not saved");
    }
}
