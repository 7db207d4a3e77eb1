//! The delayed, lossy link between vehicle and bridge, one direction at a time (pure and
//! deterministic given a seed: it never reads a clock).
//!
//! The caller owns time, simulated or wall, as seconds since an origin of its choosing: it
//! tells [`LinkDirection::schedule`] when a packet is sent and where the vehicle is, and gets
//! back when the packet arrives (no entry: lost; two: duplicated). The same model therefore
//! serves the SITL's real-time and lockstep clocks.
//!
//! One-way delay profiles ([`DelayProfile`], from a [`DelaySpec`]):
//! - `const:MS`: `d = MS`;
//! - `walk:MIN..MAX:RATE`: a reflected random walk in `[MIN, MAX]`, starting at the midpoint,
//!   piecewise linear on segments of [`WALK_SEGMENT_S`] with a slope drawn uniformly in
//!   `[-RATE, RATE]`, so `|d_dot| <= RATE` everywhere;
//! - `sine:MEAN:AMP:PERIOD`: `d = MEAN + AMP sin(2 pi t / PERIOD)`;
//! - `acoustic:PROC`: `d = |p - topside| / 1500 m/s + PROC`.
//!
//! On top of the profile, per packet: loss, delay spikes, reordering and duplication
//! ([`LinkDirectionParams`]).
//!
//! **Order.** A FIFO link never lets a packet overtake one sent earlier. The time-varying
//! profiles keep `|d_dot| < 1` (enforced when specs are parsed), so `t + d(t)` increases and
//! they cannot overtake by themselves; spikes and fast vehicle motion could, so every packet that
//! is not reordered on purpose is delivered no earlier than the previous such packet
//! (head-of-line blocking: the packets after a spike queue behind it). Only a packet picked for
//! reordering skips the queue, held back by an extra delay uniform in `(0, reorder_ms]`, and
//! may then arrive after later ones. Duplicates arrive together with their original.

use nalgebra::Vector3;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rovbridge_core::params::{DelaySpec, LinkDirectionParams, SOUND_SPEED};

/// Duration of one segment of the random walk (s): the slope is constant on each segment.
pub const WALK_SEGMENT_S: f64 = 0.1;

/// SplitMix64: decorrelates related seeds (e.g. `seed` and `seed + 1`).
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Folds `x` into `[0, width]` by reflecting at both ends (a triangle wave of period `2 width`).
fn reflect(x: f64, width: f64) -> f64 {
    if width <= 0.0 {
        return 0.0;
    }
    let r = x.rem_euclid(2.0 * width);
    if r > width {
        2.0 * width - r
    } else {
        r
    }
}

/// The reflected random walk: slope k is a pure function of (seed, k), so the walk's value at
/// any time is too; `knots` only caches the unreflected offset at the start of each segment.
#[derive(Debug, Clone)]
struct Walk {
    min: f64,
    width: f64,
    rate: f64,
    seed: u64,
    knots: Vec<f64>,
}

impl Walk {
    fn new(min_ms: f64, max_ms: f64, rate: f64, seed: u64) -> Self {
        let width = (max_ms - min_ms) * 1e-3;
        Self {
            min: min_ms * 1e-3,
            width,
            rate,
            seed: mix(seed),
            knots: vec![width / 2.0],
        }
    }

    fn slope(&self, k: usize) -> f64 {
        let mut rng = SmallRng::seed_from_u64(mix(self.seed ^ k as u64));
        rng.gen_range(-self.rate..=self.rate)
    }

    fn segment(t: f64) -> usize {
        (t.max(0.0) / WALK_SEGMENT_S).floor() as usize
    }

    /// Unreflected offset at the start of segment `k`, from the cache and beyond it.
    fn knot(&self, k: usize) -> f64 {
        let j = k.min(self.knots.len() - 1);
        let mut s = self.knots[j];
        for i in j..k {
            s += self.slope(i) * WALK_SEGMENT_S;
        }
        s
    }

