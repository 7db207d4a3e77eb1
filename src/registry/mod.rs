//! The MAVLink parameter registry: ArduPilot-style names (at most 16 characters) bound to fields
//! of [`Params`], with their MAVLink types. The table names each parameter and its TOML field
//! once ([`registry!`] below); reading, writing, `.parm` files and saving back into the TOML file
//! ([`files`]) are all derived from it.
//!
//! The index of a parameter is its place in [`table`]; the count is the table's length. Values
//! travel as `f32` (MAVLink's "C cast" convention that ArduPilot, pymavlink and MAVProxy use).

mod field;
mod files;

pub use files::{apply_all, export_parm, parse_parm, save_into_toml};

use crate::params::{Params, ParamsError};
use field::{kind_of, saturation, Field};
use mavlink::dialects::common::MavParamType;

/// Where a parameter lives in the TOML file: section, key and (for arrays) the element.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TomlPath {
    /// Top-level table, e.g. `control`.
    pub section: &'static str,
    /// Key inside it, e.g. `kp`.
    pub key: &'static str,
    /// Element of an array value.
    pub index: Option<usize>,
}

impl TomlPath {
    /// The dotted path as validation errors name fields, e.g. `control.kp[0]`.
    pub fn dotted(&self) -> String {
        match self.index {
            Some(i) => format!("{}.{}[{i}]", self.section, self.key),
            None => format!("{}.{}", self.section, self.key),
        }
    }
}

/// One parameter: its name, type, where it lives and how to read and write it.
pub struct ParamDef {
    /// ArduPilot-style name, at most 16 characters.
    pub name: &'static str,
    /// The MAVLink type announced in PARAM_VALUE.
    pub kind: MavParamType,
    /// Whether the DOA certificate depends on it (a change must be re-certified).
    pub certified: bool,
    /// The TOML field.
    pub path: TomlPath,
    /// One line for `.parm` files and tools.
    pub doc: &'static str,
    get: fn(&Params) -> f64,
    set: fn(&mut Params, f64) -> Result<(), ParamsError>,
}

impl ParamDef {
    /// The value in `params`.
    pub fn get(&self, params: &Params) -> f64 {
        (self.get)(params)
    }

    /// Sets the value in `params` (this field's own checks only; [`with_value`] validates the
    /// whole).
    fn set(&self, params: &mut Params, value: f64) -> Result<(), ParamsError> {
        (self.set)(params, value)
    }
}

/// Why a parameter could not be set, read or saved.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// No parameter has this name.
    #[error("unknown parameter {0}")]
    Unknown(String),
    /// The value is not acceptable for the parameter or breaks validation.
    #[error("{name}: {source}")]
    Invalid {
        /// The parameter.
        name: String,
        /// What validation said.
        source: ParamsError,
    },
    /// A `.parm` line could not be read.
    #[error("line {line}: {reason}")]
    Parm {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// The TOML file could not be parsed or rewritten.
    #[error("TOML: {0}")]
    Toml(String),
}

