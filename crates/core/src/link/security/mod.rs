//! The link's security layer: MAVLink 2 signing and a ground-station allow-list, applied inside
//! the link so that the vehicle only ever sees admitted messages and everything sent is signed.
//!
//! # Policy
//!
//! Every inbound message falls in one of two classes ([`classify`]):
//!
//! - **Read-only** ([`Class::ReadOnly`]): PARAM_REQUEST_READ, PARAM_REQUEST_LIST,
//!   MISSION_REQUEST_LIST, MISSION_REQUEST, MISSION_REQUEST_INT, RADIO_STATUS and a TIMESYNC
//!   *request* (`tc1 == 0`). They only make the vehicle answer, so they pass from any system
//!   id: telemetry and reads still flow to systems outside the allow-list. With signing off
//!   they pass unsigned.
//! - **State-changing** ([`Class::Changing`]): everything else, deny-by-default. That covers
//!   COMMAND_LONG/COMMAND_INT (all commands, even the ones that only request a message: one
//!   rule for one message type), SET_POSITION_TARGET_*, SET_MODE, PARAM_SET, MISSION_* uploads
//!   and clears, SET_GPS_GLOBAL_ORIGIN, REQUEST_DATA_STREAM (it changes stream rates, i.e. link
//!   load), SETUP_SIGNING, a TIMESYNC *reply* (it feeds the RTT estimate) and HEARTBEAT: a
//!   ground station's heartbeat keeps the GCS failsafe quiet, so a spoofed one must not count.
//!
//! With signing on (a key from a file, or from SETUP_SIGNING):
//! - every message but RADIO_STATUS must carry a valid signature, or it is refused and counted
//!   ([`SecurityCounters::unsigned_refused`]): state-changing ones so that nobody without the
//!   key changes anything, read-only ones so that an unsigned 14-byte PARAM_REQUEST_LIST does
//!   not bring kilobytes of answers to every peer (an amplifier), as ArduPilot refuses unsigned
//!   packets on a signing link;
//! - any signed frame whose signature does not match the key is refused
//!   ([`SecurityCounters::bad_signature`]), whatever its class;
//! - a validly signed frame whose timestamp is not newer than the last one seen on its stream
//!   `(link id, system id, component id)`, or that opens a new stream more than a minute behind
//!   our clock, is a replay and is refused ([`SecurityCounters::replayed`]). With a key file
//!   the streams and our clock are kept beside it ([`replay_file`]) and restored at start, so
//!   a frame captured before a restart is a replay after it too; outgoing timestamps never go
//!   back, not even across a restart with the system clock set back;
//! - every frame sent on the link is signed ([`Security::outgoing`]); a frame that cannot be
//!   signed (not exactly one MAVLink 2 frame) is dropped rather than sent unsigned.
//!
//! With an allow-list ([`AllowList`]), state-changing messages from other system ids are
//! dropped and counted ([`SecurityCounters::not_allowed`]); read-only ones still pass. The list
//! is read at every message, so whoever publishes it (the vehicle, from SYSID_MYGCS and
//! SYSID_ENFORCE) changes it on the running link.
//!
//! SETUP_SIGNING (addressed to our system id) is consumed here and never reaches the vehicle
//! (see `setup.rs`). It is obeyed only on a link trusted for it
//! ([`SecurityConfig::accept_setup_signing`]: by default none; the bridge trusts a serial link,
//! as ArduPilot trusts its USB port), only while the vehicle is disarmed ([`ArmedState`], as
//! ArduPilot), only from an allowed ground station, and while signing is on only when validly
//! signed; an all-zero key turns signing off. Every key change, and (at most once a second) a
//! refusal with its reason, becomes a [`Notice`] for the ground stations
//! ([`Security::take_notices`]). With a key file ([`SecurityConfig::key_file`]) the new key is
//! written there (atomically, mode 0600) and an all-zero key removes the file, so a restarted
//! bridge comes back signing with the key it was last given, as ArduPilot does; without one the
//! key lives in memory only.
//!
//! How often a station may ask for lists (PARAM_REQUEST_LIST, MISSION_REQUEST_LIST), whose
//! answers are many times their size, is limited per sender (address) after admission, where
//! the sender is known: the runner's `limiter`.
//!
//! Other refusals are silent on the wire (no COMMAND_ACK: an answer to every spoofed packet
//! would be an amplifier) and logged at most once a second. The key is never logged, printed by `Debug`
//! or sent anywhere.

mod key;
mod plant;
mod replay;
mod setup;

pub use key::{default_key_file, KeyError, KeyFormatError, SigningKey, KEY_LEN};
pub use plant::{plant_security, PLANT_LINK_ID};
pub use replay::replay_file;
pub use setup::{ArmedState, Notice};

