//! Delay profiles of the simulated link, in the `--link-delay` grammar: `const:MS`,
//! `walk:MIN_MS..MAX_MS:RATE`, `sine:MEAN_MS:AMP_MS:PERIOD_S`, `acoustic:PROC_MS`. Parsing,
//! printing back and the bounds each profile keeps; `rov_sitl::linkmodel` realises them.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Speed of sound in sea water used by the acoustic profile (m/s).
pub const SOUND_SPEED: f64 = 1500.0;

/// The grammar accepted by [`parse_delay_spec`], for error messages and help texts.
pub const DELAY_SPEC_GRAMMAR: &str =
    "const:MS | walk:MIN_MS..MAX_MS:RATE | sine:MEAN_MS:AMP_MS:PERIOD_S | acoustic:PROC_MS";

/// A one-way delay profile, in the `--link-delay` grammar (delays in ms, rates in s/s).
///
/// Every profile that varies in time keeps its rate `|d_dot|` below 1 s/s, so that a FIFO link
/// never overtakes itself (a packet sent later never arrives earlier).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum DelaySpec {
    /// `const:MS`: a fixed delay.
    Const {
        /// Delay (ms), >= 0.
        ms: f64,
    },
    /// `walk:MIN_MS..MAX_MS:RATE`: a random walk reflected inside `[min_ms, max_ms]`, starting
    /// at the midpoint, whose rate never exceeds `rate` (s/s).
    Walk {
        /// Lower bound (ms), >= 0.
        min_ms: f64,
        /// Upper bound (ms), >= `min_ms`.
        max_ms: f64,
        /// Largest `|d_dot|` (s/s), in [0, 1).
        rate: f64,
    },
    /// `sine:MEAN_MS:AMP_MS:PERIOD_S`: `mean_ms + amp_ms sin(2 pi t / period_s)`.
    Sine {
        /// Mean delay (ms), >= `amp_ms`.
        mean_ms: f64,
        /// Amplitude (ms), >= 0; the peak rate `2 pi amp / period` must stay below 1 s/s.
        amp_ms: f64,
        /// Period (s), > 0.
        period_s: f64,
    },
    /// `acoustic:PROC_MS`: distance from the vehicle to `[sitl] topside` over
    /// [`SOUND_SPEED`], plus a processing time.
    Acoustic {
        /// Processing time (ms), >= 0.
        proc_ms: f64,
    },
}

impl Default for DelaySpec {
    fn default() -> Self {
        Self::Const { ms: 0.0 }
    }
}

/// Parses a delay spec (`const:MS`, `walk:MIN_MS..MAX_MS:RATE`, `sine:MEAN_MS:AMP_MS:PERIOD_S`,
/// `acoustic:PROC_MS`) and checks its values; usable as a clap `value_parser`.
pub fn parse_delay_spec(s: &str) -> Result<DelaySpec, String> {
    let s = s.trim();
    let bad = || format!("bad delay spec `{s}`: expected {DELAY_SPEC_GRAMMAR}");
    let num = |x: &str, what: &str| -> Result<f64, String> {
        x.parse::<f64>()
            .map_err(|_| format!("bad delay spec `{s}`: {what} `{x}` is not a number"))
    };
    let (kind, rest) = s.split_once(':').ok_or_else(bad)?;
    let fields: Vec<&str> = rest.split(':').collect();
    let spec = match (kind, fields.as_slice()) {
        ("const", [ms]) => DelaySpec::Const { ms: num(ms, "MS")? },
        ("walk", [range, rate]) => {
            let (lo, hi) = range.split_once("..").ok_or_else(bad)?;
            DelaySpec::Walk {
                min_ms: num(lo, "MIN_MS")?,
                max_ms: num(hi, "MAX_MS")?,
                rate: num(rate, "RATE")?,
            }
        }
        ("sine", [mean, amp, period]) => DelaySpec::Sine {
            mean_ms: num(mean, "MEAN_MS")?,
            amp_ms: num(amp, "AMP_MS")?,
            period_s: num(period, "PERIOD_S")?,
        },
        ("acoustic", [proc_ms]) => DelaySpec::Acoustic {
            proc_ms: num(proc_ms, "PROC_MS")?,
        },
        _ => return Err(bad()),
    };
    spec.check()
        .map_err(|reason| format!("bad delay spec `{s}`: {reason}"))?;
    Ok(spec)
}

