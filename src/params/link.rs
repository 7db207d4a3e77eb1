//! The `[link]` section: the SITL's model of the delayed, lossy link between vehicle and bridge.

use super::ParamsError;
use serde::{Deserialize, Serialize};

/// How the simulated link delays and damages traffic, per direction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkModelParams {
    /// One-way delay of each direction (ms), constant.
    pub delay_ms: f64,
}

impl Default for LinkModelParams {
    fn default() -> Self {
        Self { delay_ms: 0.0 }
    }
}

impl LinkModelParams {
    pub(crate) fn validate(&self) -> Result<(), ParamsError> {
        super::non_negative("link.delay_ms", self.delay_ms)?;
        Ok(())
    }
}
