//! The optional `[endpoints]` section: the ground-station links a run serves when the command
//! line names none (`--gcs`), in rust-mavlink's address grammar, as a BlueOS or mavlink-router
//! endpoint list is written.

use super::ParamsError;
use crate::link::LinkAddr;
use serde::{Deserialize, Serialize};

/// The ground-station links.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndpointParams {
    /// Link addresses: `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpin:HOST:PORT`,
    /// `tcpout:HOST:PORT`, `serial:PORT:BAUD`.
    pub gcs: Vec<String>,
}

impl EndpointParams {
    /// The links, parsed.
    pub fn links(&self) -> Result<Vec<LinkAddr>, ParamsError> {
        self.gcs
            .iter()
            .map(|a| {
                a.parse().map_err(|e: crate::link::LinkError| {
                    ParamsError::invalid("endpoints.gcs", e.to_string())
                })
            })
            .collect()
    }

    pub(crate) fn validate(&self) -> Result<(), ParamsError> {
        if self.gcs.is_empty() {
            return Err(ParamsError::invalid(
                "endpoints.gcs",
                "at least one link is needed (or leave the section out)",
            ));
        }
        self.links().map(|_| ())
    }
}
