//! The round-trip delay of ArduSub's pilot input, estimated (pure).
//!
//! ArduSub's MANUAL_CONTROL carries no stamp and nothing echoes it, so the contract's exact
//! per-command echo (docs/vehicle-contract.md) is not available. What ArduSub does give, both
//! on its own clock: the `time_boot_ms` of the state messages, and the `tc1` of its TIMESYNC
//! answer (when our request reached it, `micros() * 1000`; `GCS_MAVLINK::handle_timesync`).
//! The adapter sends a TIMESYNC request in the same wake-up as each MANUAL_CONTROL. For the
//! command `j` it went with, computed from the sample stamped `s_j`, the answer's `tc1 = V_j`
//! is when that command reached ArduSub, so
//!
//! ```text
//! d_j = V_j - s_j        (both on the vehicle clock: no clock synchronisation)
//! ```
//!
//! is the age of the state command `j` flew, measured: the state's age when it was sent plus
//! the forward delay. The command `k` in force now is newer than the last `j` answered (the
//! answer needs a round trip), so the delay of `k` is estimated as `d_j`, with the worst-case
//! error
//!
//! ```text
//! e_k = m * max(s_k - s_j, d_j + 2 T) + 1 ms + 2.5 ms,    m = mu / (1 - mu)
//! ```
//!
//! **Derivation.** The certificate bounds the rate of the delay as a function of the time a
//! command is applied, `|d'(t)| <= mu`, `mu = max(|mu1|, |mu2|)` (what the rate check watches).
//! Indexed by the stamp of the sample instead, `s = t - d(t)`, so `ds/dt = 1 - d' >= 1 - mu` and
//! `|dd/ds| <= mu / (1 - mu) = m`: two commands from samples `s_j` and `s_k` differ in delay by
//! at most `m |s_k - s_j|`. `s_k - s_j` is how much older `j` is than `k`; normally it is below
//! `d_j + 2 T`, T the control period (the answer takes a round trip and the next sample up to a
//! period), and taking the larger keeps `e` from jumping by `m T` each time an answer arrives, a
//! sawtooth the rate check would read as a changing delay. A lost answer makes `s_k - s_j`, and
//! with it `e_k`, grow until the next one arrives. 1 ms is the truncation of `time_boot_ms` (the
//! stamp is up to 1 ms before the true sample time) and 2.5 ms is one ArduSub main loop (400 Hz)
//! between the input's arrival and the motor outputs. The runner's checks are given the upper
//! end, `d_j + e_k`, as the delay of `k`, so the true delay lies in `[d_j + e_k - 2 e_k,
//! d_j + e_k]`: whenever the checks pass, the true delay is within the certificate's d2.
//!
//! **What the certificate must cover.** A link whose true round trip stays below `D` is seen
//! as at most `D + 2 e(D)` (the estimate may lag a falling delay by `2 e`), and the force the
//! zero-order hold keeps for one more period is checked as up to `T` older still
//! ([`certified_d2`]): the ArduSub vehicle is certified for `D + 2 e(D) + T`, with
//! `e(D) = m (D + 2 T) + 3.5 ms` — 0.280 s for a 0.2 s link at 50 Hz with `mu = 0.1`
//! (params/bluerov2-ardusub.toml certifies 0.285 s). [`flyable_round_trip`] is the inverse: the
//! largest link round trip a certificate's d2 covers (0.134 s for the default d2 of 0.2 s).

use crate::control::Stamp;
use std::collections::VecDeque;

/// Truncation of `time_boot_ms` (s).
pub const STAMP_RESOLUTION_S: f64 = 1e-3;
/// One ArduSub main loop (s): input arrival to motor output.
pub const LOOP_S: f64 = 2.5e-3;
/// TIMESYNC requests remembered while their answers travel.
const PENDING_MAX: usize = 256;

/// The bound `m` on how fast the delay changes per second of sample time, from the
/// certificate's bound `mu1 <= d' <= mu2` per second of application time (module doc).
pub fn sample_rate_bound(mu1: f64, mu2: f64) -> f64 {
    let mu = mu1.abs().max(mu2.abs()).min(0.99);
    mu / (1.0 - mu)
}

/// The worst-case error (s) of the estimate for a true round trip `round_trip` (s), with no
/// answer lost: `m (round_trip + 2 T) + 1 ms + 2.5 ms`.
pub fn error_bound(round_trip: f64, mu1: f64, mu2: f64, period: f64) -> f64 {
    sample_rate_bound(mu1, mu2) * (round_trip + 2.0 * period) + STAMP_RESOLUTION_S + LOOP_S
}

