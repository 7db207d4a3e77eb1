//! Certificate cache: a JSON file keyed by a stable hash of everything the certificate depends
//! on (the per-axis plant bounds and gains, the delay bounds, the formulation and its settings).
//!
//! The key is FNV-1a (128 bit) over the canonical serde JSON of those inputs, so it is the same
//! on every machine and every run. The key only finds the file: a cached certificate is used
//! only if the certificate rebuilt from the params with the file's decision variables
//! (re-checked on the LMIs the params derive, `replay`) equals the file exactly; anything else
//! is a miss and a fresh solve. What is returned is the rebuilt certificate.

use super::coupled::CoupledPlant;
use super::{
    axis_plants, certify, AxisPlant, Certificate, CertificateError, CoupledMode, Formulation,
    CERTIFICATE_VERSION,
};
use crate::params::{DelayBounds, Params};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Serialize)]
struct KeyInputs<'a> {
    version: u32,
    formulation: Formulation,
    plants: &'a [AxisPlant],
    delay: &'a DelayBounds,
    virtual_slopes: &'a [f64],
    dissipation: f64,
    coupled: CoupledMode,
    coupled_plant: Option<CoupledPlant>,
}

/// FNV-1a, 128 bit.
fn fnv1a128(bytes: &[u8]) -> u128 {
    let mut h: u128 = 0x6c62272e07bb014262b821756295c58d;
    let prime: u128 = 0x0000000001000000000000000000013B;
    for &b in bytes {
        h ^= b as u128;
        h = h.wrapping_mul(prime);
    }
    h
}

/// The cache key of `params` certified with `formulation` (32 hex digits).
pub fn cache_key(params: &Params, formulation: Formulation) -> Result<String, CertificateError> {
    let plants = axis_plants(params)?;
    let inputs = KeyInputs {
        version: CERTIFICATE_VERSION,
        formulation,
        plants: &plants,
        delay: &params.delay,
        virtual_slopes: &params.certificate.virtual_slopes,
        dissipation: params.certificate.dissipation,
        coupled: params.certificate.coupled,
        coupled_plant: match params.certificate.coupled {
            CoupledMode::Require => CoupledPlant::from_params(params)?,
            CoupledMode::Off => None,
        },
    };
    let json = serde_json::to_vec(&inputs)?;
    Ok(format!("{:032x}", fnv1a128(&json)))
}

/// Whether `load_or_solve` used the cache.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CacheOutcome {
    /// Read from this file (key matched, re-verified).
    Hit(PathBuf),
    /// Solved and written to this file.
    Solved(PathBuf),
}

/// The cache file for a key in a directory.
pub fn cache_path(dir: &Path, formulation: Formulation, key: &str) -> PathBuf {
    dir.join(format!("certificate-{formulation}-{key}.json"))
}

/// Returns the cached certificate for `params` in `cache_dir` if its key matches and it
/// re-verifies; otherwise certifies and writes the result there (atomically).
pub fn load_or_solve(
    params: &Params,
    formulation: Formulation,
    cache_dir: &Path,
) -> Result<(Certificate, CacheOutcome), CertificateError> {
    let key = cache_key(params, formulation)?;
    let path = cache_path(cache_dir, formulation, &key);
    if let Some(cert) = cached(params, formulation, &path, &key)? {
        return Ok((cert, CacheOutcome::Hit(path)));
    }
    let cert = certify(params, formulation)?;
    let io = |source| CertificateError::CacheIo {
        path: path.display().to_string(),
        source,
    };
    std::fs::create_dir_all(cache_dir).map_err(|source| CertificateError::CacheIo {
        path: cache_dir.display().to_string(),
        source,
    })?;
    let tmp = path.with_extension(format!("json.tmp{}", std::process::id()));
    std::fs::write(&tmp, serde_json::to_string_pretty(&cert)?).map_err(io)?;
    std::fs::rename(&tmp, &path).map_err(io)?;
    Ok((cert, CacheOutcome::Solved(path)))
}

/// The certificate in `path`, rebuilt from `params` and proved equal to the file, if it is.
fn cached(
    params: &Params,
    formulation: Formulation,
    path: &Path,
    key: &str,
) -> Result<Option<Certificate>, CertificateError> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(None);
    };
    let Ok(file) = serde_json::from_str::<Certificate>(&text) else {
        return Ok(None);
    };
    if file.key != key || file.version != CERTIFICATE_VERSION {
        return Ok(None);
    }
    let rebuilt = super::replay::certificate(params, formulation, &file)?;
    Ok(rebuilt.filter(|c| *c == file))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv_reference_vectors() {
        // FNV-1a 128 of "" is the offset basis; of "a" the published value.
        assert_eq!(fnv1a128(b""), 0x6c62272e07bb014262b821756295c58d);
        assert_eq!(fnv1a128(b"a"), 0xd228cb696f1a8caf78912b704e4a8964);
    }

    #[test]
    fn key_is_stable_and_changes_with_what_the_certificate_depends_on() {
        let p = Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap();
        let k1 = cache_key(&p, Formulation::Global).unwrap();
        assert_eq!(k1, cache_key(&p.clone(), Formulation::Global).unwrap());
        assert_ne!(k1, cache_key(&p, Formulation::Theorem1).unwrap());
        let mut q = p.clone();
        q.control.kd[2] += 1.0;
        assert_ne!(k1, cache_key(&q, Formulation::Global).unwrap());
        let mut q = p.clone();
        q.delay.d2 *= 1.01;
        assert_ne!(k1, cache_key(&q, Formulation::Global).unwrap());
        let mut q = p.clone();
        q.vehicle.added_mass[0] -= 0.1;
        assert_ne!(k1, cache_key(&q, Formulation::Global).unwrap());
        // Something the certificate does not depend on leaves the key alone.
        let mut q = p.clone();
        q.streams.attitude_hz = 2.0;
        assert_eq!(k1, cache_key(&q, Formulation::Global).unwrap());
    }
}
