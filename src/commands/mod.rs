//! Subcommands of the `rovbridge` binary that are more than a line of `main.rs`.

pub mod certify;
pub mod params;
pub mod plot;
pub mod signing;
