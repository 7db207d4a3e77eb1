//! rovbridge: a MAVLink vehicle endpoint for remotely operated underwater vehicles.
//!
//! The bridge runs the delayed saturated PD law of Yan et al. (tracking control of an ROV with
//! time delay and actuator saturation) against a vehicle reached over a slow link, measures the
//! round-trip delay from the stamps the loop carries, decides every position target with a
//! domain-of-attraction certificate, and speaks ArduSub-flavoured MAVLink to ground stations.
//!
//! Pure logic ([`model`], [`control`], [`certificate`], [`params`]) is kept apart from I/O
//! ([`link`], [`runner`], [`sim`]); the vehicle endpoint ([`vehicle`]) is a synchronous state
//! machine fed with messages and clock ticks, so that it can be tested and fuzzed without sockets.

pub mod certificate;
pub mod commands;
pub mod contract;
pub mod control;
pub mod demo;
pub mod link;
pub mod model;
pub mod params;
pub mod process;
pub mod runner;
pub mod sim;
pub mod vehicle;
