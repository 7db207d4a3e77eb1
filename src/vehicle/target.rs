//! Guided targets: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT from the ground station read
//! into a target candidate (frames, masks, bad fields, the global origin) and handed to the
//! acceptance point (velocity and yaw-rate targets go to `guided_velocity`); and the hold and surface targets that modes and failsafes build.
//! Nothing here decides whether a target is flown; that is the acceptance point's job.

// Ground stations still send superseded forms (SET_MODE, BODY_NED frames, old requests):
// accepting them is the point, so their deprecation is expected here.
#![allow(deprecated)]

use super::geo::{alt_ref, Origin};
use super::{Mode, Vehicle, SYSTEM_ID};
use crate::control::{StateSample, Target};
use crate::model::wrap_angle;
use mavlink::dialects::common::{
    MavFrame, PositionTargetTypemask, SET_POSITION_TARGET_GLOBAL_INT_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use nalgebra::{Vector3, Vector6};

/// Holds the vehicle where `s` has it, on its heading.
pub(super) fn hold_at(s: &StateSample) -> Target {
    Target {
        position: Vector3::new(s.eta[0], s.eta[1], s.eta[2]),
        yaw: s.eta[5],
    }
}

/// Goes up to `depth` (the surface target, [`Vehicle::surface_depth`]) right above where `s`
/// has the vehicle, on its heading.
pub(super) fn surface_at(s: &StateSample, depth: f64) -> Target {
    Target {
        position: Vector3::new(s.eta[0], s.eta[1], depth),
        yaw: s.eta[5],
    }
}

impl Vehicle {
    /// The depth SURFACE rises to (m, NED z): where the vehicle floats at rest (its hull's
    /// top just out of the water), or `[control] min_target_depth` if that is deeper; 0 for a
    /// vehicle that does not float. ArduSub likewise holds just below its SURFACE_DEPTH.
    pub(super) fn surface_depth(&self) -> f64 {
        let float = self.law.model().floating_depth().unwrap_or(0.0);
        float.max(self.params.control.min_target_depth)
    }

    /// SET_POSITION_TARGET_LOCAL_NED: read against the current pose, then proposed.
    pub(super) fn handle_local_target(&mut self, m: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        if !self.guided_target_allowed(m.target_system) {
            return;
        }
        if super::guided_velocity::is_moving(m.type_mask, m.yaw_rate) {
            self.handle_local_velocity(m);
            return;
        }
        let state = self.fresh_state();
        let default_yaw = self.default_yaw();
        match local_target(m, state.as_ref().map(|s| &s.eta), default_yaw) {
            Ok(t) => {
                let _ = self.propose_target(t, "SET_POSITION_TARGET");
            }
            Err(reason) => self.refuse_target(reason),
        }
    }

    /// SET_POSITION_TARGET_GLOBAL_INT: read through the global origin, then proposed.
    pub(super) fn handle_global_target(&mut self, m: &SET_POSITION_TARGET_GLOBAL_INT_DATA) {
        if !self.guided_target_allowed(m.target_system) {
            return;
        }
        if super::guided_velocity::is_moving(m.type_mask, m.yaw_rate) {
            self.handle_global_velocity(m);
            return;
        }
        match global_target(m, self.origin.as_ref(), self.default_yaw()) {
            Ok(t) => {
                let _ = self.propose_target(t, "SET_POSITION_TARGET_GLOBAL_INT");
            }
            Err(reason) => self.refuse_target(reason),
        }
    }

    /// The preconditions of a ground-station target (our system, GUIDED, armed), said if not met.
    fn guided_target_allowed(&mut self, target_system: u8) -> bool {
        if target_system != SYSTEM_ID {
            self.refuse_target(format!(
                "target for system {target_system} ignored (we are {SYSTEM_ID})"
            ));
            return false;
        }
        if self.mode != Mode::Guided {
            self.refuse_target(format!("not in GUIDED (mode {})", self.mode.name()));
            return false;
        }
        if !self.armed {
            self.refuse_target("not armed");
            return false;
        }
        true
    }

    /// The yaw a target keeps when it leaves yaw out: the active target's, else the heading.
    pub(super) fn default_yaw(&self) -> f64 {
        self.acceptance
            .target()
            .map(|t| t.yaw)
            .or(self.fresh_state().map(|s| s.eta[5]))
            .unwrap_or(0.0)
    }
}

/// Bits that must all be set: velocity, acceleration and force targets are not flown.
fn ignored_motion_bits() -> PositionTargetTypemask {
    PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
}

/// Checks a position-target type mask: x, y and z together, no velocity or acceleration (the
/// moving targets are read by `guided_velocity`). Returns whether yaw is given; a yaw rate
/// beside a yaw is left out, as ArduSub's auto-yaw lets the yaw win.
fn check_mask(mask: PositionTargetTypemask, _yaw_rate: f32) -> Result<bool, String> {
    use PositionTargetTypemask as T;
    let pos_bits = [
        T::POSITION_TARGET_TYPEMASK_X_IGNORE,
        T::POSITION_TARGET_TYPEMASK_Y_IGNORE,
        T::POSITION_TARGET_TYPEMASK_Z_IGNORE,
    ];
    let ignored = pos_bits.iter().filter(|b| mask.contains(**b)).count();
    if ignored != 0 {
        return Err(format!(
            "type_mask 0x{:04X}: x, y and z must all be given",
            mask.bits()
        ));
    }
    if !mask.contains(ignored_motion_bits()) {
        return Err(format!(
            "type_mask 0x{:04X}: velocity/accel targets unsupported",
            mask.bits()
        ));
    }
    // FORCE_SET only says how accelerations are meant, and they are always ignored here: QGC's
    // "change altitude" sends 0xFFF8 with the bit set, ArduPilot flies it, and so do we.
    Ok(!mask.contains(T::POSITION_TARGET_TYPEMASK_YAW_IGNORE))
}

/// Reads SET_POSITION_TARGET_GLOBAL_INT into a local target through `origin` (refused without
/// one). Frames: GLOBAL(_INT) with MSL altitude, GLOBAL_RELATIVE_ALT(_INT) with altitude above
/// the surface; a depth is a negative altitude.
pub fn global_target(
    m: &SET_POSITION_TARGET_GLOBAL_INT_DATA,
    origin: Option<&Origin>,
    default_yaw: f64,
) -> Result<Target, String> {
    let use_yaw = check_mask(m.type_mask, m.yaw_rate)?;
    let Some(r) = alt_ref(m.coordinate_frame) else {
        return Err(format!("frame {:?} unsupported", m.coordinate_frame));
    };
    let origin = origin.ok_or("no global origin: send SET_GPS_GLOBAL_ORIGIN first")?;
    if use_yaw && !m.yaw.is_finite() {
        return Err("target has a NaN or infinite field".into());
    }
    let position = origin.to_local(
        f64::from(m.lat_int) * 1e-7,
        f64::from(m.lon_int) * 1e-7,
        f64::from(m.alt),
        r,
    )?;
    let yaw = if use_yaw {
        f64::from(m.yaw)
    } else {
        default_yaw
    };
    Ok(Target {
        position,
        yaw: wrap_angle(yaw),
    })
}

/// Reads a local-frame position target relative to the current pose `eta` and the yaw to use
/// when the message leaves yaw out (`default_yaw`). Errors say why, in a STATUSTEXT-sized text.
pub fn local_target(
    m: &SET_POSITION_TARGET_LOCAL_NED_DATA,
    eta: Option<&Vector6<f64>>,
    default_yaw: f64,
) -> Result<Target, String> {
    let use_yaw = check_mask(m.type_mask, m.yaw_rate)?;
    let p = Vector3::new(f64::from(m.x), f64::from(m.y), f64::from(m.z));
    if !p.iter().all(|x| x.is_finite()) || (use_yaw && !m.yaw.is_finite()) {
        return Err("target has a NaN or infinite field".into());
    }
    let yaw_in = f64::from(m.yaw);
    let frame = m.coordinate_frame;
    let offset = matches!(
        frame,
        MavFrame::MAV_FRAME_LOCAL_OFFSET_NED
            | MavFrame::MAV_FRAME_BODY_NED
            | MavFrame::MAV_FRAME_BODY_OFFSET_NED
            | MavFrame::MAV_FRAME_BODY_FRD
    );
    let body = matches!(
        frame,
        MavFrame::MAV_FRAME_BODY_NED
            | MavFrame::MAV_FRAME_BODY_OFFSET_NED
            | MavFrame::MAV_FRAME_BODY_FRD
    );
    if !offset && frame != MavFrame::MAV_FRAME_LOCAL_NED {
        return Err(format!("frame {frame:?} unsupported"));
    }
    let (position, yaw) = if offset {
        let eta = eta.ok_or("no vehicle state for a relative target")?;
        let heading = eta[5];
        let d = if body {
            // Body frames rotate by heading only, as ArduSub does.
            let (s, c) = heading.sin_cos();
            Vector3::new(c * p.x - s * p.y, s * p.x + c * p.y, p.z)
        } else {
            p
        };
        let here = Vector3::new(eta[0], eta[1], eta[2]);
        let yaw = match (use_yaw, body) {
            (true, true) => heading + yaw_in,
            (true, false) => yaw_in,
            (false, _) => default_yaw,
        };
        (here + d, yaw)
    } else {
        (p, if use_yaw { yaw_in } else { default_yaw })
    };
    Ok(Target {
        position,
        yaw: wrap_angle(yaw),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(
        frame: MavFrame,
        mask: u16,
        x: f32,
        y: f32,
        z: f32,
        yaw: f32,
    ) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            x,
            y,
            z,
            yaw,
            type_mask: PositionTargetTypemask::from_bits_truncate(mask),
            coordinate_frame: frame,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }
    }

    #[test]
    fn local_ned_position_and_yaw() {
        let t = local_target(
            &msg(MavFrame::MAV_FRAME_LOCAL_NED, 0x9F8, 1.0, 2.0, 3.0, 0.5),
            None,
            0.0,
        )
        .unwrap();
        assert_eq!(t.position, Vector3::new(1.0, 2.0, 3.0));
        assert!((t.yaw - 0.5).abs() < 1e-6);
    }

    #[test]
    fn yaw_ignored_keeps_default() {
        let t = local_target(
            &msg(MavFrame::MAV_FRAME_LOCAL_NED, 0xDF8, 1.0, 2.0, 3.0, 9.0),
            None,
            0.25,
        )
        .unwrap();
        assert_eq!(t.yaw, 0.25);
    }

    #[test]
    fn body_offset_rotates_by_heading() {
        let mut eta = Vector6::zeros();
        eta[0] = 10.0;
        eta[5] = std::f64::consts::FRAC_PI_2;
        let t = local_target(
            &msg(
                MavFrame::MAV_FRAME_BODY_OFFSET_NED,
                0xDF8,
                2.0,
                0.0,
                1.0,
                0.0,
            ),
            Some(&eta),
            0.0,
        )
        .unwrap();
        assert!((t.position - Vector3::new(10.0, 2.0, 1.0)).norm() < 1e-9);
    }

    #[test]
    fn qgc_change_altitude_is_an_offset() {
        let mut eta = Vector6::zeros();
        eta[2] = 2.0;
        let t = local_target(
            &msg(
                MavFrame::MAV_FRAME_LOCAL_OFFSET_NED,
                0xFFF8,
                0.0,
                0.0,
                -1.0,
                0.0,
            ),
            Some(&eta),
            0.0,
        )
        .unwrap();
        assert!((t.position.z - 1.0).abs() < 1e-9);
    }

    #[test]
    fn global_targets_need_an_origin_and_convert() {
        let m = SET_POSITION_TARGET_GLOBAL_INT_DATA {
            lat_int: 473_977_428,
            lon_int: 85_455_938,
            alt: -1.5,
            type_mask: PositionTargetTypemask::from_bits_truncate(0x0DF8),
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            target_system: 1,
            ..Default::default()
        };
        let e = global_target(&m, None, 0.0).unwrap_err();
        assert!(e.contains("origin"), "{e}");
        let o = Origin::from_int(473_977_418, 85_455_938, 0).unwrap();
        let t = global_target(&m, Some(&o), 0.3).unwrap();
        assert!(
            (t.position - Vector3::new(0.1113, 0.0, 1.5)).norm() < 1e-3,
            "{}",
            t.position
        );
        assert_eq!(t.yaw, 0.3);
        let msl = SET_POSITION_TARGET_GLOBAL_INT_DATA {
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_INT,
            alt: -3.0,
            ..m
        };
        let t = global_target(&msl, Some(&o), 0.0).unwrap();
        assert!((t.position.z - 3.0).abs() < 1e-6);
        let terrain = SET_POSITION_TARGET_GLOBAL_INT_DATA {
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
            ..m
        };
        assert!(global_target(&terrain, Some(&o), 0.0)
            .unwrap_err()
            .contains("unsupported"));
        let partial = SET_POSITION_TARGET_GLOBAL_INT_DATA {
            type_mask: PositionTargetTypemask::from_bits_truncate(0x0DFC),
            ..m
        };
        assert!(global_target(&partial, Some(&o), 0.0)
            .unwrap_err()
            .contains("x, y and z"));
    }

    #[test]
    fn refusals_say_why() {
        let nan = local_target(
            &msg(
                MavFrame::MAV_FRAME_LOCAL_NED,
                0xDF8,
                f32::NAN,
                0.0,
                0.0,
                0.0,
            ),
            None,
            0.0,
        );
        assert!(nan.unwrap_err().contains("NaN"));
        let frame = local_target(
            &msg(MavFrame::MAV_FRAME_GLOBAL, 0xDF8, 0.0, 0.0, 0.0, 0.0),
            None,
            0.0,
        );
        assert!(frame.unwrap_err().contains("unsupported"));
        let partial = local_target(
            &msg(MavFrame::MAV_FRAME_LOCAL_NED, 0x0DFC, 0.0, 0.0, 0.0, 0.0),
            None,
            0.0,
        );
        assert!(partial.unwrap_err().contains("x, y and z"));
        let vel = local_target(
            &msg(MavFrame::MAV_FRAME_LOCAL_NED, 0x0DC0, 0.0, 0.0, 0.0, 0.0),
            None,
            0.0,
        );
        assert!(vel.unwrap_err().contains("velocity"));
    }
}