/// The d2 (s) a certificate needs for the bridge to fly, through this estimate, a link whose
/// true round trip stays below `link_d2` (s): `D + 2 e(D) + T` (module doc).
pub fn certified_d2(link_d2: f64, mu1: f64, mu2: f64, period: f64) -> f64 {
    link_d2 + 2.0 * error_bound(link_d2, mu1, mu2, period) + period
}

/// The largest true link round trip (s) a certificate's `d2` covers through this estimate: the
/// inverse of [`certified_d2`] (0 when even a zero delay is not covered).
pub fn flyable_round_trip(d2: f64, mu1: f64, mu2: f64, period: f64) -> f64 {
    let m = sample_rate_bound(mu1, mu2);
    let fixed = 2.0 * (2.0 * m * period + STAMP_RESOLUTION_S + LOOP_S) + period;
    ((d2 - fixed) / (1.0 + 2.0 * m)).max(0.0)
}

/// The estimate for one command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The measured round trip of the newest answered command (s): `V_j - s_j`.
    pub measured: f64,
    /// The worst-case error of taking it for this command (s).
    pub error: f64,
}

impl Estimate {
    /// The upper end of the estimate (s), what the checks use.
    pub fn upper(&self) -> f64 {
        self.measured + self.error
    }
}

/// TIMESYNC requests out, their answers in, the estimate for each command.
#[derive(Debug, Clone)]
pub struct DelayEstimator {
    /// `m`: the delay's rate bound per second of sample time.
    m: f64,
    /// The control period T (s).
    period: f64,
    /// (ts1 we sent in ns, the stamp of the sample its command answered).
    pending: VecDeque<(i64, Stamp)>,
    /// The newest answered command: its sample's stamp and its round trip (s).
    last: Option<(Stamp, f64)>,
}

impl DelayEstimator {
    /// An estimator for a delay whose rate is within `[mu1, mu2]`, commands every `period` s.
    pub fn new(mu1: f64, mu2: f64, period: f64) -> Self {
        Self {
            m: sample_rate_bound(mu1, mu2),
            period,
            pending: VecDeque::new(),
            last: None,
        }
    }

    /// A TIMESYNC request with `ts1` (ns) goes out with the command computed from `origin`.
    pub fn sent(&mut self, ts1: i64, origin: Stamp) {
        if self.pending.len() >= PENDING_MAX {
            self.pending.pop_front();
        }
        self.pending.push_back((ts1, origin));
    }

    /// ArduSub's answer: `ts1` ours, `tc1` when it arrived (ns, vehicle clock). Answers we did
    /// not ask for, or older than the newest answered, are ignored.
    pub fn answered(&mut self, ts1: i64, tc1: i64) {
        let Some(i) = self.pending.iter().position(|(t, _)| *t == ts1) else {
            return;
        };
        let (_, origin) = self.pending[i];
        // Everything sent before it is now answered or lost.
        self.pending.drain(..=i);
        let d = tc1 as f64 * 1e-9 - origin.as_secs_f64();
        if !(0.0..60.0).contains(&d) {
            return;
        }
        if self.last.is_none_or(|(o, _)| origin > o) {
            self.last = Some((origin, d));
        }
    }

    /// The estimate for a command computed from the sample stamped `origin`, once a round trip
    /// was measured.
    pub fn estimate(&self, origin: Stamp) -> Option<Estimate> {
        let (o, d) = self.last?;
        let staleness = origin.secs_since(o).max(d + 2.0 * self.period);
        Some(Estimate {
            measured: d,
            error: self.m * staleness + STAMP_RESOLUTION_S + LOOP_S,
        })
    }

