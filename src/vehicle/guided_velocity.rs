//! GUIDED velocity and yaw-rate targets, as ArduSub takes them (`ArduSub/GCS_MAVLink_Sub.cpp`,
//! SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT): velocity only (the setpoint moves from the
//! target in force), position and velocity (from that position), or a position with a yaw rate;
//! acceleration is not flown. Body frames rotate the velocity by the heading. A velocity or
//! yaw rate above the certified speed bounds is refused with the figures. The target is flown
//! as a moving setpoint (`motion`), every step through the acceptance point; renewed targets
//! change its rate, and one that stops arriving stops after ArduSub's 3 s.

#![allow(deprecated)]

use super::motion::{check_speeds, Motion, Moving, YawMotion};
use super::Vehicle;
use crate::control::Target;
use mavlink::dialects::common::{
    MavFrame, PositionTargetTypemask as T, SET_POSITION_TARGET_GLOBAL_INT_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use nalgebra::Vector3;

/// Which fields of a position-target type mask are used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MaskUse {
    /// x, y, z.
    pub position: bool,
    /// vx, vy, vz.
    pub velocity: bool,
    /// yaw.
    pub yaw: bool,
    /// yaw_rate.
    pub yaw_rate: bool,
}

/// Reads a type mask: positions and velocities all three or none, accelerations not at all.
pub fn read_mask(mask: T) -> Result<MaskUse, String> {
    let all_or_none = |bits: [T; 3], what: &str| -> Result<bool, String> {
        match bits.iter().filter(|b| mask.contains(**b)).count() {
            0 => Ok(true),
            3 => Ok(false),
            _ => Err(format!(
                "type_mask 0x{:04X}: {what} must all be given",
                mask.bits()
            )),
        }
    };
    let position = all_or_none(
        [
            T::POSITION_TARGET_TYPEMASK_X_IGNORE,
            T::POSITION_TARGET_TYPEMASK_Y_IGNORE,
            T::POSITION_TARGET_TYPEMASK_Z_IGNORE,
        ],
        "x, y and z",
    )?;
    let velocity = all_or_none(
        [
            T::POSITION_TARGET_TYPEMASK_VX_IGNORE,
            T::POSITION_TARGET_TYPEMASK_VY_IGNORE,
            T::POSITION_TARGET_TYPEMASK_VZ_IGNORE,
        ],
        "vx, vy and vz",
    )?;
    let acc = T::POSITION_TARGET_TYPEMASK_AX_IGNORE
        | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
        | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE;
    if !mask.contains(acc) {
        return Err(format!(
            "type_mask 0x{:04X}: acceleration targets unsupported",
            mask.bits()
        ));
    }
    if !position && !velocity {
        return Err(format!(
            "type_mask 0x{:04X}: neither position nor velocity given",
            mask.bits()
        ));
    }
    Ok(MaskUse {
        position,
        velocity,
        yaw: !mask.contains(T::POSITION_TARGET_TYPEMASK_YAW_IGNORE),
        yaw_rate: !mask.contains(T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE),
    })
}

/// Whether a target moves (a velocity, or a yaw rate that is not 0 with no yaw): flown here,
/// not as a position target.
pub fn is_moving(mask: T, yaw_rate: f32) -> bool {
    read_mask(mask).is_ok_and(|u| u.velocity || (u.yaw_rate && !u.yaw && yaw_rate != 0.0))
}

/// The mask with only the position and yaw used, to read the start of a moving target with the
/// position-target reader.
fn position_part(mask: T) -> T {
    mask | T::POSITION_TARGET_TYPEMASK_VX_IGNORE
        | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
        | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE
        | T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
}

/// The yaw's motion: a yaw given wins over a yaw rate (ArduSub's auto-yaw), else the rate.
fn yaw_motion(u: &MaskUse, yaw: Option<f64>, yaw_rate: f32) -> Result<YawMotion, String> {
    if u.yaw {
        return yaw
            .filter(|y| y.is_finite())
            .map(YawMotion::Angle)
            .ok_or_else(|| "target has a NaN or infinite field".into());
    }
    if u.yaw_rate {
        if !yaw_rate.is_finite() {
            return Err("target has a NaN or infinite field".into());
        }
        return Ok(YawMotion::Rate(f64::from(yaw_rate)));
    }
    Ok(YawMotion::Keep)
}

fn velocity_of(v: [f32; 3]) -> Result<Vector3<f64>, String> {
    let v = Vector3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err("target has a NaN or infinite field".into())
    }
}

