//! Joystick buttons through the vehicle: MANUAL_CONTROL's bitmask from the allowed station only,
//! ArduSub's default BTNn_FUNCTION (arm, depth hold), a PARAM_SET that remaps a button, and the
//! gain buttons scaling MANUAL's thrust (and the PilotGain QGC shows).

use super::pilot::{manual_control, wrench};
use super::*;

fn buttons(x: i16, bits: u16) -> MavMessage {
    manual_control(x, 500, bits)
}

/// Surge force of the command for a state sample at rest.
fn surge(r: &mut Rig) -> f64 {
    wrench(r)[0]
}

#[test]
fn default_buttons_arm_and_switch_to_depth_hold_from_the_allowed_station_only() {
    let mut r = Rig::new();
    let stranger = MavHeader {
        system_id: 7,
        ..GCS
    };
    r.v.handle_gcs(r.now, &stranger, &buttons(0, 1 << 6));
    assert!(!r.v.armed, "not SYSID_MYGCS: ignored");
    let out = r.gcs(buttons(0, 1 << 6));
    assert!(r.v.armed, "button 6 (arm): {}", texts(&out));
    r.gcs(buttons(0, 0));
    let out = r.gcs(buttons(0, 1 << 2));
    assert_eq!(r.v.mode, Mode::AltHold, "button 2: {}", texts(&out));
    assert!(texts(&out).contains("Mode ALT_HOLD"));
    let out = r.gcs(buttons(0, 1 << 4));
    assert!(!r.v.armed, "button 4 (disarm): {}", texts(&out));
}

#[test]
fn a_remapped_button_toggles_once_per_press() {
    let mut r = Rig::new();
    let out = r.param_set("BTN0_FUNCTION", 2.0);
    let v = values(&out);
    assert_eq!(v.len(), 1);
    assert_eq!(v[0].param_value, 2.0, "{}", texts(&out));
    assert_eq!(v[0].param_type, MavParamType::MAV_PARAM_TYPE_INT8);
    for _ in 0..20 {
        r.gcs(buttons(0, 1));
    }
    assert!(r.v.armed, "held for 20 messages: toggled once");
    r.gcs(buttons(0, 0));
    r.gcs(buttons(0, 1));
    assert!(!r.v.armed, "next press: disarmed");
    // A number ArduSub has no function for is refused and the value in force echoed.
    let out = r.param_set("BTN0_FUNCTION", 14.0);
    assert_eq!(values(&out)[0].param_value, 2.0);
    assert!(
        texts(&out).contains("BTN0_FUNCTION refused"),
        "{}",
        texts(&out)
    );
    assert_eq!(r.v.params().buttons.function[0].code(), 2);
}

#[test]
fn gain_buttons_scale_manual_thrust() {
    let mut r = Rig::new();
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(r.v.mode, Mode::Manual);
    r.gcs(buttons(1000, 0));
    let at_half = surge(&mut r);
    let out = r.gcs(buttons(1000, 1 << 11)); // gain_inc: 50 % -> 75 %
    assert!(texts(&out).contains("#Gain is 75%"), "{}", texts(&out));
    let gain = |r: &Rig| {
        r.v.build(ids::NAMED_VALUE_FLOAT)
            .unwrap()
            .into_iter()
            .find_map(|m| match m {
                MavMessage::NAMED_VALUE_FLOAT(n) if n.name.to_str().ok() == Some("PilotGain") => {
                    Some(n.value)
                }
                _ => None,
            })
    };
    assert_eq!(
        gain(&r),
        Some(0.75),
        "NAMED_VALUE_FLOAT PilotGain, as ArduSub sends it"
    );
    let at_three_quarters = surge(&mut r);
    assert!(
        (at_three_quarters / at_half - 1.5).abs() < 1e-6,
        "{at_half} -> {at_three_quarters}"
    );
    r.gcs(buttons(1000, 0));
    r.gcs(buttons(1000, 1 << 12)); // gain_dec
    r.gcs(buttons(1000, 0));
    r.gcs(buttons(1000, 1 << 12));
    assert!(
        (surge(&mut r) / at_half - 0.5).abs() < 1e-6,
        "two steps down: 25 %"
    );
}
