//! Margins by bisection: per axis, the largest d2, the smallest m1 and the largest initial speed
//! that still certify, everything else held at the params file's values.
//!
//! Rule (the Python cross-check implements the same): grow the upper end by doubling from the
//! nominal value until the LMIs fail (at most [`MAX_DOUBLINGS`] times; the margin is then
//! reported as "at least" that value), then bisect to a relative width of [`REL_TOL`]. m1 is
//! bisected on (0, m1] down to `m1 * 2^-MAX_DOUBLINGS`. A margin is None when the nominal
//! problem does not certify, or (speed) when the damping does not depend on speed.

use super::{certify_axis, AxisPlant, CertificateParams, Formulation};
use crate::params::DelayBounds;
use serde::{Deserialize, Serialize};

/// Relative width at which a bisection stops.
pub const REL_TOL: f64 = 1e-3;
/// Largest number of doublings (or halvings) explored.
pub const MAX_DOUBLINGS: u32 = 10;

/// One margin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Margin {
    /// The last value that certified.
    pub value: f64,
    /// Whether the search stopped at its range limit (the true margin is beyond `value`).
    pub at_limit: bool,
}

/// Margins of one axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisMargins {
    /// Axis name.
    pub axis: String,
    /// Largest d2 (s).
    pub d2_max: Option<Margin>,
    /// Smallest m1.
    pub m1_min: Option<Margin>,
    /// Largest initial speed.
    pub speed_max: Option<Margin>,
    /// SDP solves used.
    pub solves: usize,
    /// Wall time (ms).
    pub solve_ms: f64,
}

impl AxisMargins {
    /// No margin found yet for `axis`, nothing solved.
    pub(super) fn none(axis: &str) -> Self {
        Self {
            axis: axis.to_string(),
            d2_max: None,
            m1_min: None,
            speed_max: None,
            solves: 0,
            solve_ms: 0.0,
        }
    }
}

/// Searches `ok(x)` for the last true value going up from `nominal` (or down, `up = false`).
pub(super) fn search(
    nominal: f64,
    up: bool,
    solves: &mut usize,
    mut ok: impl FnMut(f64) -> bool,
) -> Margin {
    let factor: f64 = if up { 2.0 } else { 0.5 };
    let mut good = nominal;
    let mut bad = None;
    for _ in 0..MAX_DOUBLINGS {
        let x = good * factor;
        *solves += 1;
        if ok(x) {
            good = x;
        } else {
            bad = Some(x);
            break;
        }
    }
    let Some(mut bad) = bad else {
        return Margin {
            value: good,
            at_limit: true,
        };
    };
    while (bad - good).abs() > REL_TOL * good.abs() {
        let mid = 0.5 * (good + bad);
        *solves += 1;
        if ok(mid) {
            good = mid;
        } else {
            bad = mid;
        }
    }
    Margin {
        value: good,
        at_limit: false,
    }
}

/// Computes the three margins of one axis.
pub fn axis_margins(
    plant: &AxisPlant,
    delay: &DelayBounds,
    cp: &CertificateParams,
    formulation: Formulation,
) -> AxisMargins {
    let start = std::time::Instant::now();
    let mut solves = 1;
    let certifies = |p: &AxisPlant, d: &DelayBounds| certify_axis(p, d, cp, formulation).certified;
    let mut out = AxisMargins::none(&plant.axis);
    if certifies(plant, delay) {
        out.d2_max = Some(search(delay.d2, true, &mut solves, |d2| {
            let d = DelayBounds { d2, ..*delay };
            certifies(plant, &d)
        }));
        out.m1_min = Some(search(plant.mass[0], false, &mut solves, |m1| {
            let mut p = plant.clone();
            p.mass[0] = m1;
            certifies(&p, delay)
        }));
        if let Some(v) = plant.speed_bound {
            out.speed_max = Some(search(v, true, &mut solves, |v| {
                let p = plant.clone().with_speed(Some(v));
                certifies(&p, delay)
            }));
        }
    }
    out.solves = solves;
    out.solve_ms = start.elapsed().as_secs_f64() * 1e3;
    out
}

/// Margins of every axis, the axes searched side by side (each search is a chain of dependent
/// solves, the axes are independent).
pub fn margins(
    plants: &[AxisPlant],
    delay: &DelayBounds,
    cp: &CertificateParams,
    formulation: Formulation,
) -> Vec<AxisMargins> {
    std::thread::scope(|scope| {
        let searches: Vec<_> = plants
            .iter()
            .map(|p| scope.spawn(move || axis_margins(p, delay, cp, formulation)))
            .collect();
        searches
            .into_iter()
            .map(|s| s.join().expect("a margin search panicked"))
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn search_finds_a_threshold_within_tolerance() {
        let mut n = 0;
        let m = search(1.0, true, &mut n, |x| x <= 3.7);
        assert!(!m.at_limit && m.value <= 3.7 && m.value > 3.7 * (1.0 - 2.0 * REL_TOL));
        let m = search(1.0, false, &mut n, |x| x >= 0.3);
        assert!(!m.at_limit && m.value >= 0.3 && m.value < 0.3 * (1.0 + 2.0 * REL_TOL));
        let m = search(1.0, true, &mut n, |_| true);
        assert!(m.at_limit && m.value == 1024.0);
    }
}
