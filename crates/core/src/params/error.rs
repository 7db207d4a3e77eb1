//! The error of a parameter file, and the field checks every section uses to name what is
//! wrong.

/// A parameter file that could not be read, parsed or validated.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML is malformed or does not match the schema.
    #[error("cannot parse {path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("invalid parameter `{field}`: {reason}")]
    Invalid {
        /// Dotted path of the field, e.g. `control.kp[2]`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
}

impl ParamsError {
    /// Shorthand for [`ParamsError::Invalid`].
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// Checks that `x` is finite, naming `field` if not.
pub(crate) fn finite(field: &str, x: f64) -> Result<f64, ParamsError> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(ParamsError::invalid(
            field,
            format!("must be finite, got {x}"),
        ))
    }
}

/// Checks that `x` is finite and within `[lo, hi]`, naming `field` and the range if not.
pub(crate) fn in_range(field: &str, x: f64, lo: f64, hi: f64) -> Result<f64, ParamsError> {
    if (lo..=hi).contains(&finite(field, x)?) {
        Ok(x)
    } else {
        Err(ParamsError::invalid(
            field,
            format!("must be in [{lo}, {hi}], got {x}"),
        ))
    }
}

/// Checks that `x` is finite and strictly positive.
pub(crate) fn positive(field: &str, x: f64) -> Result<f64, ParamsError> {
    if finite(field, x)? > 0.0 {
        Ok(x)
    } else {
        Err(ParamsError::invalid(field, format!("must be > 0, got {x}")))
    }
}

/// Checks that `x` is finite and not negative.
pub(crate) fn non_negative(field: &str, x: f64) -> Result<f64, ParamsError> {
    if finite(field, x)? >= 0.0 {
        Ok(x)
    } else {
        Err(ParamsError::invalid(
            field,
            format!("must be >= 0, got {x}"),
        ))
    }
}