use replay::Replay;

use super::Inbound;
use mavlink::consts::{self, v2};
use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkV2MessageRaw, Message as _};
use std::borrow::Cow;
use std::collections::BTreeSet;
use std::fmt;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// At most one refusal line in the log per this period (the counters count them all).
const LOG_EVERY: Duration = Duration::from_secs(1);

/// The ground-station system ids a link lets change state (`None`: any), as published by
/// whoever decides them (the vehicle, from SYSID_MYGCS and SYSID_ENFORCE or `--allow-gcs`).
/// A receiver whose sender is gone keeps the last value.
pub type AllowList = watch::Receiver<Option<BTreeSet<u8>>>;

/// An allow-list that never changes.
pub fn fixed_allow_list(ids: Option<BTreeSet<u8>>) -> AllowList {
    watch::channel(ids).1
}

/// How the security layer of one link is set up.
#[derive(Debug, Clone)]
pub struct SecurityConfig {
    /// Signing key in force from the start (None: signing off until SETUP_SIGNING).
    pub key: Option<SigningKey>,
    /// Ground-station system ids allowed to change state, read at every message.
    pub allowed_gcs: AllowList,
    /// Whether SETUP_SIGNING is obeyed at all on this link (a link trusted for it).
    pub accept_setup_signing: bool,
    /// Whether the vehicle is armed, as the vehicle publishes it: SETUP_SIGNING is refused
    /// while it is.
    pub armed: ArmedState,
    /// Our system id: SETUP_SIGNING must be addressed to it.
    pub system_id: u8,
    /// The link id written into our signatures.
    pub link_id: u8,
    /// Where a key from SETUP_SIGNING is kept (see [`SigningKey::save`]); an all-zero key
    /// removes the file. `None`: the key lives in memory only.
    pub key_file: Option<PathBuf>,
    /// Where the replay state (streams, our clock) is kept ([`replay_file`] of the key file);
    /// `None`: in memory only.
    pub replay_file: Option<PathBuf>,
}

impl Default for SecurityConfig {
    /// Signing off, no allow-list, SETUP_SIGNING refused (no link is trusted for it unless
    /// said), disarmed, system 1, link 0, no key or replay file.
    fn default() -> Self {
        Self {
            key: None,
            allowed_gcs: fixed_allow_list(None),
            accept_setup_signing: false,
            armed: watch::channel(false).1,
            system_id: 1,
            link_id: 0,
            key_file: None,
            replay_file: None,
        }
    }
}

/// Whether a message may change the vehicle's state (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Class {
    /// Only makes the vehicle answer: passes unsigned and from anyone.
    ReadOnly,
    /// May change state: needs a signature when signing is on, and an allowed sender.
    Changing,
}

/// The class of a message: an explicit read-only list, everything else state-changing.
pub fn classify(message: &MavMessage) -> Class {
    match message {
        MavMessage::PARAM_REQUEST_READ(_)
        | MavMessage::PARAM_REQUEST_LIST(_)
        | MavMessage::MISSION_REQUEST_LIST(_)
        | MavMessage::MISSION_REQUEST_INT(_)
        | MavMessage::RADIO_STATUS(_) => Class::ReadOnly,
        #[allow(deprecated)]
        MavMessage::MISSION_REQUEST(_) => Class::ReadOnly,
        MavMessage::TIMESYNC(t) if t.tc1 == 0 => Class::ReadOnly,
        _ => Class::Changing,
    }
}

/// Why an inbound message was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// A state-changing message without a signature while signing is on.
    #[error("unsigned")]
    Unsigned,
    /// A signature that does not match the key.
    #[error("bad signature")]
    BadSignature,
    /// A valid signature with an old timestamp.
    #[error("replayed (old timestamp)")]
    Replay,
    /// A state-changing message from a system id outside the allow-list.
    #[error("system id not in the allow-list")]
    NotAllowed,
    /// A SETUP_SIGNING that was not obeyed (not for us, not on this link, armed, zero key
    /// while off).
    #[error("SETUP_SIGNING not obeyed")]
    SetupSigning,
}

/// What the security layer decided about an inbound message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Deliver it to the vehicle.
    Admit,
    /// Handled here (an obeyed SETUP_SIGNING); not delivered.
    Consumed,
    /// Dropped and counted.
    Refused(Refusal),
}