/// The table: `NAME, certified, section.key[index], "doc";` per parameter, in index order.
/// The field's Rust type gives the MAVLink type and the conversion ([`Field`]); `=> accessor`
/// names a module of `get`/`set` functions for a field that is not stored as such (the
/// saturation box, derived from the model when the file leaves it out).
macro_rules! registry {
    ($( $name:literal, $cert:literal, $section:ident . $key:ident $([$idx:literal])?
        $(=> $via:ident)?, $doc:literal; )*) => {
        static TABLE: &[ParamDef] = &[ $( registry!(@def $name, $cert, $section . $key
            $([$idx])? $(=> $via)?, $doc) ),* ];
    };
    (@def $name:literal, $cert:literal, $section:ident . $key:ident [$idx:literal] => $via:ident,
     $doc:literal) => {
        ParamDef {
            name: $name,
            kind: $via::KIND,
            certified: $cert,
            path: TomlPath { section: stringify!($section), key: stringify!($key), index: Some($idx) },
            doc: $doc,
            get: |p| $via::get(p, $idx),
            set: |p, v| $via::set(p, $idx, v),
        }
    };
    (@def $name:literal, $cert:literal, $section:ident . $key:ident $([$idx:literal])?,
     $doc:literal) => {
        ParamDef {
            name: $name,
            kind: kind_of(|p: &Params| &p.$section.$key $([$idx])?),
            certified: $cert,
            path: TomlPath {
                section: stringify!($section),
                key: stringify!($key),
                index: registry!(@index $($idx)?),
            },
            doc: $doc,
            get: |p| p.$section.$key $([$idx])? .read(),
            set: |p, v| {
                let path = TomlPath {
                    section: stringify!($section),
                    key: stringify!($key),
                    index: registry!(@index $($idx)?),
                };
                p.$section.$key $([$idx])? .write(v, &path.dotted())
            },
        }
    };
    (@index $idx:literal) => { Some($idx) };
    (@index) => { None };
}