    fn extend_to(&mut self, t: f64) {
        let k = Self::segment(t);
        while self.knots.len() <= k {
            let i = self.knots.len() - 1;
            let next = self.knots[i] + self.slope(i) * WALK_SEGMENT_S;
            self.knots.push(next);
        }
    }

    fn at(&self, t: f64) -> f64 {
        let t = t.max(0.0);
        let k = Self::segment(t);
        let s = self.knot(k) + self.slope(k) * (t - k as f64 * WALK_SEGMENT_S);
        self.min + reflect(s, self.width)
    }
}

/// A one-way delay profile: the delay a packet sent at `t` from position `p` sees, before
/// spikes, loss, duplication and reordering.
#[derive(Debug, Clone)]
pub struct DelayProfile {
    spec: DelaySpec,
    topside: Vector3<f64>,
    walk: Option<Walk>,
}

impl DelayProfile {
    /// The profile of `spec`; `seed` drives the random walk (other profiles ignore it). The
    /// topside transceiver starts at the origin.
    pub fn new(spec: DelaySpec, seed: u64) -> Self {
        let walk = match spec {
            DelaySpec::Walk {
                min_ms,
                max_ms,
                rate,
            } => Some(Walk::new(min_ms, max_ms, rate, seed)),
            _ => None,
        };
        Self {
            spec,
            topside: Vector3::zeros(),
            walk,
        }
    }

    /// The same profile with the topside transceiver at `topside` (m, NED) for the acoustic
    /// profile.
    pub fn with_topside(mut self, topside: Vector3<f64>) -> Self {
        self.topside = topside;
        self
    }

    /// The spec this profile realises.
    pub fn spec(&self) -> DelaySpec {
        self.spec
    }

    /// The one-way delay (s) of a packet sent at `t` (s; times before 0 count as 0 for the walk)
    /// with the vehicle at `vehicle_pos` (m, NED; only the acoustic profile uses it).
    pub fn delay_at(&self, t: f64, vehicle_pos: &Vector3<f64>) -> f64 {
        match self.spec {
            DelaySpec::Const { ms } => ms * 1e-3,
            DelaySpec::Walk { .. } => self.walk.as_ref().map_or(0.0, |w| w.at(t)),
            DelaySpec::Sine {
                mean_ms,
                amp_ms,
                period_s,
            } => (mean_ms + amp_ms * (std::f64::consts::TAU * t / period_s).sin()) * 1e-3,
            DelaySpec::Acoustic { proc_ms } => {
                (vehicle_pos - self.topside).norm() / SOUND_SPEED + proc_ms * 1e-3
            }
        }
    }

    /// Caches the random walk up to `t`, so that later queries near `t` cost O(1). Values do
    /// not change: [`DelayProfile::delay_at`] gives the same answer before and after.
    pub fn prepare(&mut self, t: f64) {
        if let Some(w) = &mut self.walk {
            w.extend_to(t);
        }
    }
}

/// What a direction has done to the packets it was given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkStats {
    /// Packets handed to [`LinkDirection::schedule`].
    pub sent: u64,
    /// Packets lost.
    pub lost: u64,
    /// Packets delivered twice.
    pub duplicated: u64,
    /// Packets held back out of the FIFO queue.
    pub reordered: u64,
    /// Packets that suffered a delay spike.
    pub spiked: u64,
}

/// One direction of the link (state: vehicle -> bridge, or command: bridge -> vehicle).
#[derive(Debug, Clone)]
pub struct LinkDirection {
    params: LinkDirectionParams,
    profile: DelayProfile,
    rng: SmallRng,
    fifo_tail: f64,
    stats: LinkStats,
}

