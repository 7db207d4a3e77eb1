//! Typed parameter files (serde + TOML) and their validation.
//!
//! One file describes a vehicle and how it is flown: the Fossen model (`[vehicle]`), the thrusters
//! (`[[thrusters]]`), the PD law (`[control]`), the delay bounds of Assumption 1 (`[delay]`), the
//! certificate settings, the SITL and its link model, failsafes, streams and the ground-station
//! allow-list (`[security]`). Every section denies unknown fields, and [`Params::validate`]
//! names the field that is wrong.

mod control;
mod link;
pub mod registry;
mod sections;
mod vehicle;

pub use control::{ControlParams, DelayBounds, AXIS_NAMES};
pub use sections::{FailsafeAction, FailsafeParams, SecurityParams, SitlParams, StreamParams};
pub use vehicle::{ThrusterParams, VehicleParams};

use serde::{Deserialize, Serialize};
use std::path::Path;

pub use crate::certificate::CertificateParams;
pub use link::{
    parse_delay_spec, parse_directed, parse_directed_delay, parse_directed_probability,
    parse_probability, DelaySpec, Directed, LinkDirectionName, LinkDirectionParams,
    LinkModelParams, LinkOverride, DELAY_SPEC_GRAMMAR, SOUND_SPEED,
};

/// Everything a parameter file holds.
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
    #[serde(default)]
    pub certificate: CertificateParams,
    /// The simulated plant: rates, initial state, command timeout.
    #[serde(default)]
    pub sitl: SitlParams,
    /// The simulated link between vehicle and bridge (delay, loss, duplication, reordering).
    #[serde(default)]
    pub link: LinkModelParams,
    /// Failsafe actions and timeouts.
    #[serde(default)]
    pub failsafe: FailsafeParams,
    /// Telemetry stream rates towards the ground station.
    #[serde(default)]
    pub streams: StreamParams,
    /// Which ground stations may change state (SYSID_MYGCS, SYSID_ENFORCE).
    #[serde(default)]
    pub security: SecurityParams,
}

/// A parameter file that could not be read, parsed or validated.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML is malformed or does not match the schema.
    #[error("cannot parse {path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("invalid parameter `{field}`: {reason}")]
    Invalid {
        /// Dotted path of the field, e.g. `control.kp[2]`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
}

impl ParamsError {
    /// Shorthand for [`ParamsError::Invalid`].
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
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
        let model = crate::model::VehicleModel::new(self)?;
        model.check_saturation_box(&self.control.saturation_box(&model))?;
        Ok(())
    }
}

/// Checks that `x` is finite, naming `field` if not.
pub(crate) fn finite(field: &str, x: f64) -> Result<f64, ParamsError> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(ParamsError::invalid(
            field,
            format!("must be finite, got {x}"),
        ))
    }
}

/// Checks that `x` is finite and strictly positive.
pub(crate) fn positive(field: &str, x: f64) -> Result<f64, ParamsError> {
    if finite(field, x)? > 0.0 {
        Ok(x)
    } else {
        Err(ParamsError::invalid(field, format!("must be > 0, got {x}")))
    }
}

/// Checks that `x` is finite and not negative.
pub(crate) fn non_negative(field: &str, x: f64) -> Result<f64, ParamsError> {
    if finite(field, x)? >= 0.0 {
        Ok(x)
    } else {
        Err(ParamsError::invalid(
            field,
            format!("must be >= 0, got {x}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo_file(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("params")
            .join(name)
    }

    #[test]
    fn every_file_in_params_loads_and_validates() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("params");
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
