//! How a parameter's value converts between MAVLink's number (`f64` here, `f32` on the wire)
//! and the type of its TOML field, and which MAVLink type announces it. One impl per field
//! type, so the table needs only the field's path.

use crate::params::{ButtonFunction, FailsafeAction, Params, ParamsError, PilotInputAction};
use mavlink::dialects::common::MavParamType;

/// A field type the registry can bind a parameter to.
pub(super) trait Field {
    /// The MAVLink type of the parameter.
    const KIND: MavParamType;
    /// The value as MAVLink sends it.
    fn read(&self) -> f64;
    /// Sets the value from MAVLink's number, or says why not, naming `field` (dotted path).
    fn write(&mut self, v: f64, field: &str) -> Result<(), ParamsError>;
}

/// The MAVLink type of the field an accessor reaches (for the table's `kind`).
pub(super) const fn kind_of<F: Field>(_: fn(&Params) -> &F) -> MavParamType {
    F::KIND
}

/// An integer in `lo..=hi`, or why not.
fn integer(field: &str, v: f64, lo: u8, hi: u8) -> Result<u8, ParamsError> {
    if v.fract() != 0.0 || !(f64::from(lo)..=f64::from(hi)).contains(&v) {
        return Err(ParamsError::invalid(
            field,
            format!("must be an integer {lo}..{hi}, got {v}"),
        ));
    }
    Ok(v as u8)
}

impl Field for f64 {
    const KIND: MavParamType = MavParamType::MAV_PARAM_TYPE_REAL32;
    fn read(&self) -> f64 {
        *self
    }
    /// Any number: the section's validation (run on the whole file after) bounds it.
    fn write(&mut self, v: f64, _field: &str) -> Result<(), ParamsError> {
        *self = v;
        Ok(())
    }
}

/// A failsafe action by its ArduPilot code (0 off, 1 warn, 2 disarm, 3 hold, 4 surface).
impl Field for FailsafeAction {
    const KIND: MavParamType = MavParamType::MAV_PARAM_TYPE_INT8;
    fn read(&self) -> f64 {
        f64::from(self.code())
    }
    fn write(&mut self, v: f64, field: &str) -> Result<(), ParamsError> {
        let bad = || ParamsError::invalid(field, format!("must be 0..4, got {v}"));
        let code = integer(field, v, 0, u8::MAX).map_err(|_| bad())?;
        *self = FailsafeAction::from_code(code).ok_or_else(bad)?;
        Ok(())
    }
}

/// FS_PILOT_INPUT by ArduSub's code (0 disabled, 1 warn only, 2 disarm).
impl Field for PilotInputAction {
    const KIND: MavParamType = MavParamType::MAV_PARAM_TYPE_INT8;
    fn read(&self) -> f64 {
        f64::from(self.code())
    }
    fn write(&mut self, v: f64, field: &str) -> Result<(), ParamsError> {
        let bad = || ParamsError::invalid(field, format!("must be 0..2, got {v}"));
        let code = integer(field, v, 0, u8::MAX).map_err(|_| bad())?;
        *self = PilotInputAction::from_code(code).ok_or_else(bad)?;
        Ok(())
    }
}

/// A joystick button function by ArduSub's number (BTNn_FUNCTION / BTNn_SFUNCTION are AP_Int8;
/// the numbers ArduSub does not define are refused, as QGC's enum of them offers none).
impl Field for ButtonFunction {
    const KIND: MavParamType = MavParamType::MAV_PARAM_TYPE_INT8;
    fn read(&self) -> f64 {
        f64::from(self.code())
    }
    fn write(&mut self, v: f64, field: &str) -> Result<(), ParamsError> {
        let bad = || {
            ParamsError::invalid(
                field,
                format!("{v} is not an ArduSub button function (AP_JSButton.h)"),
            )
        };
        let code = integer(field, v, 0, u8::MAX).map_err(|_| bad())?;
        *self = ButtonFunction::from_code(code).ok_or_else(bad)?;
        Ok(())
    }
}

/// A MAVLink system id (1..255; 0 is broadcast), announced as INT16 as ArduPilot's SYSID_*.
impl Field for u8 {
    const KIND: MavParamType = MavParamType::MAV_PARAM_TYPE_INT16;
    fn read(&self) -> f64 {
        f64::from(*self)
    }
    fn write(&mut self, v: f64, field: &str) -> Result<(), ParamsError> {
        *self = integer(field, v, 1, u8::MAX)?;
        Ok(())
    }
}

/// A switch: 0 or 1.
impl Field for bool {
    const KIND: MavParamType = MavParamType::MAV_PARAM_TYPE_INT8;
    fn read(&self) -> f64 {
        f64::from(u8::from(*self))
    }
    fn write(&mut self, v: f64, field: &str) -> Result<(), ParamsError> {
        *self = integer(field, v, 0, 1)? == 1;
        Ok(())
    }
}

/// The saturation box `[control].saturation`, per axis. A file may leave it out, and then the
/// box is derived from the vehicle model: reading shows the derived value; writing one axis
/// fixes the whole box at the derived values with that axis changed.
pub(super) mod saturation {
    use super::*;
    use crate::model::VehicleModel;

    /// Saturation limits are REAL32 (N, N m).
    pub const KIND: MavParamType = MavParamType::MAV_PARAM_TYPE_REAL32;

    fn in_force(p: &Params) -> Result<[f64; 4], ParamsError> {
        match p.control.saturation {
            Some(s) => Ok(s),
            None => {
                let m = VehicleModel::new(&p.vehicle, &p.thrusters)?;
                Ok(p.control.saturation_box(&m))
            }
        }
    }

    /// The limit on `axis` (NaN if the model cannot be built).
    pub fn get(p: &Params, axis: usize) -> f64 {
        in_force(p).map(|s| s[axis]).unwrap_or(f64::NAN)
    }

    /// Sets the limit on `axis`.
    pub fn set(p: &mut Params, axis: usize, v: f64) -> Result<(), ParamsError> {
        let mut s = in_force(p)?;
        s[axis] = v;
        p.control.saturation = Some(s);
        Ok(())
    }
}