registry! {
    "PD_KP_X", true, control.kp[0], "PD gain k, x (N/m)";
    "PD_KP_Y", true, control.kp[1], "PD gain k, y (N/m)";
    "PD_KP_Z", true, control.kp[2], "PD gain k, z (N/m)";
    "PD_KP_YAW", true, control.kp[3], "PD gain k, yaw (N m/rad)";
    "PD_KD_X", true, control.kd[0], "PD gain alpha, x (N s/m)";
    "PD_KD_Y", true, control.kd[1], "PD gain alpha, y (N s/m)";
    "PD_KD_Z", true, control.kd[2], "PD gain alpha, z (N s/m)";
    "PD_KD_YAW", true, control.kd[3], "PD gain alpha, yaw (N m s/rad)";
    "SAT_X", true, control.saturation[0] => saturation, "Saturation of the PD term, x (N)";
    "SAT_Y", true, control.saturation[1] => saturation, "Saturation of the PD term, y (N)";
    "SAT_Z", true, control.saturation[2] => saturation, "Saturation of the PD term, z (N)";
    "SAT_YAW", true, control.saturation[3] => saturation, "Saturation of the PD term, yaw (N m)";
    "DLY_D1", true, delay.d1, "Smallest round-trip delay d1 (s)";
    "DLY_D2", true, delay.d2, "Largest round-trip delay d2 (s)";
    "DLY_MU1", true, delay.mu1, "Smallest delay rate mu1 (s/s)";
    "DLY_MU2", true, delay.mu2, "Largest delay rate mu2 (s/s)";
    "FS_GCS_ENABLE", false, failsafe.gcs_action,
        "GCS failsafe: 0 off, 1 warn, 2 disarm, 3 hold, 4 surface";
    "FS_GCS_TIMEOUT", false, failsafe.gcs_timeout, "GCS heartbeat timeout (s)";
    "FS_DLY_ENABLE", false, failsafe.delay_action,
        "Delay failsafe: 0 off, 1 warn, 2 disarm, 3 hold, 4 surface";
    "FS_DLY_GRACE", false, failsafe.delay_grace,
        "Delay out of bounds this long (s) before the action";
    "FS_DLY_CLEAR", false, failsafe.delay_clear, "Delay within bounds this long (s) to clear";
    "FS_PLANT_TIMEOUT", false, failsafe.plant_timeout,
        "No vehicle state this long (s): plant link lost";
    "SR0_EXTRA1", false, streams.attitude_hz, "ATTITUDE, VFR_HUD rate (Hz)";
    "SR0_POSITION", false, streams.position_hz,
        "LOCAL_POSITION_NED, GLOBAL_POSITION_INT rate (Hz)";
    "SR0_EXT_STAT", false, streams.status_hz, "SYS_STATUS and status messages rate (Hz)";
    "SR0_TARGET", false, streams.target_hz, "POSITION_TARGET_* echo rate (Hz)";
    "SR0_DELAY", false, streams.delay_hz, "NAMED_VALUE_FLOAT delay figures rate (Hz)";
    "SYSID_MYGCS", false, security.my_gcs,
        "Ground station system id (1..255): the one allowed while SYSID_ENFORCE is 1";
    "SYSID_ENFORCE", false, security.enforce,
        "1: only SYSID_MYGCS (and [security] allow_gcs) may change state; 0: any system";
    "JS_GAIN_DEFAULT", false, pilot.gain_default,
        "Joystick gain at boot, 0.1..1 (within JS_GAIN_MIN..JS_GAIN_MAX)";
    "JS_GAIN_MAX", false, pilot.gain_max, "Largest joystick gain, 0.2..1";
    "JS_GAIN_MIN", false, pilot.gain_min, "Smallest joystick gain, 0.1..0.8";
    "JS_GAIN_STEPS", false, pilot.gain_steps,
        "Joystick gain steps, 1..10 (1: always JS_GAIN_DEFAULT)";
    "JS_THR_GAIN", false, pilot.throttle_gain, "Scalar on the throttle channel's gain, 0.5..4";
    "THR_DZ", false, pilot.throttle_deadzone,
        "Throttle dead zone above and below mid throttle (PWM), 0..300";
    "PILOT_SPEED_UP", false, pilot.speed_up, "Largest pilot climb rate (cm/s), 20..500";
    "PILOT_SPEED_DN", false, pilot.speed_dn,
        "Largest pilot descent rate (cm/s), 20..500; 0: PILOT_SPEED_UP";
    "PILOT_SPEED", false, pilot.speed, "Largest pilot horizontal speed, POSHOLD (cm/s)";
    "ACRO_YAW_P", false, pilot.acro_yaw_p, "Pilot yaw stick to yaw rate gain, 1..10";
    "FS_PILOT_INPUT", false, pilot.input_action,
        "Pilot input failsafe: 0 disabled, 1 warn only, 2 disarm";
    "FS_PILOT_TIMEOUT", false, pilot.input_timeout,
        "No MANUAL_CONTROL this long (s) before the pilot input failsafe, 0.1..3";
    "BTN0_FUNCTION", false, buttons.function[0], "Joystick button 0 function (ArduSub numbers)";
    "BTN0_SFUNCTION", false, buttons.sfunction[0], "Joystick button 0 function with shift held";
    "BTN1_FUNCTION", false, buttons.function[1], "Joystick button 1 function (ArduSub numbers)";
    "BTN1_SFUNCTION", false, buttons.sfunction[1], "Joystick button 1 function with shift held";
    "BTN2_FUNCTION", false, buttons.function[2], "Joystick button 2 function (ArduSub numbers)";
    "BTN2_SFUNCTION", false, buttons.sfunction[2], "Joystick button 2 function with shift held";
    "BTN3_FUNCTION", false, buttons.function[3], "Joystick button 3 function (ArduSub numbers)";
    "BTN3_SFUNCTION", false, buttons.sfunction[3], "Joystick button 3 function with shift held";
    "BTN4_FUNCTION", false, buttons.function[4], "Joystick button 4 function (ArduSub numbers)";
    "BTN4_SFUNCTION", false, buttons.sfunction[4], "Joystick button 4 function with shift held";
    "BTN5_FUNCTION", false, buttons.function[5], "Joystick button 5 function (ArduSub numbers)";
    "BTN5_SFUNCTION", false, buttons.sfunction[5], "Joystick button 5 function with shift held";
    "BTN6_FUNCTION", false, buttons.function[6], "Joystick button 6 function (ArduSub numbers)";
    "BTN6_SFUNCTION", false, buttons.sfunction[6], "Joystick button 6 function with shift held";
    "BTN7_FUNCTION", false, buttons.function[7], "Joystick button 7 function (ArduSub numbers)";
    "BTN7_SFUNCTION", false, buttons.sfunction[7], "Joystick button 7 function with shift held";
    "BTN8_FUNCTION", false, buttons.function[8], "Joystick button 8 function (ArduSub numbers)";
    "BTN8_SFUNCTION", false, buttons.sfunction[8], "Joystick button 8 function with shift held";
    "BTN9_FUNCTION", false, buttons.function[9], "Joystick button 9 function (ArduSub numbers)";
    "BTN9_SFUNCTION", false, buttons.sfunction[9], "Joystick button 9 function with shift held";
    "BTN10_FUNCTION", false, buttons.function[10], "Joystick button 10 function (ArduSub numbers)";
    "BTN10_SFUNCTION", false, buttons.sfunction[10], "Joystick button 10 function with shift held";
    "BTN11_FUNCTION", false, buttons.function[11], "Joystick button 11 function (ArduSub numbers)";
    "BTN11_SFUNCTION", false, buttons.sfunction[11], "Joystick button 11 function with shift held";
    "BTN12_FUNCTION", false, buttons.function[12], "Joystick button 12 function (ArduSub numbers)";
    "BTN12_SFUNCTION", false, buttons.sfunction[12], "Joystick button 12 function with shift held";
    "BTN13_FUNCTION", false, buttons.function[13], "Joystick button 13 function (ArduSub numbers)";
    "BTN13_SFUNCTION", false, buttons.sfunction[13], "Joystick button 13 function with shift held";
    "BTN14_FUNCTION", false, buttons.function[14], "Joystick button 14 function (ArduSub numbers)";
    "BTN14_SFUNCTION", false, buttons.sfunction[14], "Joystick button 14 function with shift held";
    "BTN15_FUNCTION", false, buttons.function[15], "Joystick button 15 function (ArduSub numbers)";
    "BTN15_SFUNCTION", false, buttons.sfunction[15], "Joystick button 15 function with shift held";
}

