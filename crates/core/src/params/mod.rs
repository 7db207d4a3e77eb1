//! Typed parameter files (serde + TOML) and their validation.
//!
//! One file describes a vehicle and how it is flown: the Fossen model (`[vehicle]`), the thrusters
//! (`[[thrusters]]`), the PD law (`[control]`), the delay bounds of Assumption 1 (`[delay]`), the
//! certificate settings, the SITL and its link model, failsafes, streams and the ground-station
//! allow-list (`[security]`), pilot input (`[pilot]`) and joystick buttons (`[buttons]`), the optional default origin (`[origin]`) and ground-station links (`[endpoints]`). Every section denies unknown fields, and [`Params::validate`]
//! names the field that is wrong.

mod buttons;
mod certificate;
mod control;
mod delay_spec;
mod endpoints;
mod error;
mod link;
mod origin;
mod pilot;
mod sections;
mod vehicle;

pub use crate::axis::AXIS_NAMES;
pub use buttons::{ButtonFunction, ButtonParams, BUTTON_COUNT};
pub use certificate::{CertificateParams, CoupledMode, Formulation, PlantOverride};
pub use control::{AttitudeParams, ControlParams, DelayBounds};
pub use endpoints::EndpointParams;
pub use error::ParamsError;
pub(crate) use error::{finite, in_range, non_negative, positive};
pub use origin::{OriginParams, PositionFix};
pub use pilot::{PilotInputAction, PilotParams};
pub use sections::{FailsafeAction, FailsafeParams, SecurityParams, SitlParams, StreamParams};
pub use vehicle::{ThrusterParams, VehicleParams};

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::model::VehicleModel;
pub use delay_spec::{parse_delay_spec, DelaySpec, DELAY_SPEC_GRAMMAR, SOUND_SPEED};
pub use link::{
    parse_directed, parse_directed_delay, parse_directed_probability, parse_probability, Directed,
    LinkDirectionName, LinkDirectionParams, LinkModelParams, LinkOverride,
};

/// Everything a parameter file holds. Every section must be there: a file cut short is an
/// error naming the first section missing, not a run on defaults (a lost `[security]` would
/// turn the allow-list off).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// Rigid body, added mass, damping and hydrostatics (Fossen's notation and signs).
    pub vehicle: VehicleParams,
    /// Thruster geometry and limits, in the body frame (FRD).
    pub thrusters: Vec<ThrusterParams>,
    /// Gains and saturation of the delayed PD law.
    pub control: ControlParams,
    /// Bounds on the round-trip delay and its rate (the paper's Assumption 1).
    pub delay: DelayBounds,
    /// Which certificate decides targets, and how plant bounds are widened for it.
    pub certificate: CertificateParams,
    /// The simulated plant: rates, initial state, command timeout.
    pub sitl: SitlParams,
    /// The simulated link between vehicle and bridge (delay, loss, duplication, reordering).
    pub link: LinkModelParams,
    /// Failsafe actions and timeouts.
    pub failsafe: FailsafeParams,
    /// Telemetry stream rates towards the ground station.
    pub streams: StreamParams,
    /// Which ground stations may change state (SYSID_MYGCS, SYSID_ENFORCE).
    pub security: SecurityParams,
    /// Pilot input (MANUAL_CONTROL): ArduSub's joystick gains, pilot speeds and the
    /// pilot-input failsafe. Optional: a file without it gets ArduSub's defaults, which are
    /// what an ArduSub vehicle does out of the box.
    #[serde(default)]
    pub pilot: PilotParams,
    /// Joystick buttons (MANUAL_CONTROL `buttons`): ArduSub's BTNn_FUNCTION / BTNn_SFUNCTION.
    /// Optional: a file without it gets ArduSub's default button map.
    #[serde(default)]
    pub buttons: ButtonParams,
    /// The default origin of the global frame (optional, unlike every other section: a real
    /// vehicle's navigation may provide it, and without one there is simply no global
    /// position, which is never unsafe).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<OriginParams>,
    /// The ground-station links when the command line names none (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub endpoints: Option<EndpointParams>,
}

impl Params {
    /// Reads, parses and validates a parameter file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ParamsError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ParamsError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            ParamsError::Parse { message, .. } => ParamsError::Parse {
                path: path.display().to_string(),
                message,
            },
            other => other,
        })
    }

    /// Parses and validates parameters from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, ParamsError> {
        let params: Params = toml::from_str(text).map_err(|e| ParamsError::Parse {
            path: "<string>".into(),
            message: e.to_string(),
        })?;
        params.validate()?;
        Ok(params)
    }

    /// Checks every section, then the cross-section constraints (the saturation box must be
    /// attainable by the thrusters at every heading, with the gravity compensation headroom).
    pub fn validate(&self) -> Result<(), ParamsError> {
        self.vehicle.validate()?;
        if self.thrusters.is_empty() {
            return Err(ParamsError::invalid(
                "thrusters",
                "at least one thruster is needed",
            ));
        }
        for (i, t) in self.thrusters.iter().enumerate() {
            t.validate(i)?;
        }
        self.control.validate()?;
        self.delay.validate()?;
        self.certificate.validate()?;
        self.sitl.validate()?;
        self.link.validate()?;
        self.failsafe.validate()?;
        self.streams.validate()?;
        self.security.validate()?;
        self.pilot.validate()?;
        self.buttons.validate()?;
        if let Some(o) = &self.origin {
            o.validate()?;
        }
        if let Some(e) = &self.endpoints {
            e.validate()?;
        }
        let model = self.model()?;
        self.certificate
            .check_saturation(&self.control.saturation_box(&model))
    }

    /// The vehicle model of these parameters, with the saturation box checked against it (the
    /// box plus the gravity compensation must be attainable by the thrusters at every heading).
    pub fn model(&self) -> Result<VehicleModel, ParamsError> {
        let model = VehicleModel::new(&self.vehicle, &self.thrusters)?;
        model.check_saturation_box_with(
            &self.control.saturation_box(&model),
            &self.control.attitude.limit,
        )?;
        Ok(model)
    }
}

/// A file of the repository's `params/` folder, for tests.
#[cfg(test)]
pub(crate) fn repo_file(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../params")
        .join(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_file_in_params_loads_and_validates() {
        let dir = repo_file("");
        let mut n = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                Params::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                n += 1;
            }
        }
        assert!(n >= 1);
    }

    #[test]
    fn unknown_field_is_rejected_with_its_name() {
        let text = std::fs::read_to_string(repo_file("bluerov2.toml")).unwrap();
        let bad = text.replacen("[control]", "[control]\nkpp = 3.0", 1);
        let err = Params::from_toml_str(&bad).unwrap_err().to_string();
        assert!(err.contains("kpp"), "{err}");
    }

    #[test]
    fn negative_gain_is_rejected_naming_the_field() {
        let mut p = Params::load(repo_file("bluerov2.toml")).unwrap();
        p.control.kp[1] = -1.0;
        let err = p.validate().unwrap_err().to_string();
        assert!(err.contains("control.kp[1]"), "{err}");
    }

    #[test]
    fn unattainable_saturation_box_is_rejected() {
        let mut p = Params::load(repo_file("bluerov2.toml")).unwrap();
        p.control.saturation = Some([500.0, 40.0, 40.0, 3.0]);
        let err = p.validate().unwrap_err().to_string();
        assert!(err.contains("control.saturation"), "{err}");
    }
}
