//! Round-trip delay measurement and its check against Assumption 1 (pure).
//!
//! Each echo from the vehicle says which command is in force (the stamp of the state sample it
//! was computed from) and when it took effect, both on the vehicle clock, so
//! `d = applied - origin` is exact. The rate d_dot is the least-squares slope of the successive
//! per-command delays over the last [`RATE_WINDOW_S`] (at least [`MIN_POINTS`] commands over
//! [`MIN_SPAN_S`]): short enough to follow what the theorem bounds (a delay oscillating at
//! 2 Hz is seen at 0.76 of its peak rate; a 1 s slope averaged it away), long enough that a
//! millisecond of scheduling jitter moves it by about 0.01. Its resolution is stated
//! ([`DelayMonitor::rate_resolution`]): stamps are whole microseconds, so each delay is known to
//! 2 µs, and the bound it puts on the slope is checked with the rate.
//!
//! Between two commands the force in force keeps ageing (zero-order hold): the largest age of
//! the force, `applied_k - origin_{k-1}`, is checked against d2 too ([`Violation::ForceAge`]).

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
    /// The previous command was in force until its state was older than d2 (the zero-order
    /// hold ages the force between commands).
    ForceAge {
        /// The age the force reached (s).
        age: f64,
        /// The bound (s).
        d2: f64,
    },
    /// The bridge itself did not run for longer than d2 plus a margin (a scheduler stall): no
    /// command could be computed meanwhile.
    Stall {
        /// How long the bridge did not run (s).
        gap: f64,
        /// The limit, d2 plus the margin (s).
        limit: f64,
    },
}

impl Violation {
    /// Whether this breaks a bound the `global` certificate assumes (d1 it does not): those are
    /// acted on at once, with no grace.
    pub fn breaks_certified_bound(&self) -> bool {
        !matches!(self, Self::BelowD1 { .. })
    }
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
            Self::ForceAge { age, d2 } => write!(
                f,
                "force in force {:.0}ms old > d2 {:.0}ms",
                age * 1e3,
                d2 * 1e3
            ),
            Self::Stall { gap, limit } => write!(
                f,
                "bridge stalled {:.0}ms > d2 + margin {:.0}ms",
                gap * 1e3,
                limit * 1e3
            ),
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
    /// The bound the microsecond stamps put on the error of `rate` (s/s).
    resolution: f64,
    /// The largest age the previous command's force reached: this command's applied time minus
    /// the previous one's origin (s).
    force_age: Option<f64>,
}

/// Margin (s) on top of d2 before a gap between state samples counts as a delay violation: two
/// sample periods at 20 Hz, so one lost sample is not a violation.
pub const SAMPLE_GAP_MARGIN_S: f64 = 0.1;

/// The window of the rate (s): the successive commands of the last 0.2 s.
pub const RATE_WINDOW_S: f64 = 0.2;
/// Fewest commands for a rate estimate.
pub const MIN_POINTS: usize = 5;
/// Shortest span (s) for a rate estimate.
pub const MIN_SPAN_S: f64 = 0.08;
/// Error of one measured delay: two stamps of whole microseconds (s).
const DELAY_QUANTUM_S: f64 = 2e-6;

