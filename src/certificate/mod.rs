//! The domain-of-attraction certificate (pure): LMIs assembled per axis, solved with clarabel.

mod params;

pub use params::{CertificateParams, Formulation};
