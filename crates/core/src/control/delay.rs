//! Round-trip delay measurement and its check against Assumption 1 (pure).
//!
//! Each echo from the vehicle says which command is in force (the stamp of the state sample it
//! was computed from) and when it took effect, both on the vehicle clock, so
//! `d = applied - origin` is exact. The rate d_dot is the least-squares slope of d over a short
//! window of distinct commands, which is robust to jitter and to lost samples.

use super::Stamp;
use crate::contract::Echo;
use crate::params::DelayBounds;
use std::collections::VecDeque;

/// Which bound of Assumption 1 a measurement broke.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Violation {
    /// d(t) > d2.
    AboveD2 {
        /// Measured delay (s).
        delay: f64,
        /// The bound (s).
        d2: f64,
    },
    /// d(t) < d1.
    BelowD1 {
        /// Measured delay (s).
        delay: f64,
        /// The bound (s).
        d1: f64,
    },
    /// d_dot > mu2.
    RateAboveMu2 {
        /// Measured rate (s/s).
        rate: f64,
        /// The bound (s/s).
        mu2: f64,
    },
    /// No state sample for longer than d2 plus a margin: the force in force is older than d2.
    NoSample {
        /// Time since the last sample arrived (s).
        gap: f64,
        /// The limit, d2 plus the margin (s).
        limit: f64,
    },
    /// d_dot < mu1.
    RateBelowMu1 {
        /// Measured rate (s/s).
        rate: f64,
        /// The bound (s/s).
        mu1: f64,
    },
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Self::AboveD2 { delay, d2 } => {
                write!(f, "delay {:.1}ms > d2 {:.1}ms", delay * 1e3, d2 * 1e3)
            }
            Self::BelowD1 { delay, d1 } => {
                write!(f, "delay {:.1}ms < d1 {:.1}ms", delay * 1e3, d1 * 1e3)
            }
            Self::RateAboveMu2 { rate, mu2 } => write!(f, "delay rate {rate:.3} > mu2 {mu2:.3}"),
            Self::NoSample { gap, limit } => write!(
                f,
                "no state for {:.0}ms > d2 + margin {:.0}ms",
                gap * 1e3,
                limit * 1e3
            ),
            Self::RateBelowMu1 { rate, mu1 } => write!(f, "delay rate {rate:.3} < mu1 {mu1:.3}"),
        }
    }
}

/// Measures d(t) and d_dot from echoes and checks them against the bounds.
#[derive(Debug, Clone)]
pub struct DelayMonitor {
    bounds: DelayBounds,
    window_s: f64,
    /// (applied time in s, delay in s) of distinct commands, oldest first.
    history: VecDeque<(f64, f64)>,
    last_origin: Option<Stamp>,
    rate: Option<f64>,
}

/// Margin (s) on top of d2 before a gap between state samples counts as a delay violation: two
/// sample periods at 20 Hz, so one lost sample is not a violation.
pub const SAMPLE_GAP_MARGIN_S: f64 = 0.1;

/// Fewest points, and shortest span (s), for a rate estimate.
const MIN_POINTS: usize = 10;
const MIN_SPAN_S: f64 = 0.5;

impl DelayMonitor {
    /// A monitor for `bounds`, estimating the rate over `window_s` seconds.
    pub fn new(bounds: DelayBounds, window_s: f64) -> Self {
        Self {
            bounds,
            window_s,
            history: VecDeque::new(),
            last_origin: None,
            rate: None,
        }
    }

    /// The bounds checked.
    pub fn bounds(&self) -> DelayBounds {
        self.bounds
    }

    /// Takes one echo; returns whether it was a new command (repeats of the command in force,
    /// and commands older than it, change nothing).
    pub fn observe(&mut self, echo: &Echo) -> bool {
        if self.last_origin.is_some_and(|o| echo.origin <= o) {
            return false;
        }
        self.last_origin = Some(echo.origin);
        let t = echo.applied.as_secs_f64();
        self.history.push_back((t, echo.delay()));
        while self
            .history
            .front()
            .is_some_and(|&(t0, _)| t - t0 > self.window_s)
        {
            self.history.pop_front();
        }
        self.rate = self.slope();
        true
    }

    fn slope(&self) -> Option<f64> {
        let n = self.history.len();
        let span = self.history.back()?.0 - self.history.front()?.0;
        if n < MIN_POINTS || span < MIN_SPAN_S {
            return None;
        }
        let nf = n as f64;
        let (st, sd) = self
            .history
            .iter()
            .fold((0.0, 0.0), |(a, b), &(t, d)| (a + t, b + d));
        let (mt, md) = (st / nf, sd / nf);
        let (mut num, mut den) = (0.0, 0.0);
        for &(t, d) in &self.history {
            num += (t - mt) * (d - md);
            den += (t - mt) * (t - mt);
        }
        (den > 0.0).then(|| num / den)
    }

