//! MAVLink 2 signing keys: the 32-byte secret (redacted in `Debug`, zeroed when dropped), how
//! it is read from and written to a key file (raw bytes or hex, mode 0600, atomically; a file
//! others may read is refused), derived from a passphrase (MAVProxy's SHA-256), named by a
//! fingerprint, and where a bridge keeps it by default.

use mavlink::{SigningConfig, SigningData};
use std::fmt;
use std::path::{Path, PathBuf};

/// Length of a MAVLink 2 signing key (bytes).
pub const KEY_LEN: usize = 32;

/// A 32-byte MAVLink 2 signing key. Its `Debug` is redacted and it is zeroed when dropped.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; KEY_LEN]);

impl fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("SigningKey(<redacted>)")
    }
}

impl Drop for SigningKey {
    fn drop(&mut self) {
        zero(&mut self.0);
    }
}

/// Zeroes key material in a way the compiler does not elide.
fn zero(bytes: &mut [u8]) {
    for b in bytes.iter_mut() {
        // SAFETY: `b` is a valid, aligned, exclusive reference into the slice; the volatile
        // write only keeps the compiler from eliding the zeroing.
        unsafe { std::ptr::write_volatile(b, 0) };
    }
}

const HEX: &[u8; 16] = b"0123456789abcdef";

/// Where the key of a bridge run on `params_file` is kept when no `--signing-key` file is
/// given: beside it, `NAME.signing.key` for `NAME.toml`.
pub fn default_key_file(params_file: &Path) -> PathBuf {
    params_file.with_extension("signing.key")
}

/// Why key material could not be read.
#[derive(Debug, thiserror::Error)]
pub enum KeyFormatError {
    /// Neither 32 raw bytes nor 64 hex digits.
    #[error("expected 32 raw bytes or 64 hex digits, found {0} bytes")]
    Length(usize),
    /// 64 characters, but not all hex digits.
    #[error("64 characters but not all hex digits")]
    NotHex,
    /// The all-zero key means "signing off" in SETUP_SIGNING and cannot be a key.
    #[error("the all-zero key turns signing off and cannot be used as a key")]
    Zero,
    /// 32 printable characters: a passphrase, not key bytes.
    #[error(
        "32 printable characters look like a passphrase, not key bytes: derive the key with \
         `rovbridge signing set --passphrase` (SHA-256, as MAVProxy does)"
    )]
    Passphrase,
    /// The key file may be read by group or others (its mode).
    #[error("mode {0:o}: readable by group or others, refused (chmod 600 it)")]
    Readable(u32),
}

/// A key file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// The file could not be read.
    #[error("signing key file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file's contents are not a key.
    #[error("signing key file {path}: {source}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        source: KeyFormatError,
    },
}

impl SigningKey {
    /// A key from its 32 bytes (the all-zero key is allowed here: SETUP_SIGNING uses it).
    pub fn from_bytes(bytes: [u8; KEY_LEN]) -> Self {
        Self(bytes)
    }

    /// Parses key material: exactly 32 raw bytes, or 64 hex digits (surrounding whitespace
    /// ignored). The all-zero key is refused, and so are 32 printable characters: that is a
    /// passphrase, whose key is [`SigningKey::from_passphrase`].
    pub fn parse(contents: &[u8]) -> Result<Self, KeyFormatError> {
        let mut key = [0u8; KEY_LEN];
        if contents.len() == KEY_LEN {
            if contents.iter().all(|b| b.is_ascii_graphic() || *b == b' ') {
                return Err(KeyFormatError::Passphrase);
            }
            key.copy_from_slice(contents);
        } else {
            let text = contents.trim_ascii();
            if text.len() != 2 * KEY_LEN {
                return Err(KeyFormatError::Length(contents.len()));
            }
            for (k, pair) in key.iter_mut().zip(text.chunks_exact(2)) {
                let hi = hex_digit(pair[0]).ok_or(KeyFormatError::NotHex)?;
                let lo = hex_digit(pair[1]).ok_or(KeyFormatError::NotHex)?;
                *k = (hi << 4) | lo;
            }
        }
        let key = Self(key);
        if key.is_zero() {
            return Err(KeyFormatError::Zero);
        }
        Ok(key)
    }

