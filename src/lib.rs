//! rovbridge: a MAVLink vehicle endpoint for remotely operated underwater vehicles.
//!
//! The bridge runs the delayed saturated PD law of Yan et al. (tracking control of an ROV with
//! time delay and actuator saturation) against a vehicle reached over a slow link, measures the
//! round-trip delay from the stamps the loop carries, decides every position target with a
//! domain-of-attraction certificate, and speaks ArduSub-flavoured MAVLink to ground stations.
//!
//! The solver-free core (the model, the parameter files, the pure control law, the plant-link
//! contract and the links) is the `rovbridge-core` crate, re-exported here under the same names,
//! so that the simulator and the fuzzers build without clarabel. This crate adds the
//! certificate ([`certificate`]), the vehicle endpoint ([`vehicle`]: a synchronous state machine
//! fed with messages and clock ticks, tested and fuzzed without sockets), its MAVLink parameter
//! table ([`registry`]), the ArduSub plant adapter ([`ardusub`], behind [`plant_protocol`]),
//! and the I/O around them ([`runner`], [`sim`], [`commands`]).

pub use rovbridge_core::{
    axis, contract, control, files, level, link, model, params, process, trajectory,
};

pub mod ardusub;
pub mod certificate;
pub mod clock;
pub mod commands;
pub mod demo;
pub mod lockstep;
pub mod mission_run;
pub mod plant_protocol;
pub mod registry;
pub mod runner;
pub mod sim;
pub mod vehicle;