impl Vehicle {
    /// A moving SET_POSITION_TARGET_LOCAL_NED (preconditions checked by the caller).
    pub(super) fn handle_local_velocity(&mut self, m: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        let read = || -> Result<_, String> {
            let u = read_mask(m.type_mask)?;
            let state = self.fresh_state().ok_or("no fresh vehicle state")?;
            let heading = state.eta[5];
            let body = matches!(
                m.coordinate_frame,
                MavFrame::MAV_FRAME_BODY_NED
                    | MavFrame::MAV_FRAME_BODY_OFFSET_NED
                    | MavFrame::MAV_FRAME_BODY_FRD
            );
            let mut v = if u.velocity {
                velocity_of([m.vx, m.vy, m.vz])?
            } else {
                Vector3::zeros()
            };
            if body {
                let (s, c) = heading.sin_cos();
                v = Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z);
            }
            let start = if u.position {
                let p = SET_POSITION_TARGET_LOCAL_NED_DATA {
                    type_mask: position_part(m.type_mask),
                    ..*m
                };
                Some(super::target::local_target(
                    &p,
                    Some(&state.eta),
                    self.default_yaw(),
                )?)
            } else {
                // The frame must still be one ArduSub takes.
                let p = SET_POSITION_TARGET_LOCAL_NED_DATA {
                    type_mask: T::from_bits_truncate(0x0DF8),
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    ..*m
                };
                super::target::local_target(&p, Some(&state.eta), 0.0)?;
                None
            };
            let yaw_rel = matches!(m.coordinate_frame, MavFrame::MAV_FRAME_BODY_OFFSET_NED);
            let yaw = f64::from(m.yaw) + if yaw_rel { heading } else { 0.0 };
            let yaw = yaw_motion(&u, Some(yaw), m.yaw_rate)?;
            Ok((start, v, yaw))
        };
        match read() {
            Ok((start, v, yaw)) => self.fly_velocity(start, v, yaw, "SET_POSITION_TARGET velocity"),
            Err(reason) => self.refuse_target(reason),
        }
    }

    /// A moving SET_POSITION_TARGET_GLOBAL_INT (preconditions checked by the caller).
    pub(super) fn handle_global_velocity(&mut self, m: &SET_POSITION_TARGET_GLOBAL_INT_DATA) {
        let read = || -> Result<_, String> {
            let u = read_mask(m.type_mask)?;
            let v = if u.velocity {
                velocity_of([m.vx, m.vy, m.vz])?
            } else {
                Vector3::zeros()
            };
            let start = if u.position {
                let p = SET_POSITION_TARGET_GLOBAL_INT_DATA {
                    type_mask: position_part(m.type_mask),
                    ..*m
                };
                Some(super::target::global_target(
                    &p,
                    self.origin.as_ref(),
                    self.default_yaw(),
                )?)
            } else {
                None
            };
            let yaw = yaw_motion(&u, Some(f64::from(m.yaw)), m.yaw_rate)?;
            Ok((start, v, yaw))
        };
        match read() {
            Ok((start, v, yaw)) => {
                self.fly_velocity(start, v, yaw, "SET_POSITION_TARGET_GLOBAL_INT velocity")
            }
            Err(reason) => self.refuse_target(reason),
        }
    }

    /// Flies a velocity target: checked against the certified speeds, its start (if any)
    /// proposed, then moved from the target in force. A renewal of the velocity target in
    /// progress changes its rate and restarts its timeout.
    fn fly_velocity(
        &mut self,
        start: Option<Target>,
        velocity: Vector3<f64>,
        yaw: YawMotion,
        source: &str,
    ) {
        let rate = match yaw {
            YawMotion::Rate(r) => r,
            _ => 0.0,
        };
        if let Err(e) = check_speeds(&velocity, rate, &self.certified_speeds()) {
            self.refuse_target(format!("{source}: {e}"));
            return;
        }
        let motion = Motion::Velocity {
            velocity,
            yaw,
            refreshed: self.now,
        };
        if let Some(t) = start {
            if self.propose_target(t, source).is_err() {
                return;
            }
        } else if let Some(Moving {
            motion: Motion::Velocity { .. },
            ..
        }) = self.motion
        {
            if let YawMotion::Angle(a) = yaw {
                // A new heading is a new target: decided now, then moved from.
                let Some(mut t) = self.acceptance.target() else {
                    return;
                };
                t.yaw = crate::model::wrap_angle(a);
                if self.propose_target(t, source).is_err() {
                    return;
                }
            }
            if let Some(m) = self.motion.as_mut() {
                m.renew(motion, self.acceptance.target());
                return;
            }
        }
        if let Err(e) = self.start_motion(motion) {
            self.refuse_target(format!("{source}: {e}"));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masks_as_ardusub_reads_them() {
        let u = |bits| read_mask(T::from_bits_truncate(bits));
        // MAVROS's velocity + yaw rate.
        assert_eq!(
            u(0x05C7).unwrap(),
            MaskUse {
                position: false,
                velocity: true,
                yaw: false,
                yaw_rate: true
            }
        );
        assert!(u(0x0DC0).unwrap().position && u(0x0DC0).unwrap().velocity);
        assert!(u(0x0DC3).unwrap_err().contains("x, y and z"));
        assert!(u(0x0DCF).unwrap_err().contains("vx, vy and vz"));
        assert!(u(0x0C07).unwrap_err().contains("acceleration"));
        assert!(u(0x0DFF).unwrap_err().contains("neither"));
        assert!(is_moving(T::from_bits_truncate(0x0DC7), 0.0));
        assert!(is_moving(T::from_bits_truncate(0x05F8), 0.2));
        assert!(!is_moving(T::from_bits_truncate(0x05F8), 0.0));
        assert!(!is_moving(T::from_bits_truncate(0x0DF8), 0.0));
    }
}