impl DelayMonitor {
    /// A monitor for `bounds`, estimating the rate over `window_s` seconds.
    pub fn new(bounds: DelayBounds, window_s: f64) -> Self {
        Self {
            bounds,
            window_s,
            history: VecDeque::new(),
            last_origin: None,
            rate: None,
            resolution: 0.0,
            force_age: None,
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
        self.force_age = self.last_origin.map(|o| echo.applied.secs_since(o));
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
        (self.rate, self.resolution) = match self.slope() {
            Some((rate, resolution)) => (Some(rate), resolution),
            None => (None, 0.0),
        };
        true
    }

    /// The least-squares slope of the window, and the largest error the stamps' quantisation
    /// can put on it: `DELAY_QUANTUM_S * sum |t - mean t| / sum (t - mean t)^2`.
    fn slope(&self) -> Option<(f64, f64)> {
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
        let (mut num, mut den, mut abs) = (0.0, 0.0, 0.0);
        for &(t, d) in &self.history {
            num += (t - mt) * (d - md);
            den += (t - mt) * (t - mt);
            abs += (t - mt).abs();
        }
        (den > 0.0).then(|| (num / den, DELAY_QUANTUM_S * abs / den))
    }

    /// The delay of the command in force (s), if any echo arrived.
    pub fn delay(&self) -> Option<f64> {
        self.history.back().map(|&(_, d)| d)
    }

    /// The delay rate d_dot (s/s), once the window holds enough commands.
    pub fn rate(&self) -> Option<f64> {
        self.rate
    }

    /// The resolution of [`DelayMonitor::rate`] (s/s): its largest error from the stamps'
    /// microsecond quantisation (about 1e-4 at 50 Hz).
    pub fn rate_resolution(&self) -> f64 {
        self.resolution
    }

    /// The largest age the force of the previous command reached before this one took effect (s).
    pub fn force_age(&self) -> Option<f64> {
        self.force_age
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
        if let Some(age) = self.force_age.filter(|&a| a > b.d2) {
            return Some(Violation::ForceAge { age, d2: b.d2 });
        }
        if let Some(r) = self.rate {
            // Outside unless the whole interval the resolution allows is inside the bounds.
            let res = self.resolution;
            if r + res > b.mu2 {
                return Some(Violation::RateAboveMu2 {
                    rate: r,
                    mu2: b.mu2,
                });
            }
            if r - res < b.mu1 {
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
        let limit = self.gap_limit();
        (gap > limit).then_some(Violation::NoSample { gap, limit })
    }

    /// The violation of a stall of the bridge itself: it did not run for `gap` seconds, more
    /// than d2 plus [`SAMPLE_GAP_MARGIN_S`].
    pub fn stall_violation(&self, gap: f64) -> Option<Violation> {
        let limit = self.gap_limit();
        (gap > limit).then_some(Violation::Stall { gap, limit })
    }

    fn gap_limit(&self) -> f64 {
        self.bounds.d2 + SAMPLE_GAP_MARGIN_S
    }

    /// Forgets everything (the vehicle restarted: its clock and commands are new).
    pub fn reset(&mut self) {
        self.history.clear();
        self.last_origin = None;
        self.rate = None;
        self.resolution = 0.0;
        self.force_age = None;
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
    #[test]
    fn a_2_hz_oscillation_is_seen_by_the_short_window_and_averaged_away_by_a_long_one() {
        // d = 150 + 48 sin(4 pi t) ms: peak rate 0.6 s/s, six times mu2.
        let d = |t: f64| 0.150 + 0.048 * (4.0 * std::f64::consts::PI * t).sin();
        let mut short = DelayMonitor::new(bounds(), RATE_WINDOW_S);
        let mut long = DelayMonitor::new(bounds(), 1.0);
        let (mut caught_at, mut long_max) = (None, 0.0f64);
        for k in 0..100 {
            let t = k as f64 * 0.02;
            short.observe(&echo(t, d(t)));
            long.observe(&echo(t, d(t)));
            if caught_at.is_none()
                && matches!(short.violation(), Some(Violation::RateAboveMu2 { .. }))
            {
                caught_at = Some(t);
            }
            if t >= 1.0 {
                long_max = long_max.max(long.rate().unwrap_or(0.0).abs());
            }
        }
        assert!(
            caught_at.is_some_and(|t| t < 0.5),
            "caught at {caught_at:?}"
        );
        assert!(
            long_max < 0.1,
            "the 1 s slope reads {long_max}: it cannot see it"
        );
    }

    #[test]
    fn the_rate_states_its_resolution() {
        let mut m = DelayMonitor::new(bounds(), RATE_WINDOW_S);
        for k in 0..20 {
            m.observe(&echo(k as f64 * 0.02, 0.05));
        }
        let res = m.rate_resolution();
        // Ten commands over 0.18 s, each delay known to 2 µs: about 3e-5 s/s.
        assert!(res > 1e-5 && res < 1e-4, "{res}");
    }

    #[test]
    fn the_age_the_held_force_reaches_is_checked_against_d2() {
        let mut m = DelayMonitor::new(bounds(), RATE_WINDOW_S);
        m.observe(&echo(1.0, 0.15));
        assert_eq!(m.force_age(), None);
        // The next command takes effect 60 ms after the first: the first one's force was
        // 1.21 - 1.0 = 210 ms old by then, though each delay alone is 150 ms.
        m.observe(&echo(1.06, 0.15));
        assert!((m.force_age().unwrap() - 0.21).abs() < 1e-6);
        assert!(matches!(m.violation(), Some(Violation::ForceAge { .. })));
    }
}
