//! SETUP_SIGNING: who may set, change or clear the signing key, and how each change is told.
//!
//! A SETUP_SIGNING is obeyed only when every rule holds, checked in this order (the first that
//! fails is the reason given):
//! 1. it is addressed to our system id (otherwise it is not for us: silently ignored);
//! 2. this link is trusted for it ([`SecurityConfig::accept_setup_signing`]): the key is a
//!    secret, and one sent over a network in the clear may be read by anyone on it, so the
//!    bridge trusts a serial link (as ArduPilot trusts USB) and a network link only when told;
//! 3. the vehicle is disarmed ([`ArmedState`]): ArduPilot refuses to set up signing while armed,
//!    and a key changed in flight locks the flying station out;
//! 4. (before this module) the sender is an allowed ground station and, with signing on, the
//!    message is validly signed: see the parent module;
//! 5. an all-zero key ("signing off") needs signing to be on.
//!
//! Each obeyed change and, at most once a second, each refusal of rules 2 and 3 becomes a
//! [`Notice`] for every ground station, naming the key by its fingerprint only.
//!
//! [`SecurityConfig::accept_setup_signing`]: super::SecurityConfig::accept_setup_signing

use super::{Inbound, Refusal, Security, SigningKey, State, Verdict};
use mavlink::dialects::common::{MavSeverity, SETUP_SIGNING_DATA};
use std::path::Path;
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// Whether the vehicle is armed, as published by the vehicle (a receiver whose sender is gone
/// keeps the last value).
pub type ArmedState = watch::Receiver<bool>;

/// At most one refusal notice per this period (a notice per spoofed packet would amplify).
const NOTICE_EVERY: Duration = Duration::from_secs(1);

/// At most this many notices wait to be taken.
const MAX_NOTICES: usize = 16;

/// Something the ground stations are told about the link's security (as a STATUSTEXT).
#[derive(Debug, Clone, PartialEq)]
pub struct Notice {
    /// How serious it is.
    pub severity: MavSeverity,
    /// What happened (never the key itself).
    pub text: String,
}

impl Security {
    /// Obeys or refuses a SETUP_SIGNING that passed the signature and allow-list checks.
    pub(super) fn setup_signing(
        &self,
        st: &mut State,
        inbound: &Inbound,
        s: &SETUP_SIGNING_DATA,
    ) -> Verdict {
        let sysid = inbound.header.system_id;
        if s.target_system != self.system_id {
            return Verdict::Refused(Refusal::SetupSigning);
        }
        let refusal = if !self.accept_setup_signing {
            Some("refused on this link")
        } else if *self.armed.borrow() {
            Some("refused while armed")
        } else {
            None
        };
        if let Some(why) = refusal {
            refusal_notice(st, &format!("SETUP_SIGNING from {sysid}: {why}"));
            tracing::warn!(sysid, reason = why, "SETUP_SIGNING refused");
            return Verdict::Refused(Refusal::SetupSigning);
        }
        let key = SigningKey::from_bytes(s.secret_key);
        let text = if key.is_zero() {
            if st.key.take().is_none() {
                return Verdict::Refused(Refusal::SetupSigning);
            }
            format!("Signing off (SETUP_SIGNING from {sysid})")
        } else {
            let fingerprint = key.fingerprint();
            let was_on = st.key.replace(key).is_some();
            format!(
                "Signing {} {fingerprint} (SETUP_SIGNING from {sysid})",
                if was_on { "key changed to" } else { "on, key" }
            )
        };
        tracing::warn!(sysid, "{text}");
        push(
            st,
            Notice {
                severity: MavSeverity::MAV_SEVERITY_WARNING,
                text,
            },
        );
        st.replay.new_key(s.initial_timestamp);
        st.counters.setup_signing_accepted += 1;
        Verdict::Consumed
    }
}

/// A refusal notice, unless one was given less than [`NOTICE_EVERY`] ago.
fn refusal_notice(st: &mut State, text: &str) {
    let now = Instant::now();
    if st
        .last_notice
        .is_some_and(|t| now.duration_since(t) < NOTICE_EVERY)
    {
        return;
    }
    st.last_notice = Some(now);
    push(
        st,
        Notice {
            severity: MavSeverity::MAV_SEVERITY_WARNING,
            text: text.to_string(),
        },
    );
}

fn push(st: &mut State, notice: Notice) {
    if st.notices.len() >= MAX_NOTICES {
        st.notices.remove(0);
    }
    st.notices.push(notice);
}

/// Writes the key SETUP_SIGNING left in force into `path`, or removes the file when it turned
/// signing off. A failure is logged: the change still holds until the bridge restarts.
pub(super) fn persist(path: &Path, key: Option<&SigningKey>) {
    let file = path.display();
    let result = match key {
        Some(key) => key.save(path),
        None => match std::fs::remove_file(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            other => other,
        },
    };
    match (result, key.is_some()) {
        (Ok(()), true) => tracing::info!(file = %file, "signing key saved"),
        (Ok(()), false) => tracing::info!(file = %file, "signing key file removed"),
        (Err(e), _) => tracing::error!(
            file = %file,
            cause = %e,
            "signing key file not updated: the change holds only until a restart"
        ),
    }
}