/// The security layer's counters (a snapshot).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SecurityCounters {
    /// Messages delivered to the vehicle.
    pub admitted: u64,
    /// Messages the vehicle never sees that the layer handled itself (obeyed SETUP_SIGNING).
    pub consumed: u64,
    /// Of those, messages with a verified signature.
    pub admitted_signed: u64,
    /// State-changing messages refused for lack of a signature.
    pub unsigned_refused: u64,
    /// Frames refused for a signature that does not match the key.
    pub bad_signature: u64,
    /// Validly signed frames refused for an old timestamp.
    pub replayed: u64,
    /// State-changing messages refused because the sender is not in the allow-list.
    pub not_allowed: u64,
    /// SETUP_SIGNING messages obeyed.
    pub setup_signing_accepted: u64,
    /// SETUP_SIGNING messages not obeyed (other than for a missing or bad signature).
    pub setup_signing_refused: u64,
    /// Frames signed on the way out.
    pub signed_sent: u64,
    /// Outgoing bytes dropped because they could not be signed while signing is on.
    pub unsignable_dropped: u64,
}

impl SecurityCounters {
    /// All refusals together.
    pub fn refused(&self) -> u64 {
        self.unsigned_refused
            + self.bad_signature
            + self.replayed
            + self.not_allowed
            + self.setup_signing_refused
    }
}

struct State {
    key: Option<SigningKey>,
    /// Our signing clock and the streams seen.
    replay: Replay,
    counters: SecurityCounters,
    last_log: Option<Instant>,
    suppressed: u64,
    /// Key changes and refusals for the ground stations, oldest first.
    notices: Vec<Notice>,
    last_notice: Option<Instant>,
}

/// The security layer of one link, shared by its sending and receiving halves.
pub struct Security {
    allowed_gcs: AllowList,
    accept_setup_signing: bool,
    armed: ArmedState,
    system_id: u8,
    link_id: u8,
    key_file: Option<PathBuf>,
    replay_file: Option<PathBuf>,
    /// Key, replay state, limits and counters: shared with the layers of the vehicle's other
    /// ground-station links ([`Security::for_another_link`]).
    state: Arc<Mutex<State>>,
}

impl fmt::Debug for Security {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Security")
            .field("signing", &self.is_signing())
            .field("allowed_gcs", &*self.allowed_gcs.borrow())
            .finish_non_exhaustive()
    }
}

impl Security {
    /// A security layer set up by `config`.
    pub fn new(config: SecurityConfig) -> Self {
        Self {
            allowed_gcs: config.allowed_gcs,
            accept_setup_signing: config.accept_setup_signing,
            armed: config.armed,
            system_id: config.system_id,
            link_id: config.link_id,
            key_file: config.key_file,
            replay_file: config.replay_file,
            state: Arc::new(Mutex::new(State {
                key: config.key.filter(|k| !k.is_zero()),
                replay: Replay::new(),
                counters: SecurityCounters::default(),
                last_log: None,
                suppressed: 0,
                notices: Vec::new(),
                last_notice: None,
            })),
        }
    }

