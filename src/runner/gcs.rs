//! The ground-station side: receives, decodes and admits (security layer) every datagram of the
//! ground-station link, hands the admitted messages to the control side through a bounded
//! queue, and encodes, signs and sends what the control side says. It runs on the caller's
//! runtime, never on the control thread: a flood costs this side its time, not the control
//! loop's.
//!
//! Fairness here: telemetry first (the heartbeat and the streams are never behind a flood),
//! then inbound datagrams and answers in turn (one queued answer after each message taken in),
//! so a flood of requests neither starves the answers to the real station nor the reading of
//! its datagrams. It also reopens a lost serial device ([`super::Services::gcs_reopen`]),
//! writes the signing replay state back every [`REPLAY_SAVE_EVERY`], and records the tlog.

use super::{stop_if_fatal, QueueCounters, REOPEN_EVERY, REPLAY_SAVE_EVERY};
use crate::link::security::Notice;
use crate::link::tlog::Tlog;
use crate::link::{Encoder, Inbound, Link, LinkAddr, LinkError, Security};
use crate::vehicle::{COMPONENT_ID, SYSTEM_ID};
use mavlink::dialects::common::MavMessage;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use tokio::sync::mpsc;
use tokio::time::{Instant, MissedTickBehavior};

/// The ground-station side's queues to and from the control side.
pub(super) struct Queues {
    pub to_control: mpsc::Sender<Inbound>,
    pub notices: mpsc::UnboundedSender<Notice>,
    pub telemetry: mpsc::Receiver<MavMessage>,
    pub answers: mpsc::Receiver<MavMessage>,
    pub counters: Arc<QueueCounters>,
}

/// The ground-station side of a run.
pub(super) struct GcsSide<'a> {
    pub link: Link,
    pub queues: Queues,
    pub tlog: Option<&'a Tlog>,
    /// Where to open the link again when it is lost for good (`None`: the loss ends the run).
    pub reopen: Option<LinkAddr>,
    pub security: Option<Arc<Security>>,
}

impl GcsSide<'_> {
    /// Serves the link until it fails for good (never, with [`GcsSide::reopen`]).
    pub async fn run(mut self) -> Result<(), LinkError> {
        let mut enc = Encoder::new(SYSTEM_ID, COMPONENT_ID);
        let mut replay_save = tokio::time::interval(REPLAY_SAVE_EVERY);
        replay_save.set_missed_tick_behavior(MissedTickBehavior::Delay);
        replay_save.reset();
        let mut up = true;
        let mut reopen_tried = Instant::now();
        loop {
            tokio::select! {
                biased;
                Some(m) = self.queues.telemetry.recv() => {
                    if up {
                        self.send(&mut enc, &m);
                    }
                }
                _ = replay_save.tick() => {
                    if let Some(sec) = self.security.clone() {
                        tokio::task::spawn_blocking(move || save_replay_state(&sec));
                    }
                }
                m = self.link.rx.recv(), if up => match m {
                    Ok(m) => {
                        self.take_in(m);
                        if let Ok(a) = self.queues.answers.try_recv() {
                            self.send(&mut enc, &a);
                        }
                    }
                    Err(e) if e.is_fatal() && self.reopen.is_some() => {
                        tracing::error!(cause = %e, "ground-station link lost: controlling on, reopening it");
                        up = false;
                        reopen_tried = Instant::now();
                    }
                    Err(e) => stop_if_fatal(e)?,
                },
                Some(a) = self.queues.answers.recv() => {
                    if up {
                        self.send(&mut enc, &a);
                    }
                }
                _ = tokio::time::sleep_until(reopen_tried + REOPEN_EVERY), if !up => {
                    reopen_tried = Instant::now();
                    if let Some(addr) = &self.reopen {
                        if let Some(link) = reopen(addr, &self.security).await {
                            self.link = link;
                            up = true;
                        }
                    }
                }
            }
            self.pass_notices();
        }
    }

    /// One admitted message: recorded, passed on to the control side (dropped and counted
    /// when its queue is full), and whatever the security layer has to say with it.
    fn take_in(&mut self, m: Inbound) {
        if let Some(log) = self.tlog {
            log.record(&m.frame);
        }
        if self.queues.to_control.try_send(m).is_err() {
            self.queues
                .counters
                .inbound_dropped
                .fetch_add(1, Ordering::Relaxed);
        }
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

    fn send(&self, enc: &mut Encoder, m: &MavMessage) {
        let frame = enc.encode(m);
        // Logged as it went on the wire: after signing.
        if let (Some(log), Some(wire)) = (self.tlog, self.link.tx.send_frame(&frame)) {
            log.record(&wire);
        }
    }
}

/// Opens the ground-station link at `addr` again, with the security layer it had.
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
