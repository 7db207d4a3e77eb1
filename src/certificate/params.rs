//! The `[certificate]` section.

use crate::params::ParamsError;
use serde::{Deserialize, Serialize};

/// Which certificate decides targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// The sound Lur'e-Postnikov/descriptor certificate (global for a BlueROV2-sized axis).
    Global,
    /// The paper's Theorem 1, as reconstructed.
    Theorem1,
}

/// Certificate settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CertificateParams {
    /// Formulation that decides targets.
    pub formulation: Formulation,
    /// Relative widening of the plant's mass and damping bounds (0.1 = +-10 %).
    pub plant_margin: f64,
}

impl Default for CertificateParams {
    fn default() -> Self {
        Self {
            formulation: Formulation::Global,
            plant_margin: 0.1,
        }
    }
}

impl CertificateParams {
    pub(crate) fn validate(&self) -> Result<(), ParamsError> {
        let m = crate::params::non_negative("certificate.plant_margin", self.plant_margin)?;
        if m >= 1.0 {
            return Err(ParamsError::invalid(
                "certificate.plant_margin",
                format!("must be < 1, got {m}"),
            ));
        }
        Ok(())
    }
}