    /// Forgets everything (the vehicle restarted).
    pub fn reset(&mut self) {
        self.pending.clear();
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_answer_measures_the_round_trip_of_its_command_on_the_vehicle_clock() {
        let mut e = DelayEstimator::new(-0.1, 0.1, 0.02);
        assert!(e.estimate(Stamp(1_000_000)).is_none());
        // Command from the sample of 1.000 s, sent with ts1 = 77 (our clock, any origin);
        // it reached the vehicle at 1.120 s.
        e.sent(77, Stamp(1_000_000));
        e.sent(78, Stamp(1_020_000));
        e.answered(77, 1_120_000_000);
        let est = e.estimate(Stamp(1_140_000)).unwrap();
        assert!((est.measured - 0.120).abs() < 1e-12);
        // 0.1 / 0.9 x max(0.14 s, 0.12 + 2 x 0.02 s) + 1 ms + 2.5 ms.
        let m = 0.1 / 0.9;
        assert!((est.error - (m * 0.16 + 0.0035)).abs() < 1e-12);
        assert!((est.upper() - (0.12 + m * 0.16 + 0.0035)).abs() < 1e-12);
        // Older still: the staleness itself counts.
        let late = e.estimate(Stamp(1_300_000)).unwrap();
        assert!((late.error - (m * 0.3 + 0.0035)).abs() < 1e-12);
        // An answer we never asked for, or a repeat, changes nothing.
        e.answered(5, 9_000_000_000);
        e.answered(77, 9_000_000_000);
        assert_eq!(e.estimate(Stamp(1_140_000)), Some(est));
        // A newer answer replaces it.
        e.answered(78, 1_150_000_000);
        let est = e.estimate(Stamp(1_140_000)).unwrap();
        assert!((est.measured - 0.130).abs() < 1e-12);
    }

    #[test]
    fn the_error_bound_covers_a_delay_changing_at_the_largest_rate() {
        // The delay grows at mu = 0.1 s/s: command j (sample at 2 s) took 100 ms, command k
        // (sample at 2.3 s) takes 130 ms. The estimate for k is 100 ms +- e.
        let mut e = DelayEstimator::new(-0.05, 0.1, 0.02);
        e.sent(1, Stamp(2_000_000));
        e.answered(1, 2_100_000_000);
        let est = e.estimate(Stamp(2_300_000)).unwrap();
        let truth = 0.130;
        assert!((est.measured - truth).abs() <= est.error);
        assert!(est.upper() >= truth);
    }

    #[test]
    fn the_bound_uses_the_rate_per_second_of_sample_time() {
        // d' = 0.1 per second of application time: the delay of command k, applied at
        // t_k = s_k + d_k, is d_j + 0.1 (t_k - t_j). Solving, d_k - d_j = 0.1 / 0.9 (s_k - s_j):
        // 11 % more than 0.1 (s_k - s_j), which the old bound (mu itself) missed. A second of
        // lost answers (s_k - s_j = 1 s) makes that 11 ms, more than the 3.5 ms of slack.
        let (s_j, d_j, s_k): (f64, f64, f64) = (2.0, 0.1, 3.0);
        let d_k = d_j + 0.1 * (s_k - s_j) / 0.9;
        let t_j = s_j + d_j;
        assert!((d_k - d_j - 0.1 * ((s_k + d_k) - t_j)).abs() < 1e-12);
        let mut e = DelayEstimator::new(-0.1, 0.1, 0.02);
        e.sent(1, Stamp(2_000_000));
        e.answered(1, 2_100_000_000);
        let est = e.estimate(Stamp(3_000_000)).unwrap();
        assert!(est.upper() >= d_k, "{} < {d_k}", est.upper());
        assert!(d_j + 0.1 * (s_k - s_j) < d_k);
    }

    #[test]
    fn certified_d2_covers_the_link_and_inverts() {
        // A 0.2 s link at 50 Hz, mu = 0.1: e = 0.1/0.9 x 0.24 + 3.5 ms = 30.2 ms;
        // d2 = 0.2 + 2 x 30.2 ms + 20 ms = 280.3 ms.
        let e = error_bound(0.2, -0.1, 0.1, 0.02);
        assert!((e - (0.24 / 9.0 + 0.0035)).abs() < 1e-12);
        let d2 = certified_d2(0.2, -0.1, 0.1, 0.02);
        assert!((d2 - (0.22 + 2.0 * e)).abs() < 1e-12);
        assert!((flyable_round_trip(d2, -0.1, 0.1, 0.02) - 0.2).abs() < 1e-12);
        // The default d2 of 0.2 s covers a 134 ms link; params/bluerov2-ardusub.toml's 0.285 s
        // covers 0.2 s.
        assert!((flyable_round_trip(0.2, -0.1, 0.1, 0.02) - 0.1343).abs() < 1e-4);
        assert!(flyable_round_trip(0.285, -0.1, 0.1, 0.02) >= 0.2);
        assert_eq!(flyable_round_trip(0.01, -0.1, 0.1, 0.02), 0.0);
    }
}