/// Every parameter, in index order.
pub fn table() -> &'static [ParamDef] {
    TABLE
}

/// The parameter called `name` (exact, case-sensitive as ArduPilot) and its index.
pub fn find(name: &str) -> Option<(usize, &'static ParamDef)> {
    TABLE.iter().enumerate().find(|(_, d)| d.name == name)
}

/// Rounds a value that arrived as `f32` to the shortest decimal that reads back as the same
/// `f32`, so that 0.1 is stored as 0.1 and not as 0.10000000149011612.
pub fn from_wire(v: f32) -> f64 {
    format!("{v}").parse().unwrap_or(f64::from(v))
}

/// A copy of `params` with `name` set to `value`, validated as a whole. The original is not
/// touched: on error nothing changes.
pub fn with_value(params: &Params, name: &str, value: f64) -> Result<Params, RegistryError> {
    let (_, def) = find(name).ok_or_else(|| RegistryError::Unknown(name.to_string()))?;
    let invalid = |source| RegistryError::Invalid {
        name: name.to_string(),
        source,
    };
    if !value.is_finite() {
        return Err(invalid(ParamsError::invalid(
            name,
            format!("must be finite, got {value}"),
        )));
    }
    let mut p = params.clone();
    def.set(&mut p, value).map_err(invalid)?;
    p.validate().map_err(invalid)?;
    Ok(p)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn bluerov2_text() -> String {
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml"))
            .unwrap()
    }

    pub(crate) fn bluerov2() -> Params {
        Params::from_toml_str(&bluerov2_text()).unwrap()
    }

    #[test]
    fn names_are_unique_and_fit_sixteen_characters() {
        for (i, d) in table().iter().enumerate() {
            assert!(d.name.len() <= 16, "{}", d.name);
            assert_eq!(find(d.name).unwrap().0, i);
            assert!(d.get(&bluerov2()).is_finite(), "{}", d.name);
        }
    }

    #[test]
    fn every_path_names_the_field_its_accessors_read() {
        // The value at each parameter's TOML path, in the file serde writes, is the value its
        // getter reads: the path and the accessors come from the same tokens of the table.
        let p = bluerov2();
        let mut q = p.clone();
        q.control.saturation = Some([11.0, 12.0, 13.0, 1.5]);
        for p in [p, q] {
            let doc: toml::Table = toml::from_str(&toml::to_string(&p).unwrap()).unwrap();
            for d in table() {
                let TomlPath {
                    section,
                    key,
                    index,
                } = d.path;
                let Some(value) = doc.get(section).and_then(|s| s.get(key)) else {
                    assert!(p.control.saturation.is_none(), "{} has no field", d.name);
                    continue;
                };
                let value = match index {
                    Some(i) => &value.as_array().unwrap()[i],
                    None => value,
                };
                let number = match value {
                    toml::Value::Float(x) => *x,
                    toml::Value::Integer(i) => *i as f64,
                    toml::Value::Boolean(b) => f64::from(u8::from(*b)),
                    toml::Value::String(_) => d.get(&p), // an action, by name
                    other => panic!("{}: {other:?}", d.name),
                };
                assert_eq!(number, d.get(&p), "{} at {}", d.name, d.path.dotted());
            }
        }
    }

    #[test]
    fn set_validates_and_leaves_the_original_alone() {
        let p = bluerov2();
        let q = with_value(&p, "PD_KP_X", 55.0).unwrap();
        assert_eq!(q.control.kp[0], 55.0);
        assert_eq!(p.control.kp[0], 60.0);
        let e = with_value(&p, "PD_KP_X", -1.0).unwrap_err().to_string();
        assert!(e.contains("control.kp[0]"), "{e}");
        let e = with_value(&p, "FS_GCS_ENABLE", 7.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("0..4"), "{e}");
        let e = with_value(&p, "DLY_MU2", 1.5).unwrap_err().to_string();
        assert!(e.contains("delay.mu2"), "{e}");
        assert!(matches!(
            with_value(&p, "NO_SUCH", 1.0),
            Err(RegistryError::Unknown(_))
        ));
        assert!(with_value(&p, "SAT_X", f64::NAN).is_err());
    }

    #[test]
    fn sysid_params_take_integers_in_range_only() {
        let p = bluerov2();
        let q = with_value(&p, "SYSID_MYGCS", 42.0).unwrap();
        let q = with_value(&q, "SYSID_ENFORCE", 1.0).unwrap();
        assert_eq!(q.security.allowed_gcs(), Some([42].into_iter().collect()));
        assert_eq!(p.security.allowed_gcs(), None, "off by default");
        for (name, bad) in [
            ("SYSID_MYGCS", 0.0),
            ("SYSID_MYGCS", 256.0),
            ("SYSID_MYGCS", 2.5),
            ("SYSID_MYGCS", -1.0),
            ("SYSID_ENFORCE", 2.0),
            ("SYSID_ENFORCE", 0.5),
        ] {
            let e = with_value(&p, name, bad).unwrap_err().to_string();
            assert!(e.contains("must be an integer"), "{name} = {bad}: {e}");
        }
        // The list of further stations comes from the file only, and 0 is refused there.
        let text = bluerov2_text()
            .replacen("enforce = false", "enforce = true", 1)
            .replacen("allow_gcs = []", "allow_gcs = [254, 7]", 1);
        let r = Params::from_toml_str(&text).unwrap();
        assert_eq!(
            r.security.allowed_gcs(),
            Some([255, 254, 7].into_iter().collect())
        );
        let e = Params::from_toml_str(&text.replace("[254, 7]", "[254, 0]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("security.allow_gcs[1]"), "{e}");
    }

    #[test]
    fn wire_values_are_rounded_to_their_f32_decimal() {
        assert_eq!(from_wire(0.1), 0.1);
        assert_eq!(from_wire(55.0), 55.0);
    }
}
