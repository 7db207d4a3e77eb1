//! The `[vehicle]` and `[[thrusters]]` sections: Fossen's model in his notation and sign convention.

use super::error::{finite, non_negative, positive, ParamsError};
use serde::{Deserialize, Serialize};

/// Rigid body, hydrodynamic derivatives and hydrostatics of the vehicle.
///
/// Hydrodynamic derivatives follow Fossen's sign convention: added mass and damping derivatives
/// are zero or negative (`M_A = -diag(X_udot, ...)`, `D = -diag(X_u, ...) - diag(X_uu |u|, ...)`).
/// A file that gives positive magnitudes is rejected rather than silently flipped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Human-readable name.
    pub name: String,
    /// Dry mass m (kg).
    pub mass: f64,
    /// Weight W = m g (N).
    pub weight: f64,
    /// Buoyancy B (N).
    pub buoyancy: f64,
    /// Centre of gravity r_g in the body frame (m, FRD).
    pub cog: [f64; 3],
    /// Centre of buoyancy r_b in the body frame (m, FRD).
    pub cob: [f64; 3],
    /// Principal moments of inertia I_x, I_y, I_z about the body origin (kg m^2).
    pub inertia: [f64; 3],
    /// Added-mass derivatives X_udot, Y_vdot, Z_wdot (kg), K_pdot, M_qdot, N_rdot (kg m^2); <= 0.
    pub added_mass: [f64; 6],
    /// Linear damping derivatives X_u, Y_v, Z_w (N s/m), K_p, M_q, N_r (N m s/rad); <= 0.
    pub linear_damping: [f64; 6],
    /// Quadratic damping derivatives X_uu, Y_vv, Z_ww (N s^2/m^2), K_pp, M_qq, N_rr (N m s^2/rad^2); <= 0.
    pub quadratic_damping: [f64; 6],
    /// Height of the hull (m), a box centred on the centre of buoyancy: buoyancy scales with
    /// the part of it below the free surface (z = 0), so a positively buoyant vehicle floats.
    /// Absent: no free surface (the vehicle is always fully submerged).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hull_height: Option<f64>,
}

impl VehicleParams {
    pub(crate) fn validate(&self) -> Result<(), ParamsError> {
        positive("vehicle.mass", self.mass)?;
        positive("vehicle.weight", self.weight)?;
        positive("vehicle.buoyancy", self.buoyancy)?;
        for i in 0..3 {
            finite(&format!("vehicle.cog[{i}]"), self.cog[i])?;
            finite(&format!("vehicle.cob[{i}]"), self.cob[i])?;
            positive(&format!("vehicle.inertia[{i}]"), self.inertia[i])?;
        }
        if let Some(h) = self.hull_height {
            positive("vehicle.hull_height", h)?;
        }
        for (name, arr) in [
            ("added_mass", &self.added_mass),
            ("linear_damping", &self.linear_damping),
            ("quadratic_damping", &self.quadratic_damping),
        ] {
            for (i, &x) in arr.iter().enumerate() {
                let field = format!("vehicle.{name}[{i}]");
                if finite(&field, x)? > 0.0 {
                    return Err(ParamsError::invalid(
                        field,
                        format!(
                            "hydrodynamic derivatives use Fossen's sign convention (<= 0); got {x}"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// One thruster: where it is, which way it pushes, how hard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrusterParams {
    /// Position in the body frame (m, FRD).
    pub position: [f64; 3],
    /// Unit direction of the force for a positive command (FRD).
    pub direction: [f64; 3],
    /// Largest forward (positive-command) thrust (N).
    pub max_forward: f64,
    /// Largest reverse thrust, as a positive magnitude (N).
    pub max_reverse: f64,
}

impl ThrusterParams {
    pub(crate) fn validate(&self, i: usize) -> Result<(), ParamsError> {
        for k in 0..3 {
            finite(&format!("thrusters[{i}].position[{k}]"), self.position[k])?;
            finite(&format!("thrusters[{i}].direction[{k}]"), self.direction[k])?;
        }
        let n = self.direction.iter().map(|x| x * x).sum::<f64>().sqrt();
        if (n - 1.0).abs() > 1e-3 {
            return Err(ParamsError::invalid(
                format!("thrusters[{i}].direction"),
                format!("must be a unit vector, has norm {n:.4}"),
            ));
        }
        positive(&format!("thrusters[{i}].max_forward"), self.max_forward)?;
        non_negative(&format!("thrusters[{i}].max_reverse"), self.max_reverse)?;
        Ok(())
    }
}