    /// The layer of another ground-station link of the same vehicle: the same key, replay
    /// state, counters, allow-list and armed state (one key per vehicle, as
    /// ArduPilot has), but its own trust for SETUP_SIGNING (by the link's kind) and its own
    /// link id in our signatures.
    pub fn for_another_link(&self, accept_setup_signing: bool, link_id: u8) -> Self {
        Self {
            allowed_gcs: self.allowed_gcs.clone(),
            accept_setup_signing,
            armed: self.armed.clone(),
            system_id: self.system_id,
            link_id,
            key_file: self.key_file.clone(),
            replay_file: self.replay_file.clone(),
            state: self.state.clone(),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // No code holding this lock can panic (no indexing, no unwrap); recover anyway.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Whether signing is on.
    pub fn is_signing(&self) -> bool {
        self.lock().key.is_some()
    }

    /// A snapshot of the counters.
    pub fn counters(&self) -> SecurityCounters {
        self.lock().counters
    }

    /// Whether `system_id` may change state (always, without an allow-list).
    pub fn is_allowed(&self, system_id: u32) -> bool {
        match &*self.allowed_gcs.borrow() {
            None => true,
            Some(set) => u8::try_from(system_id).is_ok_and(|s| set.contains(&s)),
        }
    }

    /// Decides about one inbound message (and obeys SETUP_SIGNING, writing the key file if
    /// there is one: a small synchronous write, as rare as SETUP_SIGNING).
    ///
    /// The key file is written before the lock is let go: the key change's notice (taken by
    /// whichever link's task sends notices next) is never out before the file is, and two
    /// SETUP_SIGNINGs on two links leave the file holding the key that is in force.
    pub fn admit(&self, inbound: &Inbound) -> Verdict {
        let st = &mut *self.lock();
        let verdict = self.record(st, inbound);
        // Only an obeyed SETUP_SIGNING is consumed: the key (or None) it left in force.
        if let (Verdict::Consumed, Some(path)) = (verdict, &self.key_file) {
            setup::persist(path, st.key.as_ref());
        }
        verdict
    }

    /// Restores the replay state from its file, if there is one (a missing file is a fresh
    /// start). A file that cannot be read or parsed is an error: starting without it would
    /// accept replays.
    pub fn restore_replay_state(&self) -> Result<(), String> {
        let Some(path) = &self.replay_file else {
            return Ok(());
        };
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(format!("{}: {e}", path.display())),
        };
        self.lock()
            .replay
            .restore(&text)
            .map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Writes the replay state into its file if it changed since the last write (a small
    /// synchronous write: call it off the control path, periodically and at shutdown).
    pub fn save_replay_state(&self) -> std::io::Result<()> {
        let Some(path) = &self.replay_file else {
            return Ok(());
        };
        let Some(text) = self.lock().replay.take_snapshot() else {
            return Ok(());
        };
        replay::write(path, &text)
    }

    /// Takes the notices for the ground stations (key changes, SETUP_SIGNING refusals).
    pub fn take_notices(&self) -> Vec<Notice> {
        std::mem::take(&mut self.lock().notices)
    }

    /// Judges `inbound` and counts (and rate-limits the logging of) the verdict.
    fn record(&self, st: &mut State, inbound: &Inbound) -> Verdict {
        let verdict = self.judge(st, inbound);
        match verdict {
            Verdict::Admit => st.counters.admitted += 1,
            Verdict::Consumed => st.counters.consumed += 1,
            Verdict::Refused(r) => {
                match r {
                    Refusal::Unsigned => st.counters.unsigned_refused += 1,
                    Refusal::BadSignature => st.counters.bad_signature += 1,
                    Refusal::Replay => st.counters.replayed += 1,
                    Refusal::NotAllowed => st.counters.not_allowed += 1,
                    Refusal::SetupSigning => st.counters.setup_signing_refused += 1,
                }
                let now = Instant::now();
                if st
                    .last_log
                    .is_none_or(|t| now.duration_since(t) >= LOG_EVERY)
                {
                    let suppressed = std::mem::take(&mut st.suppressed);
                    st.last_log = Some(now);
                    tracing::warn!(
                        sysid = inbound.header.system_id,
                        compid = inbound.header.component_id,
                        message = inbound.message.message_name(),
                        reason = %r,
                        suppressed,
                        "message refused"
                    );
                } else {
                    st.suppressed += 1;
                }
            }
        }
        verdict
    }

    fn judge(&self, st: &mut State, inbound: &Inbound) -> Verdict {
        let class = classify(&inbound.message);
        if let Some(key) = st.key.clone() {
            match v2_raw(&inbound.frame) {
                Some(raw) if raw.incompatibility_flags() & v2::IFLAG_SIGNED != 0 => {
                    if let Err(r) = verify(st, &key, &raw) {
                        return Verdict::Refused(r);
                    }
                    st.counters.admitted_signed += 1;
                }
                // Nothing unsigned is obeyed or answered; RADIO_STATUS is neither.
                _ if !matches!(inbound.message, MavMessage::RADIO_STATUS(_)) => {
                    return Verdict::Refused(Refusal::Unsigned)
                }
                _ => {}
            }
        }
        if class == Class::Changing && !self.is_allowed(inbound.header.system_id) {
            return Verdict::Refused(Refusal::NotAllowed);
        }
        if let MavMessage::SETUP_SIGNING(s) = &inbound.message {
            return self.setup_signing(st, inbound, s);
        }
        Verdict::Admit
    }

    /// The bytes to send for `bytes`: each of its frames signed when signing is on (`None`:
    /// drop them, they are not MAVLink 2 frames back to back), unchanged when signing is off.
    pub fn outgoing<'a>(&self, bytes: &'a [u8]) -> Option<Cow<'a, [u8]>> {
        let mut st = self.lock();
        let Some(key) = st.key.clone() else {
            return Some(Cow::Borrowed(bytes));
        };
        let mut signed = Vec::with_capacity(bytes.len() + v2::SIGNATURE_SIZE);
        let mut rest = bytes;
        while !rest.is_empty() || signed.is_empty() {
            let frame = v2_frame_len(rest).and_then(|n| rest.get(..n));
            match frame.and_then(|f| sign_frame(&mut st, &key, self.link_id, f)) {
                Some(s) => {
                    st.counters.signed_sent += 1;
                    rest = &rest[frame.map_or(0, <[u8]>::len)..];
                    signed.extend(s);
                }
                None => {
                    st.counters.unsignable_dropped += 1;
                    return None;
                }
            }
        }
        Some(Cow::Owned(signed))
    }
}

/// The length of the MAVLink 2 frame at the start of `bytes`, from its header (not checked).
fn v2_frame_len(bytes: &[u8]) -> Option<usize> {
    if bytes.first() != Some(&mavlink::MAV_STX_V2) {
        return None;
    }
    let (payload, incompat) = (usize::from(*bytes.get(1)?), *bytes.get(2)?);
    let mut len = 1 + 9 + payload + consts::CHECKSUM_SIZE;
    if incompat & v2::IFLAG_SYSID32 != 0 {
        len += 3;
    }
    if incompat & v2::IFLAG_SIGNED != 0 {
        len += v2::SIGNATURE_SIZE;
    }
    Some(len)
}

/// The frame as a raw MAVLink 2 message, if it is one.
fn v2_raw(frame: &[u8]) -> Option<MAVLinkV2MessageRaw> {
    if frame.first() != Some(&mavlink::MAV_STX_V2) || frame.len() > consts::MAX_FRAME_SIZE {
        return None;
    }
    let mut buf = [0u8; consts::MAX_FRAME_SIZE];
    buf[..frame.len()].copy_from_slice(frame);
    Some(MAVLinkV2MessageRaw::from_bytes_unparsed(buf))
}

/// Checks a signed frame's signature, then its timestamp against its stream.
fn verify(st: &mut State, key: &SigningKey, raw: &MAVLinkV2MessageRaw) -> Result<(), Refusal> {
    let mut sig = [0u8; v2::SIGNATURE_VALUE_SIZE];
    raw.calculate_signature(key.expose(), &mut sig);
    if !constant_time_eq(&sig, raw.signature_value()) {
        return Err(Refusal::BadSignature);
    }
    let stream = (raw.signature_link_id(), raw.system_id(), raw.component_id());
    if !st.replay.accept(stream, raw.signature_timestamp()) {
        return Err(Refusal::Replay);
    }
    Ok(())
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Signs one unsigned MAVLink 2 frame (sets the signed flag, recomputes the CRC, appends link
/// id, timestamp and signature). An already signed frame is re-signed with our key and clock.
/// `None` when `frame` is not exactly one MAVLink 2 frame.
fn sign_frame(st: &mut State, key: &SigningKey, link_id: u8, frame: &[u8]) -> Option<Vec<u8>> {
    const HEADER: usize = 9; // len, incompat, compat, seq, sysid, compid, msgid[3]
    let (&stx, rest) = frame.split_first()?;
    if stx != mavlink::MAV_STX_V2 || rest.len() < HEADER + consts::CHECKSUM_SIZE {
        return None;
    }
    let incompat = rest[1];
    if incompat & !v2::SUPPORTED_IFLAGS != 0 {
        return None;
    }
    let header = if incompat & v2::IFLAG_SYSID32 != 0 {
        HEADER + 3
    } else {
        HEADER
    };
    let payload = usize::from(rest[0]);
    let signature = if incompat & v2::IFLAG_SIGNED != 0 {
        v2::SIGNATURE_SIZE
    } else {
        0
    };
    if frame.len() != 1 + header + payload + consts::CHECKSUM_SIZE + signature {
        return None;
    }
    let mut buf = [0u8; consts::MAX_FRAME_SIZE];
    let body = 1 + header + payload;
    buf[..body].copy_from_slice(&frame[..body]);
    buf[2] = incompat | v2::IFLAG_SIGNED;
    let msgid_at = header - 3 + 1;
    let msgid = u32::from_le_bytes([buf[msgid_at], buf[msgid_at + 1], buf[msgid_at + 2], 0]);
    let crc = mavlink::calculate_crc(&buf[1..body], MavMessage::extra_crc(msgid));
    buf[body..body + 2].copy_from_slice(&crc.to_le_bytes());
    let ts = st.replay.next_outgoing();
    let mut raw = MAVLinkV2MessageRaw::from_bytes_unparsed(buf);
    *raw.signature_link_id_mut() = link_id;
    raw.signature_timestamp_bytes_mut()
        .copy_from_slice(&ts.to_le_bytes()[..v2::SIGNATURE_TIMESTAMP_SIZE]);
    let mut sig = [0u8; v2::SIGNATURE_VALUE_SIZE];
    raw.calculate_signature(key.expose(), &mut sig);
    raw.signature_value_mut().copy_from_slice(&sig);
    Some(raw.raw_bytes().to_vec())
}

#[cfg(test)]
mod tests;