impl LinkDirection {
    /// A direction with validated settings; `seed` fixes every random choice (loss, spikes,
    /// reordering, duplication and the random walk). Give the two directions different seeds.
    /// The topside transceiver starts at the origin (see [`LinkDirection::with_topside`]).
    pub fn new(params: &LinkDirectionParams, seed: u64) -> Self {
        Self {
            params: *params,
            profile: DelayProfile::new(params.delay, seed),
            rng: SmallRng::seed_from_u64(mix(seed.wrapping_add(1))),
            fifo_tail: f64::NEG_INFINITY,
            stats: LinkStats::default(),
        }
    }

    /// The same direction with the topside transceiver at `topside` (m, NED): then callers
    /// pass the vehicle's own position.
    pub fn with_topside(mut self, topside: Vector3<f64>) -> Self {
        self.profile = self.profile.with_topside(topside);
        self
    }

    /// The settings.
    pub fn params(&self) -> &LinkDirectionParams {
        &self.params
    }

    /// The delay profile.
    pub fn profile(&self) -> &DelayProfile {
        &self.profile
    }

    /// Counts of what happened so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Caches the delay profile up to `t` (s), so that [`LinkDirection::delay_at`] costs O(1)
    /// up to there ([`LinkDirection::schedule`] does this as it goes).
    pub fn prepare(&mut self, t: f64) {
        self.profile.prepare(t);
    }

    /// The profile's one-way delay (s) at `t` (s) with the vehicle at `vehicle_pos` (m, NED),
    /// without spikes or reordering.
    pub fn delay_at(&self, t: f64, vehicle_pos: &Vector3<f64>) -> f64 {
        self.profile.delay_at(t, vehicle_pos)
    }

