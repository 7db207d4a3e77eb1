//! The ground-station allow-list in force (SYSID_MYGCS / SYSID_ENFORCE, or `--allow-gcs`): the
//! vehicle decides it and says when it changes; publishing it to the links' security layers is
//! the runner's [`Effect`].

use super::Vehicle;
use mavlink::dialects::common::MavSeverity;
use std::collections::BTreeSet;

/// A change the vehicle makes outside itself that needs no answer; the runner carries it out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Effect {
    /// The ground stations now allowed to change state (None: any), for
    /// [`SecurityConfig::allowed_gcs`].
    ///
    /// [`SecurityConfig::allowed_gcs`]: crate::link::SecurityConfig::allowed_gcs
    AllowList(Option<BTreeSet<u8>>),
}

impl Vehicle {
    /// The ground-station allow-list in force (None: any system may command). It follows
    /// SYSID_MYGCS and SYSID_ENFORCE (or the override); each change is an [`Effect::AllowList`].
    pub fn allowed_gcs(&self) -> Option<&BTreeSet<u8>> {
        self.allowed_gcs.as_ref()
    }

    /// Takes the effects for the runner (allow-lists to publish), oldest first.
    pub fn take_effects(&mut self) -> Vec<Effect> {
        std::mem::take(&mut self.effects)
    }

    /// Puts a fixed allow-list (`--allow-gcs`) in force instead of SYSID_MYGCS and
    /// SYSID_ENFORCE, which can still be set and saved but take effect only without it.
    /// `None` goes back to the parameters.
    pub fn override_allowed_gcs(&mut self, ids: Option<BTreeSet<u8>>) {
        self.allowed_gcs_override = ids;
        self.publish_allowed_gcs();
    }

    /// Puts the allow-list of the override or the parameters in force; when it changed, asks
    /// the runner to publish it and says so.
    pub(super) fn publish_allowed_gcs(&mut self) {
        let now = self
            .allowed_gcs_override
            .clone()
            .or_else(|| self.params.security.allowed_gcs());
        if now == self.allowed_gcs {
            return;
        }
        self.allowed_gcs = now.clone();
        if let Some(ids) = &now {
            self.failsafes.allow_only(ids);
        }
        let text = match &now {
            None => "GCS allow-list off: any system may command".to_string(),
            Some(ids) => format!("GCS allow-list: only systems {ids:?} may command"),
        };
        self.effects.push(Effect::AllowList(now));
        self.say(MavSeverity::MAV_SEVERITY_NOTICE, &text);
    }
}
