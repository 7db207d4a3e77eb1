//! Plant corners for a sweep (`--plant-corners`): the simulated plant at the ends of the ranges
//! the certificate claims for it, so that a plan is flown against the plants the bridge says it
//! is safe for, not only the nominal one (pure).
//!
//! The certificate's per-axis ranges ([`axis_plants`]) bound each world axis's inertia (rigid
//! body plus added mass) and its linear and quadratic damping. A corner scales the simulated
//! vehicle's whole inertia (mass, rotational inertia, added mass) by one factor and its whole
//! damping (linear and quadratic) by another, each factor the smallest or the largest that keeps
//! every certified axis inside its range: with the default `plant_margin` of 10 % the four corners
//! are inertia and damping times 0.9 and 1.1 (as the falsification flies them,
//! tests/falsification.rs). Weight, buoyancy and the thrusters stay: the bridge flies its
//! nominal model against a plant that is heavier or lighter, stiffer or freer in the water.

use crate::axis::Axis;
use crate::certificate::bounds::axis_plants;
use crate::params::Params;
use serde::Serialize;

/// One plant corner: the factors on the simulated vehicle's inertia and damping.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlantCorner {
    /// Factor on mass, rotational inertia and added mass.
    pub inertia: f64,
    /// Factor on linear and quadratic damping.
    pub damping: f64,
}

impl PlantCorner {
    /// The nominal plant.
    pub const NOMINAL: Self = Self {
        inertia: 1.0,
        damping: 1.0,
    };

    /// In words, for reports.
    pub fn name(&self) -> String {
        format!("inertia x{:.3}, damping x{:.3}", self.inertia, self.damping)
    }

    /// `params` with the vehicle at this corner.
    pub fn apply(&self, params: &Params) -> Params {
        let mut p = params.clone();
        let v = &mut p.vehicle;
        v.mass *= self.inertia;
        v.inertia.iter_mut().for_each(|x| *x *= self.inertia);
        v.added_mass.iter_mut().for_each(|x| *x *= self.inertia);
        v.linear_damping.iter_mut().for_each(|x| *x *= self.damping);
        v.quadratic_damping
            .iter_mut()
            .for_each(|x| *x *= self.damping);
        p
    }
}

/// The four corners of `params`'s certified plant ranges: (lightest, heaviest) inertia times
/// (weakest, strongest) damping.
pub fn corners(params: &Params) -> Result<Vec<PlantCorner>, String> {
    let model = params.model().map_err(|e| e.to_string())?;
    let plants = axis_plants(params).map_err(|e| e.to_string())?;
    let inertia = model.axis_inertia();
    let damping = model.axis_damping();
    let mut m = Factors::default();
    let mut d = Factors::default();
    for (axis, plant) in Axis::ALL.iter().zip(&plants) {
        if !plant.actuated {
            continue;
        }
        for &j in model.body_axes_of(*axis) {
            m.fit(inertia[j], plant.mass);
            d.fit(damping[j].0, plant.damping_linear);
            d.fit(damping[j].1, plant.damping_quadratic);
        }
    }
    let (m, d) = (m.range()?, d.range()?);
    Ok(m.iter()
        .flat_map(|&inertia| {
            d.iter()
                .map(move |&damping| PlantCorner { inertia, damping })
        })
        .collect())
}

/// The range of a factor that keeps every nominal value inside its certified range.
#[derive(Debug)]
struct Factors {
    lo: f64,
    hi: f64,
}

impl Default for Factors {
    fn default() -> Self {
        Self {
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
        }
    }
}

impl Factors {
    /// The nominal `value` must stay in `[lo, hi]` once scaled.
    fn fit(&mut self, value: f64, [lo, hi]: [f64; 2]) {
        let value = value.abs();
        if value > 0.0 {
            self.lo = self.lo.max(lo / value);
            self.hi = self.hi.min(hi / value);
        }
    }

    fn range(&self) -> Result<[f64; 2], String> {
        if self.lo.is_finite() && self.hi.is_finite() && 0.0 < self.lo && self.lo <= self.hi {
            Ok([self.lo, self.hi])
        } else {
            Err(format!(
                "no plant corner inside the certificate's ranges (factors {:.3}..{:.3})",
                self.lo, self.hi
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> Params {
        Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap()
    }

    #[test]
    fn the_default_margin_gives_ten_percent_corners_inside_every_range() {
        let p = params();
        let c = corners(&p).unwrap();
        assert_eq!(c.len(), 4);
        for k in &c {
            assert!((k.inertia - 1.0).abs() > 0.09 && (k.inertia - 1.0).abs() < 0.1 + 1e-9);
            assert!((k.damping - 1.0).abs() > 0.09 && (k.damping - 1.0).abs() < 0.1 + 1e-9);
        }
        let ranges = axis_plants(&p).unwrap();
        for k in &c {
            let model = k.apply(&p).model().unwrap();
            let (inertia, damping) = (model.axis_inertia(), model.axis_damping());
            for (i, r) in ranges.iter().enumerate().filter(|(_, r)| r.actuated) {
                let eps = 1e-9;
                assert!(
                    inertia[i] >= r.mass[0] - eps && inertia[i] <= r.mass[1] + eps,
                    "{k:?} axis {i}: {} not in {:?}",
                    inertia[i],
                    r.mass
                );
                let (l, q) = damping[i];
                assert!(l >= r.damping_linear[0] - eps && l <= r.damping_linear[1] + eps);
                assert!(q >= r.damping_quadratic[0] - eps && q <= r.damping_quadratic[1] + eps);
            }
        }
        // Weight and buoyancy stay.
        let h = c[3].apply(&p);
        assert_eq!(
            (h.vehicle.weight, h.vehicle.buoyancy),
            (p.vehicle.weight, p.vehicle.buoyancy)
        );
    }
}
