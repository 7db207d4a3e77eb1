//! The `[control]` and `[delay]` sections: PD gains, saturation box, Assumption 1 bounds.

use super::{finite, non_negative, positive, ParamsError};
use crate::model::VehicleModel;
use serde::{Deserialize, Serialize};

/// Gains and saturation of the PD law `tau = sat(-k e - alpha e_dot) + g_bar` on x, y, z, yaw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlParams {
    /// Proportional gains k for x, y, z (N/m) and yaw (N m/rad).
    pub kp: [f64; 4],
    /// Derivative gains alpha for x, y, z (N s/m) and yaw (N m s/rad).
    pub kd: [f64; 4],
    /// Saturation box T of the PD term in the world frame: x, y, z (N), yaw (N m). When absent,
    /// the largest box the thrusters deliver at every heading is used, scaled by
    /// `saturation_fraction`.
    #[serde(default)]
    pub saturation: Option<[f64; 4]>,
    /// Fraction of the attainable box used when `saturation` is absent (0 < f <= 1).
    #[serde(default = "default_saturation_fraction")]
    pub saturation_fraction: f64,
}

fn default_saturation_fraction() -> f64 {
    0.9
}

impl ControlParams {
    pub(crate) fn validate(&self) -> Result<(), ParamsError> {
        for i in 0..4 {
            non_negative(&format!("control.kp[{i}]"), self.kp[i])?;
            non_negative(&format!("control.kd[{i}]"), self.kd[i])?;
            if let Some(s) = self.saturation {
                positive(&format!("control.saturation[{i}]"), s[i])?;
            }
        }
        let f = positive("control.saturation_fraction", self.saturation_fraction)?;
        if f > 1.0 {
            return Err(ParamsError::invalid(
                "control.saturation_fraction",
                format!("must be <= 1, got {f}"),
            ));
        }
        Ok(())
    }

    /// The saturation box in force: the configured one, or the derived one.
    pub fn saturation_box(&self, model: &VehicleModel) -> [f64; 4] {
        self.saturation.unwrap_or_else(|| {
            let b = model.attainable_box();
            b.map(|x| x * self.saturation_fraction)
        })
    }
}

/// Bounds of the round-trip delay `d1 <= d(t) <= d2` (s) and its rate `mu1 <= d_dot <= mu2` (s/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DelayBounds {
    /// Smallest round-trip delay (s).
    pub d1: f64,
    /// Largest round-trip delay (s).
    pub d2: f64,
    /// Smallest delay rate (s/s); negative for a real link whose delay also shrinks.
    pub mu1: f64,
    /// Largest delay rate (s/s); below 1.
    pub mu2: f64,
}

impl DelayBounds {
    pub(crate) fn validate(&self) -> Result<(), ParamsError> {
        let d1 = non_negative("delay.d1", self.d1)?;
        let d2 = positive("delay.d2", self.d2)?;
        if d1 > d2 {
            return Err(ParamsError::invalid(
                "delay.d1",
                format!("must be <= d2 ({d2}), got {d1}"),
            ));
        }
        let mu1 = finite("delay.mu1", self.mu1)?;
        let mu2 = finite("delay.mu2", self.mu2)?;
        if mu1 > mu2 {
            return Err(ParamsError::invalid(
                "delay.mu1",
                format!("must be <= mu2 ({mu2}), got {mu1}"),
            ));
        }
        if mu2 >= 1.0 {
            return Err(ParamsError::invalid(
                "delay.mu2",
                format!("must be < 1, got {mu2}"),
            ));
        }
        Ok(())
    }

    /// Whether no delay can keep these bounds for ever (mu1 > 0 or mu2 < 0); see
    /// [`DelayBounds::vacuous`].
    pub fn is_vacuous(&self) -> bool {
        self.mu1 > 0.0 || self.mu2 < 0.0
    }

    /// Why no delay can keep these bounds for ever, if none can: a rate bounded away from zero
    /// (mu1 > 0 or mu2 < 0) takes d out of [d1, d2] within (d2 - d1) / |rate|, so a certificate
    /// on an unbounded horizon under these bounds assumes something no link does (vacuous).
    pub fn vacuous(&self) -> Option<String> {
        if !self.is_vacuous() {
            return None;
        }
        let (name, rate) = if self.mu1 > 0.0 {
            ("mu1", self.mu1)
        } else {
            ("mu2", self.mu2)
        };
        Some(format!(
            "{name} = {rate}: no delay keeps d_dot that far from 0 for ever (d leaves [{}, {}] s \
             within {:.0} s)",
            self.d1,
            self.d2,
            (self.d2 - self.d1) / rate.abs()
        ))
    }
}