impl DelaySpec {
    /// Checks the values: delays >= 0, walk bounds ordered, every rate in [0, 1).
    pub fn check(&self) -> Result<(), String> {
        let non_negative = |what: &str, x: f64| {
            if x.is_finite() && x >= 0.0 {
                Ok(())
            } else {
                Err(format!("{what} must be finite and >= 0, got {x}"))
            }
        };
        match *self {
            Self::Const { ms } => non_negative("MS", ms),
            Self::Walk {
                min_ms,
                max_ms,
                rate,
            } => {
                non_negative("MIN_MS", min_ms)?;
                non_negative("MAX_MS", max_ms)?;
                if min_ms > max_ms {
                    return Err(format!("MIN_MS must be <= MAX_MS, got {min_ms} > {max_ms}"));
                }
                non_negative("RATE", rate)?;
                if rate >= 1.0 {
                    return Err(format!(
                        "RATE must be < 1 s/s (a faster fall would overtake), got {rate}"
                    ));
                }
                Ok(())
            }
            Self::Sine {
                mean_ms,
                amp_ms,
                period_s,
            } => {
                non_negative("MEAN_MS", mean_ms)?;
                non_negative("AMP_MS", amp_ms)?;
                if amp_ms > mean_ms {
                    return Err(format!(
                        "AMP_MS must be <= MEAN_MS (the delay cannot go negative), got {amp_ms} > {mean_ms}"
                    ));
                }
                if !(period_s.is_finite() && period_s > 0.0) {
                    return Err(format!("PERIOD_S must be finite and > 0, got {period_s}"));
                }
                let rate = self.max_rate();
                if rate >= 1.0 {
                    return Err(format!(
                        "peak rate 2 pi AMP / PERIOD must be < 1 s/s (a faster fall would \
                         overtake), got {rate:.3}"
                    ));
                }
                Ok(())
            }
            Self::Acoustic { proc_ms } => non_negative("PROC_MS", proc_ms),
        }
    }

    /// The largest `|d_dot|` (s/s) the profile itself can have; for the acoustic profile it
    /// depends on the vehicle's speed (`|range_dot| / 1500`) and 0 is returned.
    pub fn max_rate(&self) -> f64 {
        match *self {
            Self::Const { .. } | Self::Acoustic { .. } => 0.0,
            Self::Walk { rate, .. } => rate,
            Self::Sine {
                amp_ms, period_s, ..
            } => std::f64::consts::TAU * amp_ms * 1e-3 / period_s,
        }
    }
}

impl fmt::Display for DelaySpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Const { ms } => write!(f, "const:{ms}"),
            Self::Walk {
                min_ms,
                max_ms,
                rate,
            } => write!(f, "walk:{min_ms}..{max_ms}:{rate}"),
            Self::Sine {
                mean_ms,
                amp_ms,
                period_s,
            } => write!(f, "sine:{mean_ms}:{amp_ms}:{period_s}"),
            Self::Acoustic { proc_ms } => write!(f, "acoustic:{proc_ms}"),
        }
    }
}

impl FromStr for DelaySpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_delay_spec(s)
    }
}

impl TryFrom<String> for DelaySpec {
    type Error = String;

    fn try_from(s: String) -> Result<Self, Self::Error> {
        parse_delay_spec(&s)
    }
}

impl From<DelaySpec> for String {
    fn from(d: DelaySpec) -> Self {
        d.to_string()
    }
}