    /// Sends one packet at `send_time` (s) with the vehicle at `vehicle_pos` (m, NED) and
    /// returns its delivery times (s): none if it is lost, two (equal) if it is duplicated.
    ///
    /// Call it in the order packets are sent. Every call draws the same number of random
    /// numbers, so one setting (say, loss) does not change the fate the others deal.
    pub fn schedule(&mut self, send_time: f64, vehicle_pos: &Vector3<f64>) -> Vec<f64> {
        let p = self.params;
        let [u_loss, u_spike, u_reorder, u_hold, u_dup]: [f64; 5] =
            std::array::from_fn(|_| self.rng.gen::<f64>());
        self.stats.sent += 1;
        if u_loss < p.loss {
            self.stats.lost += 1;
            return Vec::new();
        }
        self.profile.prepare(send_time);
        let mut at = send_time + self.profile.delay_at(send_time, vehicle_pos);
        if u_spike < p.spike {
            self.stats.spiked += 1;
            at += p.spike_ms * 1e-3;
        }
        if u_reorder < p.reorder {
            self.stats.reordered += 1;
            // 1 - u is in (0, 1]: every reordered packet is held back by something.
            at += (1.0 - u_hold) * p.reorder_ms * 1e-3;
        } else {
            at = at.max(self.fifo_tail);
            self.fifo_tail = at;
        }
        if u_dup < p.duplicate {
            self.stats.duplicated += 1;
            vec![at, at]
        } else {
            vec![at]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    fn direction(delay: &str) -> LinkDirectionParams {
        LinkDirectionParams {
            delay: delay.parse().unwrap(),
            loss: 0.0,
            duplicate: 0.0,
            reorder: 0.0,
            reorder_ms: 50.0,
            spike: 0.0,
            spike_ms: 0.0,
        }
    }

    const HERE: Vector3<f64> = Vector3::new(0.0, 0.0, 0.0);

    #[test]
    fn constant_sine_and_acoustic_match_their_formulas() {
        let c = LinkDirection::new(&direction("const:20"), 1);
        let s = LinkDirection::new(&direction("sine:100:40:8"), 1);
        let topside = Vector3::new(10.0, -20.0, 0.0);
        let a = LinkDirection::new(&direction("acoustic:5"), 1).with_topside(topside);
        for k in 0..200 {
            let t = k as f64 * 0.137;
            let pos = Vector3::new(t, 2.0 * t, 30.0 + t);
            assert!((c.delay_at(t, &pos) - 0.020).abs() < 1e-15);
            let sine = 0.100 + 0.040 * (TAU * t / 8.0).sin();
            assert!((s.delay_at(t, &pos) - sine).abs() < 1e-15);
            let acoustic = (pos - topside).norm() / 1500.0 + 0.005;
            assert!((a.delay_at(t, &pos) - acoustic).abs() < 1e-15);
        }
        // 1500 m away: one second plus processing.
        let a = LinkDirection::new(&direction("acoustic:5"), 1);
        assert!((a.delay_at(0.0, &Vector3::new(0.0, 900.0, 1200.0)) - 1.005).abs() < 1e-12);
    }

    #[test]
    fn walk_stays_in_bounds_respects_its_rate_and_moves() {
        let rate = 0.05;
        let mut w = LinkDirection::new(&direction("walk:20..80:0.05"), 3);
        w.prepare(600.0);
        let dt = 1e-3;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut last = w.delay_at(0.0, &HERE);
        assert!((last - 0.050).abs() < 1e-12, "starts at the midpoint");
        for k in 1..=600_000 {
            let d = w.delay_at(k as f64 * dt, &HERE);
            assert!((0.020 - 1e-12..=0.080 + 1e-12).contains(&d), "{d} at {k}");
            assert!(
                (d - last).abs() <= rate * dt * (1.0 + 1e-9),
                "rate {} at {k}",
                (d - last) / dt
            );
            lo = lo.min(d);
            hi = hi.max(d);
            last = d;
        }
        // Ten minutes of walk visit most of the range and touch both walls.
        assert!(lo < 0.022 && hi > 0.078, "walk covered only [{lo}, {hi}]");
    }

    #[test]
    fn walk_values_do_not_depend_on_query_order_or_caching() {
        let mut a = LinkDirection::new(&direction("walk:0..500:0.5"), 9);
        let b = LinkDirection::new(&direction("walk:0..500:0.5"), 9);
        let far: Vec<f64> = (0..50).map(|k| b.delay_at(k as f64 * 7.3, &HERE)).collect();
        for k in 0..5000 {
            a.schedule(k as f64 * 0.1, &HERE);
        }
        for (k, d) in far.iter().enumerate() {
            assert_eq!(a.delay_at(k as f64 * 7.3, &HERE), *d);
        }
        let other = LinkDirection::new(&direction("walk:0..500:0.5"), 10);
        assert_ne!(other.delay_at(100.0, &HERE), b.delay_at(100.0, &HERE));
    }

    #[test]
    fn time_varying_profiles_never_overtake_by_themselves() {
        for spec in ["walk:0..400:0.95", "sine:200:150:1.0"] {
            let mut link = LinkDirection::new(&direction(spec), 8);
            assert!(link.profile().spec().max_rate() < 1.0);
            link.prepare(100.0);
            let dt = 1e-3;
            let mut last = link.delay_at(0.0, &HERE);
            for k in 1..100_000 {
                let t = k as f64 * dt;
                let arrival = t + link.delay_at(t, &HERE);
                assert!(arrival > (t - dt) + last, "{spec}: overtakes at {t}");
                last = arrival - t;
            }
        }
    }

    /// Sends a packet every `period` for `n` packets; returns (send index, delivery) sorted by
    /// delivery.
    fn run(link: &mut LinkDirection, n: usize, period: f64) -> Vec<(usize, f64)> {
        let mut out: Vec<(usize, f64)> = (0..n)
            .flat_map(|i| {
                let pos = Vector3::new(0.0, 0.0, 300.0 * (i as f64 * 0.01).sin());
                link.schedule(i as f64 * period, &pos)
                    .into_iter()
                    .map(move |t| (i, t))
            })
            .collect();
        out.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        out
    }

    fn in_order(delivered: &[(usize, f64)]) -> bool {
        delivered.windows(2).all(|w| w[0].0 <= w[1].0)
    }

    #[test]
    fn fifo_order_holds_without_reordering_under_every_profile() {
        for spec in [
            "walk:0..400:0.95",
            "sine:200:150:1",
            "acoustic:2",
            "const:30",
        ] {
            let mut p = direction(spec);
            p.spike = 0.1;
            p.spike_ms = 300.0;
            p.loss = 0.1;
            p.duplicate = 0.1;
            let mut link = LinkDirection::new(&p, 5);
            let d = run(&mut link, 5000, 0.02);
            assert!(in_order(&d), "{spec} overtook itself");
            let st = link.stats();
            assert!(
                st.spiked > 300 && st.duplicated > 300 && st.lost > 300,
                "{st:?}"
            );
        }
    }

    #[test]
    fn reordering_delivers_some_packets_after_later_ones() {
        let mut p = direction("const:20");
        p.reorder = 0.1;
        p.reorder_ms = 100.0;
        let mut link = LinkDirection::new(&p, 5);
        let d = run(&mut link, 2000, 0.02);
        let overtaken = d.windows(2).filter(|w| w[0].0 > w[1].0).count();
        assert!(overtaken > 50, "only {overtaken} inversions");
        // Held back by at most reorder_ms.
        for &(i, t) in &d {
            let delay = t - i as f64 * 0.02;
            assert!((0.020 - 1e-12..=0.120 + 1e-12).contains(&delay), "{delay}");
        }
    }

    #[test]
    fn loss_and_duplication_fractions_match_their_probabilities() {
        let mut p = direction("const:10");
        p.loss = 0.1;
        p.duplicate = 0.05;
        let mut link = LinkDirection::new(&p, 11);
        let n = 10_000;
        let mut delivered = 0;
        for i in 0..n {
            let got = link.schedule(i as f64 * 0.01, &HERE);
            delivered += got.len();
            if let [a, b] = got[..] {
                assert_eq!(a, b);
            }
        }
        let st = link.stats();
        assert_eq!(st.sent, n as u64);
        // Binomial: sd = sqrt(n p (1 - p)) = 30 lost, about 21 duplicated; allow 4 sd.
        assert!((st.lost as f64 - 1000.0).abs() < 120.0, "{st:?}");
        assert!((st.duplicated as f64 - 450.0).abs() < 90.0, "{st:?}");
        assert_eq!(delivered as u64, st.sent - st.lost + st.duplicated);
    }

    #[test]
    fn same_seed_same_schedule_other_seed_other_schedule() {
        let mut p = direction("walk:10..200:0.2");
        p.loss = 0.2;
        p.reorder = 0.1;
        p.spike = 0.05;
        p.spike_ms = 80.0;
        p.duplicate = 0.05;
        let a = run(&mut LinkDirection::new(&p, 77), 3000, 0.02);
        let b = run(&mut LinkDirection::new(&p, 77), 3000, 0.02);
        let c = run(&mut LinkDirection::new(&p, 78), 3000, 0.02);
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn spikes_add_their_size_and_the_queue_waits_behind_them() {
        let mut p = direction("const:10");
        p.spike = 0.2;
        p.spike_ms = 100.0;
        let mut link = LinkDirection::new(&p, 4);
        let mut spiked = 0;
        let mut tail = f64::NEG_INFINITY;
        for i in 0..1000 {
            let t = i as f64 * 0.02;
            let before = link.stats().spiked;
            let at = link.schedule(t, &HERE)[0];
            if link.stats().spiked > before {
                spiked += 1;
                assert!((at - (t + 0.110)).abs() < 1e-12 || at == tail);
            } else {
                assert!((at - (t + 0.010)).abs() < 1e-12 || (at == tail && tail > t + 0.010));
            }
            tail = at;
        }
        assert!(spiked > 150, "{spiked}");
    }
}