    /// The delay of the command in force (s), if any echo arrived.
    pub fn delay(&self) -> Option<f64> {
        self.history.back().map(|&(_, d)| d)
    }

    /// The delay rate d_dot (s/s), once the window holds enough commands.
    pub fn rate(&self) -> Option<f64> {
        self.rate
    }

    /// The first bound the latest measurement breaks, if any.
    pub fn violation(&self) -> Option<Violation> {
        let b = &self.bounds;
        if let Some(d) = self.delay() {
            if d > b.d2 {
                return Some(Violation::AboveD2 { delay: d, d2: b.d2 });
            }
            if d < b.d1 {
                return Some(Violation::BelowD1 { delay: d, d1: b.d1 });
            }
        }
        if let Some(r) = self.rate {
            if r > b.mu2 {
                return Some(Violation::RateAboveMu2 {
                    rate: r,
                    mu2: b.mu2,
                });
            }
            if r < b.mu1 {
                return Some(Violation::RateBelowMu1 {
                    rate: r,
                    mu1: b.mu1,
                });
            }
        }
        None
    }

    /// The violation of a sample gap: `gap` seconds without a state sample is more than d2 plus
    /// [`SAMPLE_GAP_MARGIN_S`], so the force in force is older than the certificate allows.
    pub fn gap_violation(&self, gap: f64) -> Option<Violation> {
        let limit = self.bounds.d2 + SAMPLE_GAP_MARGIN_S;
        (gap > limit).then_some(Violation::NoSample { gap, limit })
    }

    /// Forgets everything (the vehicle restarted: its clock and commands are new).
    pub fn reset(&mut self) {
        self.history.clear();
        self.last_origin = None;
        self.rate = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bounds() -> DelayBounds {
        DelayBounds {
            d1: 0.0,
            d2: 0.2,
            mu1: -0.1,
            mu2: 0.1,
        }
    }

    fn echo(origin_s: f64, delay_s: f64) -> Echo {
        Echo {
            origin: Stamp((origin_s * 1e6) as u64),
            applied: Stamp(((origin_s + delay_s) * 1e6) as u64),
        }
    }

    #[test]
    fn constant_delay_is_exact_and_rate_zero() {
        let mut m = DelayMonitor::new(bounds(), 1.0);
        for k in 0..50 {
            m.observe(&echo(k as f64 * 0.02, 0.05));
        }
        assert!((m.delay().unwrap() - 0.05).abs() < 1e-6);
        assert!(m.rate().unwrap().abs() < 1e-6);
        assert!(m.violation().is_none());
    }

    #[test]
    fn ramp_gives_its_slope_through_jitter_and_loss() {
        let mut m = DelayMonitor::new(bounds(), 1.0);
        for k in 0..100 {
            if k % 3 == 1 {
                continue; // lost
            }
            let t = k as f64 * 0.02;
            let jitter = if k % 2 == 0 { 0.002 } else { -0.002 };
            m.observe(&echo(t, 0.05 + 0.05 * t + jitter));
        }
        assert!((m.rate().unwrap() - 0.05).abs() < 0.01, "{:?}", m.rate());
    }

    #[test]
    fn repeats_and_stale_echoes_are_ignored() {
        let mut m = DelayMonitor::new(bounds(), 1.0);
        assert!(m.observe(&echo(1.0, 0.05)));
        assert!(!m.observe(&echo(1.0, 0.05)));
        assert!(!m.observe(&echo(0.5, 0.30)));
        assert!((m.delay().unwrap() - 0.05).abs() < 1e-9);
    }

    #[test]
    fn a_sample_gap_beyond_d2_is_a_violation() {
        let m = DelayMonitor::new(bounds(), 1.0);
        assert!(m.gap_violation(0.25).is_none());
        let v = m.gap_violation(0.35).unwrap();
        assert!(v.to_string().contains("no state"), "{v}");
    }

    #[test]
    fn bounds_are_named() {
        let mut m = DelayMonitor::new(bounds(), 1.0);
        m.observe(&echo(1.0, 0.25));
        assert!(matches!(m.violation(), Some(Violation::AboveD2 { .. })));
        assert!(m.violation().unwrap().to_string().contains("d2"));
        let mut m = DelayMonitor::new(bounds(), 1.0);
        for k in 0..50 {
            let t = k as f64 * 0.02;
            m.observe(&echo(t, 0.01 + 0.15 * t));
        }
        assert!(matches!(
            m.violation(),
            Some(Violation::RateAboveMu2 { .. })
        ));
    }
}