    /// Reads a key file if there is one (`None` when `path` does not exist); see
    /// [`SigningKey::from_file`].
    pub fn from_file_if_exists(path: &Path) -> Result<Option<Self>, KeyError> {
        match Self::from_file(path) {
            Err(KeyError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
                Ok(None)
            }
            other => other.map(Some),
        }
    }

    /// Writes the key as 64 hex digits into `path`, atomically (see [`write_private`]).
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let mut text = [b'\n'; 2 * KEY_LEN + 1];
        for (pair, b) in text.chunks_exact_mut(2).zip(self.0.iter()) {
            pair[0] = HEX[usize::from(b >> 4)];
            pair[1] = HEX[usize::from(b & 0xF)];
        }
        let written = write_private(path, &text);
        zero(&mut text);
        written
    }

    /// The key MAVProxy's `signing setup PASSPHRASE` derives: the SHA-256 of the passphrase's
    /// UTF-8 bytes (MAVProxy's `mavproxy_link.py`, `passphrase_to_key`).
    pub fn from_passphrase(passphrase: &str) -> Result<Self, KeyFormatError> {
        use sha2::Digest;
        let digest = sha2::Sha256::digest(passphrase.as_bytes());
        let mut key = [0u8; KEY_LEN];
        key.copy_from_slice(&digest);
        let key = Self(key);
        if key.is_zero() {
            return Err(KeyFormatError::Zero);
        }
        Ok(key)
    }

    /// A fingerprint that names the key without revealing it: the first 8 bytes of the SHA-256
    /// of the key, in hex.
    pub fn fingerprint(&self) -> String {
        use sha2::Digest;
        let digest = sha2::Sha256::digest(self.0);
        digest[..8]
            .iter()
            .flat_map(|b| [HEX[usize::from(b >> 4)], HEX[usize::from(b & 0xF)]])
            .map(char::from)
            .collect()
    }

    /// Reads a key file (see [`SigningKey::parse`]). A file that group or others may read is
    /// refused, as ssh refuses such a private key: the key may already be known.
    pub fn from_file(path: &Path) -> Result<Self, KeyError> {
        let io = |source| KeyError::Io {
            path: path.to_path_buf(),
            source,
        };
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(path).map_err(io)?.permissions().mode();
            if mode & 0o077 != 0 {
                return Err(KeyError::Format {
                    path: path.to_path_buf(),
                    source: KeyFormatError::Readable(mode & 0o777),
                });
            }
        }
        let mut contents = std::fs::read(path).map_err(io)?;
        let key = Self::parse(&contents);
        contents.iter_mut().for_each(|b| *b = 0);
        key.map_err(|source| KeyError::Format {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Whether this is the all-zero key ("signing off" in SETUP_SIGNING).
    pub fn is_zero(&self) -> bool {
        self.0.iter().all(|&b| b == 0)
    }

    /// The key bytes. Only for signing code and tests: never log or send them.
    pub fn expose(&self) -> &[u8; KEY_LEN] {
        &self.0
    }

    /// rust-mavlink signing data for an [`Encoder`](super::Encoder) using this key (signs
    /// outgoing frames as link `link_id`).
    pub fn signing_data(&self, link_id: u8) -> SigningData {
        SigningData::from_config(SigningConfig::new(self.0, link_id, true, false))
    }
}

/// Writes `bytes` into `path` atomically and privately (mode 0600; see
/// [`crate::files::write_atomic`]).
pub(super) fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    crate::files::write_atomic(path, bytes, crate::files::Keep::Private)
}

fn hex_digit(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}
