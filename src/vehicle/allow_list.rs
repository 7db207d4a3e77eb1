//! The ground-station allow-list in force (SYSID_MYGCS / SYSID_ENFORCE, or `--allow-gcs`): the
//! vehicle decides it and says when it changes; publishing it (and the armed state) to the
//! links' security layers is the runner's [`Effect`].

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
    /// The vehicle is now armed (true) or disarmed, for [`SecurityConfig::armed`] (SETUP_SIGNING
    /// is refused while armed).
    ///
    /// [`SecurityConfig::armed`]: crate::link::SecurityConfig::armed
    Armed(bool),
}

/// The allow-list in force and the fixed one that overrides the parameters.
#[derive(Debug)]
pub(super) struct GcsAllowList {
    /// The ground stations allowed to change state (None: any).
    in_force: Option<BTreeSet<u8>>,
    /// `--allow-gcs`: in force instead of SYSID_MYGCS / SYSID_ENFORCE while set.
    fixed: Option<BTreeSet<u8>>,
}

impl GcsAllowList {
    /// The list of the parameters in force, no fixed one.
    pub(super) fn new(from_params: Option<BTreeSet<u8>>) -> Self {
        Self {
            in_force: from_params,
            fixed: None,
        }
    }

    /// The ground stations allowed to change state (None: any).
    pub(super) fn in_force(&self) -> Option<&BTreeSet<u8>> {
        self.in_force.as_ref()
    }

    /// Whether a fixed list (`--allow-gcs`) is in force instead of the parameters.
    pub(super) fn is_fixed(&self) -> bool {
        self.fixed.is_some()
    }
}

impl Vehicle {
    /// The ground-station allow-list in force (None: any system may command). It follows
    /// SYSID_MYGCS and SYSID_ENFORCE (or the override); each change is an [`Effect::AllowList`].
    pub fn allowed_gcs(&self) -> Option<&BTreeSet<u8>> {
        self.allow_list.in_force()
    }

    /// Takes the effects for the runner (allow-lists and the armed state to publish), oldest
    /// first.
    pub fn take_effects(&mut self) -> Vec<Effect> {
        std::mem::take(&mut self.effects)
    }

    /// Puts a fixed allow-list (`--allow-gcs`) in force instead of SYSID_MYGCS and
    /// SYSID_ENFORCE, which can still be set and saved but take effect only without it.
    /// `None` goes back to the parameters.
    pub fn override_allowed_gcs(&mut self, ids: Option<BTreeSet<u8>>) {
        self.allow_list.fixed = ids;
        self.publish_allowed_gcs();
    }

    /// Puts the allow-list of the override or the parameters in force; when it changed, asks
    /// the runner to publish it and says so.
    pub(super) fn publish_allowed_gcs(&mut self) {
        let now = self
            .allow_list
            .fixed
            .clone()
            .or_else(|| self.params.security.allowed_gcs());
        if now == self.allow_list.in_force {
            return;
        }
        self.allow_list.in_force = now.clone();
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
