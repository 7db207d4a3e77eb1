//! The ground-station link's signing set-up: which links are trusted with SETUP_SIGNING
//! ([`SetupSigningOn`], `--setup-signing-on`), how the link's security layer is built from the
//! command line ([`secure_gcs`]), and `rovbridge signing set|show|clear`, which manages the key
//! file offline, for an owner locked out by a lost or changed key.
//!
//! The key never appears on a command line (where `ps` would show it): `set` reads it, or the
//! passphrase, from standard input; `show` prints only the key's fingerprint.

use crate::link::security::{default_key_file, replay_file, ArmedState};
use crate::link::{AllowList, Link, LinkAddr, Security, SecurityConfig, SigningKey};
use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A kind of link, for `--setup-signing-on`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SetupSigningOn {
    /// A serial device (a cable to the ground station, as ArduPilot's USB port).
    Serial,
    /// A UDP or TCP link bound to, or going to, a loopback address (only this machine reaches
    /// it).
    Loopback,
    /// Any other UDP or TCP link: the key would cross a network in the clear.
    Network,
}

impl SetupSigningOn {
    /// The kind of the link at `addr`.
    pub fn of(addr: &LinkAddr) -> Self {
        match addr {
            LinkAddr::Serial { .. } => Self::Serial,
            LinkAddr::UdpIn(a) | LinkAddr::UdpOut(a) | LinkAddr::TcpIn(a) | LinkAddr::TcpOut(a) => {
                if a.ip().is_loopback() {
                    Self::Loopback
                } else {
                    Self::Network
                }
            }
        }
    }
}

/// What the ground-station link's security layer is built from.
pub struct GcsSecurity<'a> {
    /// The ground-station link's address (its kind decides SETUP_SIGNING).
    pub addr: &'a LinkAddr,
    /// The params file (the default key file sits beside it).
    pub params: &'a Path,
    /// `--signing-key`: a key file that must exist.
    pub key_file: Option<&'a Path>,
    /// `--setup-signing-on`: the kinds of link SETUP_SIGNING is obeyed on.
    pub setup_signing_on: &'a [SetupSigningOn],
    /// The vehicle's allow-list.
    pub allowed_gcs: AllowList,
    /// The vehicle's armed state.
    pub armed: ArmedState,
}

/// Puts the signing key, its file, its replay state and the vehicle's allow-list and armed
/// state on the ground-station link (the key is never logged). Refuses to start on a key file
/// others may read or a replay state that cannot be read.
pub fn secure_gcs(mut gcs: Link, s: GcsSecurity<'_>) -> anyhow::Result<Link> {
    let (key, key_file) = match s.key_file {
        Some(file) => (Some(SigningKey::from_file(file)?), file.to_path_buf()),
        None => {
            let file = default_key_file(s.params);
            (SigningKey::from_file_if_exists(&file)?, file)
        }
    };
    let kind = SetupSigningOn::of(s.addr);
    let accept_setup_signing = s.setup_signing_on.contains(&kind);
    tracing::info!(
        signing = key.is_some(),
        fingerprint = key.as_ref().map(|k| k.fingerprint()),
        key_file = %key_file.display(),
        allowed_gcs = ?*s.allowed_gcs.borrow(),
        link = ?kind,
        accept_setup_signing,
        "ground-station link security"
    );
    let security = Security::new(SecurityConfig {
        key,
        allowed_gcs: s.allowed_gcs,
        accept_setup_signing,
        armed: s.armed,
        replay_file: Some(replay_file(&key_file)),
        key_file: Some(key_file),
        ..SecurityConfig::default()
    });
    security
        .restore_replay_state()
        .map_err(|e| anyhow::anyhow!("signing replay state {e}"))?;
    gcs.secure(Arc::new(security));
    Ok(gcs)
}

/// Puts on `link`, another ground-station link at `addr`, the security layer of `first` (the
/// one [`secure_gcs`] secured): the same key, replay state and allow-list, but SETUP_SIGNING
/// obeyed only if this link's own kind is in `setup_signing_on`, and `link_id` in our
/// signatures. A link may not be trusted more than its kind says because another one is.
pub fn secure_another(
    mut link: Link,
    first: &Link,
    addr: &LinkAddr,
    setup_signing_on: &[SetupSigningOn],
    link_id: u8,
) -> Link {
    if let Some(sec) = first.security() {
        let accept = setup_signing_on.contains(&SetupSigningOn::of(addr));
        tracing::info!(link = %addr, accept_setup_signing = accept, link_id, "ground-station link security (shared key)");
        link.secure(Arc::new(sec.for_another_link(accept, link_id)));
    }
    link
}

/// Arguments of `rovbridge signing`.
#[derive(Debug, Clone, clap::Args)]
pub struct SigningArgs {
    /// What to do.
    #[command(subcommand)]
    pub action: SigningAction,
    /// The parameter file whose key (beside it, NAME.signing.key) is meant.
    #[arg(long, global = true, default_value = "params/bluerov2.toml")]
    pub params: PathBuf,
    /// The key file instead of the one beside the parameter file.
    #[arg(long = "signing-key", global = true, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
}

/// `signing` subcommands.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum SigningAction {
    /// Set the key: 64 hex digits read from standard input, or with --passphrase a passphrase
    /// line whose SHA-256 is the key (as MAVProxy's `signing setup PASSPHRASE`).
    Set {
        /// Standard input holds a passphrase, not hex digits.
        #[arg(long)]
        passphrase: bool,
    },
    /// Print the key's fingerprint (never the key).
    Show,
    /// Remove the key (signing starts off; the replay state beside it is kept).
    Clear,
}

/// Runs `rovbridge signing`.
pub fn run(a: SigningArgs) -> anyhow::Result<()> {
    let file = a
        .signing_key
        .clone()
        .unwrap_or_else(|| default_key_file(&a.params));
    match a.action {
        SigningAction::Set { passphrase } => {
            let mut line = String::new();
            std::io::stdin()
                .read_line(&mut line)
                .context("reading standard input")?;
            let text = line.trim_end_matches(['\r', '\n']);
            let key = if passphrase {
                if text.is_empty() {
                    bail!("empty passphrase");
                }
                SigningKey::from_passphrase(text)?
            } else {
                SigningKey::parse(text.as_bytes())?
            };
            zeroize(line);
            key.save(&file)
                .with_context(|| format!("writing {}", file.display()))?;
            println!(
                "signing key set in {}: {}",
                file.display(),
                key.fingerprint()
            );
        }
        SigningAction::Show => match SigningKey::from_file_if_exists(&file)? {
            Some(key) => println!("signing key {}: {}", file.display(), key.fingerprint()),
            None => println!("no signing key ({} does not exist)", file.display()),
        },
        SigningAction::Clear => {
            // The replay state stays: our clock must not go back if a key is set again.
            match std::fs::remove_file(&file) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(e).with_context(|| format!("removing {}", file.display()));
                }
                _ => println!("signing key cleared ({} removed)", file.display()),
            }
        }
    }
    Ok(())
}

/// Overwrites the secret read from standard input before it is freed.
fn zeroize(text: String) {
    let mut bytes = text.into_bytes();
    bytes.iter_mut().for_each(|b| *b = 0);
    std::hint::black_box(&bytes);
}
