//! The `[certificate]` section: which formulation decides targets, how the plant bounds are
//! widened, and explicit per-axis plant bounds for files with no physical vehicle behind them.

use super::{finite, non_negative, positive, ParamsError, AXIS_NAMES};
use serde::{Deserialize, Serialize};

/// Which certificate decides targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// The sound Lur'e-Postnikov/descriptor certificate (global for a BlueROV2-sized axis).
    Global,
    /// The paper's Theorem 1, as reconstructed.
    Theorem1,
}

impl Formulation {
    /// The name used in files, on the command line and in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Global => "global",
            Self::Theorem1 => "theorem1",
        }
    }
}

impl std::fmt::Display for Formulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Formulation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "global" => Ok(Self::Global),
            "theorem1" => Ok(Self::Theorem1),
            other => Err(format!(
                "unknown formulation `{other}` (expected global or theorem1)"
            )),
        }
    }
}

/// Explicit per-axis plant bounds (x, y, z, yaw), used as given (not widened by
/// `plant_margin`). Any field left out is derived from the vehicle model.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantOverride {
    /// Inertia range `[m1, m2]` per axis (kg; kg m^2 for yaw).
    #[serde(default)]
    pub mass: Option<[[f64; 2]; 4]>,
    /// Linear damping range `[lambda_1, lambda_2]` per axis (N s/m; N m s/rad).
    #[serde(default)]
    pub damping_linear: Option<[[f64; 2]; 4]>,
    /// Quadratic damping range `[c_1, c_2]` per axis (N s^2/m^2; N m s^2/rad^2); zero for none.
    #[serde(default)]
    pub damping_quadratic: Option<[[f64; 2]; 4]>,
    /// Saturation level T per axis (N; N m) the certificate assumes.
    #[serde(default)]
    pub saturation: Option<[f64; 4]>,
    /// Largest speed per axis the certificate must cover (m/s; rad/s). Default: `speed_factor`
    /// times the terminal speed.
    #[serde(default)]
    pub speed_bound: Option<[f64; 4]>,
}

/// Certificate settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CertificateParams {
    /// Formulation that decides targets.
    pub formulation: Formulation,
    /// Relative widening of the plant's mass and damping bounds (0.1 = +-10 %).
    pub plant_margin: f64,
    /// The speed each axis must be certified for, as a multiple (>= 1) of its terminal speed
    /// under the saturated force (the vehicle cannot reach more than 1x on its own thrust).
    pub speed_factor: f64,
    /// Virtual saturation slopes beta_i of the `global` formulation (psi_i = sat(k e + beta_i v)).
    pub virtual_slopes: Vec<f64>,
    /// The dissipation the `global` formulation must prove: V_dot <= -eps v^2.
    pub dissipation: f64,
    /// Explicit per-axis plant bounds (e.g. the paper's normalised case).
    pub plant: PlantOverride,
    /// Whether targets also need the coupled x-y-yaw certificate (the coupled certificate).
    pub coupled: CoupledMode,
}

/// What the coupled x-y-yaw certificate does for target acceptance.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CoupledMode {
    /// Not solved at start-up; `rovbridge certify --coupled` still reports it.
    #[default]
    Off,
    /// Solved with the per-axis certificate; every position target is refused unless it is
    /// certified and the vehicle's kinetic energy and yaw rate are within its bounds.
    Require,
}

impl Default for CertificateParams {
    fn default() -> Self {
        Self {
            formulation: Formulation::Global,
            plant_margin: 0.1,
            speed_factor: 2.0,
            virtual_slopes: vec![0.0],
            dissipation: 1e-3,
            plant: PlantOverride::default(),
            coupled: CoupledMode::Off,
        }
    }
}

impl CertificateParams {
    pub(crate) fn validate(&self) -> Result<(), ParamsError> {
        let m = non_negative("certificate.plant_margin", self.plant_margin)?;
        if m >= 1.0 {
            return Err(ParamsError::invalid(
                "certificate.plant_margin",
                format!("must be < 1, got {m}"),
            ));
        }
        let s = positive("certificate.speed_factor", self.speed_factor)?;
        if s < 1.0 {
            return Err(ParamsError::invalid(
                "certificate.speed_factor",
                format!("must be >= 1 (the vehicle reaches its terminal speed), got {s}"),
            ));
        }
        if self.virtual_slopes.len() > 4 {
            return Err(ParamsError::invalid(
                "certificate.virtual_slopes",
                format!("at most 4 slopes, got {}", self.virtual_slopes.len()),
            ));
        }
        for (i, &b) in self.virtual_slopes.iter().enumerate() {
            non_negative(&format!("certificate.virtual_slopes[{i}]"), b)?;
        }
        positive("certificate.dissipation", self.dissipation)?;
        let p = &self.plant;
        let ranges = [
            ("mass", p.mass, true),
            ("damping_linear", p.damping_linear, true),
            ("damping_quadratic", p.damping_quadratic, false),
        ];
        for (name, r, strictly) in ranges {
            let Some(r) = r else { continue };
            for (i, [lo, hi]) in r.iter().enumerate() {
                let field = format!("certificate.plant.{name}[{i}]");
                let lo = if strictly {
                    positive(&field, *lo)?
                } else {
                    non_negative(&field, *lo)?
                };
                if finite(&field, *hi)? < lo {
                    return Err(ParamsError::invalid(
                        field,
                        format!(
                            "{} range must be [low, high], got [{lo}, {hi}]",
                            AXIS_NAMES[i]
                        ),
                    ));
                }
            }
        }
        for (name, arr) in [("saturation", p.saturation), ("speed_bound", p.speed_bound)] {
            if let Some(a) = arr {
                for (i, &x) in a.iter().enumerate() {
                    positive(&format!("certificate.plant.{name}[{i}]"), x)?;
                }
            }
        }
        Ok(())
    }

    /// An explicit certificate saturation must be the controller's: a certificate of one
    /// saturation says nothing about a controller that saturates at another.
    pub(crate) fn check_saturation(&self, control: &[f64; 4]) -> Result<(), ParamsError> {
        let Some(cert) = self.plant.saturation else {
            return Ok(());
        };
        for (i, (c, k)) in cert.iter().zip(control).enumerate() {
            if c != k {
                return Err(ParamsError::invalid(
                    format!("certificate.plant.saturation[{i}]"),
                    format!(
                        "{} saturation {c} differs from control.saturation[{i}] = {k}: the \
                         certificate must assume the saturation the controller applies",
                        AXIS_NAMES[i]
                    ),
                ));
            }
        }
        Ok(())
    }
}
