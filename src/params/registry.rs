//! The MAVLink parameter registry: ArduPilot-style names (at most 16 characters) bound to fields
//! of [`Params`], with their MAVLink types, ArduPilot `.parm` files, and saving changed values back
//! into the TOML file without losing its comments or layout (`toml_edit`).
//!
//! The index of a parameter is its place in [`table`]; the count is the table's length. Values
//! travel as `f32` (MAVLink's "C cast" convention that ArduPilot, pymavlink and MAVProxy use).

use super::{FailsafeAction, Params, ParamsError};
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

macro_rules! float_param {
    ($name:literal, $cert:expr, $section:literal, $key:literal, $idx:expr, $doc:literal,
     |$p:ident| $get:expr, |$q:ident, $v:ident| $set:expr) => {
        ParamDef {
            name: $name,
            kind: MavParamType::MAV_PARAM_TYPE_REAL32,
            certified: $cert,
            path: TomlPath {
                section: $section,
                key: $key,
                index: $idx,
            },
            doc: $doc,
            get: |$p: &Params| $get,
            set: |$q: &mut Params, $v: f64| {
                $set;
                Ok(())
            },
        }
    };
}

fn sat_get(p: &Params, axis: usize) -> f64 {
    match p.control.saturation {
        Some(s) => s[axis],
        None => crate::model::VehicleModel::new(p)
            .map(|m| p.control.saturation_box(&m)[axis])
            .unwrap_or(f64::NAN),
    }
}

fn sat_set(p: &mut Params, axis: usize, v: f64) -> Result<(), ParamsError> {
    let mut s = match p.control.saturation {
        Some(s) => s,
        None => {
            let m = crate::model::VehicleModel::new(p)?;
            p.control.saturation_box(&m)
        }
    };
    s[axis] = v;
    p.control.saturation = Some(s);
    Ok(())
}

/// An integer in `lo..=hi`, or why not (the field named as in the TOML file).
fn integer(field: &str, v: f64, lo: u8, hi: u8) -> Result<u8, ParamsError> {
    if v.fract() != 0.0 || !(f64::from(lo)..=f64::from(hi)).contains(&v) {
        return Err(ParamsError::invalid(
            field,
            format!("must be an integer {lo}..{hi}, got {v}"),
        ));
    }
    Ok(v as u8)
}

fn action(name: &str, v: f64) -> Result<FailsafeAction, ParamsError> {
    if v.fract() != 0.0 || !(0.0..=255.0).contains(&v) {
        return Err(ParamsError::invalid(name, format!("must be 0..4, got {v}")));
    }
    FailsafeAction::from_code(v as u8)
        .ok_or_else(|| ParamsError::invalid(name, format!("must be 0..4, got {v}")))
}

static TABLE: [ParamDef; 29] = [
    float_param!(
        "PD_KP_X",
        true,
        "control",
        "kp",
        Some(0),
        "PD gain k, x (N/m)",
        |p| p.control.kp[0],
        |p, v| p.control.kp[0] = v
    ),
    float_param!(
        "PD_KP_Y",
        true,
        "control",
        "kp",
        Some(1),
        "PD gain k, y (N/m)",
        |p| p.control.kp[1],
        |p, v| p.control.kp[1] = v
    ),
    float_param!(
        "PD_KP_Z",
        true,
        "control",
        "kp",
        Some(2),
        "PD gain k, z (N/m)",
        |p| p.control.kp[2],
        |p, v| p.control.kp[2] = v
    ),
    float_param!(
        "PD_KP_YAW",
        true,
        "control",
        "kp",
        Some(3),
        "PD gain k, yaw (N m/rad)",
        |p| p.control.kp[3],
        |p, v| p.control.kp[3] = v
    ),
    float_param!(
        "PD_KD_X",
        true,
        "control",
        "kd",
        Some(0),
        "PD gain alpha, x (N s/m)",
        |p| p.control.kd[0],
        |p, v| p.control.kd[0] = v
    ),
    float_param!(
        "PD_KD_Y",
        true,
        "control",
        "kd",
        Some(1),
        "PD gain alpha, y (N s/m)",
        |p| p.control.kd[1],
        |p, v| p.control.kd[1] = v
    ),
    float_param!(
        "PD_KD_Z",
        true,
        "control",
        "kd",
        Some(2),
        "PD gain alpha, z (N s/m)",
        |p| p.control.kd[2],
        |p, v| p.control.kd[2] = v
    ),
    float_param!(
        "PD_KD_YAW",
        true,
        "control",
        "kd",
        Some(3),
        "PD gain alpha, yaw (N m s/rad)",
        |p| p.control.kd[3],
        |p, v| p.control.kd[3] = v
    ),
    ParamDef {
        name: "SAT_X",
        kind: MavParamType::MAV_PARAM_TYPE_REAL32,
        certified: true,
        path: TomlPath {
            section: "control",
            key: "saturation",
            index: Some(0),
        },
        doc: "Saturation of the PD term, x (N)",
        get: |p| sat_get(p, 0),
        set: |p, v| sat_set(p, 0, v),
    },
    ParamDef {
        name: "SAT_Y",
        kind: MavParamType::MAV_PARAM_TYPE_REAL32,
        certified: true,
        path: TomlPath {
            section: "control",
            key: "saturation",
            index: Some(1),
        },
        doc: "Saturation of the PD term, y (N)",
        get: |p| sat_get(p, 1),
        set: |p, v| sat_set(p, 1, v),
    },
    ParamDef {
        name: "SAT_Z",
        kind: MavParamType::MAV_PARAM_TYPE_REAL32,
        certified: true,
        path: TomlPath {
            section: "control",
            key: "saturation",
            index: Some(2),
        },
        doc: "Saturation of the PD term, z (N)",
        get: |p| sat_get(p, 2),
        set: |p, v| sat_set(p, 2, v),
    },
    ParamDef {
        name: "SAT_YAW",
        kind: MavParamType::MAV_PARAM_TYPE_REAL32,
        certified: true,
        path: TomlPath {
            section: "control",
            key: "saturation",
            index: Some(3),
        },
        doc: "Saturation of the PD term, yaw (N m)",
        get: |p| sat_get(p, 3),
        set: |p, v| sat_set(p, 3, v),
    },
    float_param!(
        "DLY_D1",
        true,
        "delay",
        "d1",
        None,
        "Smallest round-trip delay d1 (s)",
        |p| p.delay.d1,
        |p, v| p.delay.d1 = v
    ),
    float_param!(
        "DLY_D2",
        true,
        "delay",
        "d2",
        None,
        "Largest round-trip delay d2 (s)",
        |p| p.delay.d2,
        |p, v| p.delay.d2 = v
    ),
    float_param!(
        "DLY_MU1",
        true,
        "delay",
        "mu1",
        None,
        "Smallest delay rate mu1 (s/s)",
        |p| p.delay.mu1,
        |p, v| p.delay.mu1 = v
    ),
    float_param!(
        "DLY_MU2",
        true,
        "delay",
        "mu2",
        None,
        "Largest delay rate mu2 (s/s)",
        |p| p.delay.mu2,
        |p, v| p.delay.mu2 = v
    ),
    ParamDef {
        name: "FS_GCS_ENABLE",
        kind: MavParamType::MAV_PARAM_TYPE_INT8,
        certified: false,
        path: TomlPath {
            section: "failsafe",
            key: "gcs_action",
            index: None,
        },
        doc: "GCS failsafe: 0 off, 1 warn, 2 disarm, 3 hold, 4 surface",
        get: |p| f64::from(p.failsafe.gcs_action.code()),
        set: |p, v| {
            p.failsafe.gcs_action = action("FS_GCS_ENABLE", v)?;
            Ok(())
        },
    },
    float_param!(
        "FS_GCS_TIMEOUT",
        false,
        "failsafe",
        "gcs_timeout",
        None,
        "GCS heartbeat timeout (s)",
        |p| p.failsafe.gcs_timeout,
        |p, v| p.failsafe.gcs_timeout = v
    ),
    ParamDef {
        name: "FS_DLY_ENABLE",
        kind: MavParamType::MAV_PARAM_TYPE_INT8,
        certified: false,
        path: TomlPath {
            section: "failsafe",
            key: "delay_action",
            index: None,
        },
        doc: "Delay failsafe: 0 off, 1 warn, 2 disarm, 3 hold, 4 surface",
        get: |p| f64::from(p.failsafe.delay_action.code()),
        set: |p, v| {
            p.failsafe.delay_action = action("FS_DLY_ENABLE", v)?;
            Ok(())
        },
    },
    float_param!(
        "FS_DLY_GRACE",
        false,
        "failsafe",
        "delay_grace",
        None,
        "Delay out of bounds this long (s) before the action",
        |p| p.failsafe.delay_grace,
        |p, v| p.failsafe.delay_grace = v
    ),
    float_param!(
        "FS_DLY_CLEAR",
        false,
        "failsafe",
        "delay_clear",
        None,
        "Delay within bounds this long (s) to clear",
        |p| p.failsafe.delay_clear,
        |p, v| p.failsafe.delay_clear = v
    ),
    float_param!(
        "FS_PLANT_TIMEOUT",
        false,
        "failsafe",
        "plant_timeout",
        None,
        "No vehicle state this long (s): plant link lost",
        |p| p.failsafe.plant_timeout,
        |p, v| p.failsafe.plant_timeout = v
    ),
    float_param!(
        "SR0_EXTRA1",
        false,
        "streams",
        "attitude_hz",
        None,
        "ATTITUDE, VFR_HUD rate (Hz)",
        |p| p.streams.attitude_hz,
        |p, v| p.streams.attitude_hz = v
    ),
    float_param!(
        "SR0_POSITION",
        false,
        "streams",
        "position_hz",
        None,
        "LOCAL_POSITION_NED, GLOBAL_POSITION_INT rate (Hz)",
        |p| p.streams.position_hz,
        |p, v| p.streams.position_hz = v
    ),
    float_param!(
        "SR0_EXT_STAT",
        false,
        "streams",
        "status_hz",
        None,
        "SYS_STATUS and status messages rate (Hz)",
        |p| p.streams.status_hz,
        |p, v| p.streams.status_hz = v
    ),
    float_param!(
        "SR0_TARGET",
        false,
        "streams",
        "target_hz",
        None,
        "POSITION_TARGET_* echo rate (Hz)",
        |p| p.streams.target_hz,
        |p, v| p.streams.target_hz = v
    ),
    float_param!(
        "SR0_DELAY",
        false,
        "streams",
        "delay_hz",
        None,
        "NAMED_VALUE_FLOAT delay figures rate (Hz)",
        |p| p.streams.delay_hz,
        |p, v| p.streams.delay_hz = v
    ),
    ParamDef {
        name: "SYSID_MYGCS",
        kind: MavParamType::MAV_PARAM_TYPE_INT16,
        certified: false,
        path: TomlPath {
            section: "security",
            key: "my_gcs",
            index: None,
        },
        doc: "Ground station system id (1..255): the one allowed while SYSID_ENFORCE is 1",
        get: |p| f64::from(p.security.my_gcs),
        set: |p, v| {
            p.security.my_gcs = integer("security.my_gcs", v, 1, 255)?;
            Ok(())
        },
    },
    ParamDef {
        name: "SYSID_ENFORCE",
        kind: MavParamType::MAV_PARAM_TYPE_INT8,
        certified: false,
        path: TomlPath {
            section: "security",
            key: "enforce",
            index: None,
        },
        doc: "1: only SYSID_MYGCS (and [security] allow_gcs) may change state; 0: any system",
        get: |p| f64::from(u8::from(p.security.enforce)),
        set: |p, v| {
            p.security.enforce = integer("security.enforce", v, 0, 1)? == 1;
            Ok(())
        },
    },
];

/// Every parameter, in index order.
pub fn table() -> &'static [ParamDef] {
    &TABLE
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
    (def.set)(&mut p, value).map_err(invalid)?;
    p.validate().map_err(invalid)?;
    Ok(p)
}

/// The parameters as an ArduPilot `.parm` file: a header comment, then `NAME VALUE` lines.
pub fn export_parm(params: &Params) -> String {
    let mut out = format!(
        "# rovbridge parameters for {} ({} parameters)\n",
        params.vehicle.name,
        TABLE.len()
    );
    for d in &TABLE {
        out.push_str(&format!("{:<16} {}\n", d.name, d.get(params) as f32));
    }
    out
}

/// Reads a `.parm` file: `NAME VALUE` (or `NAME,VALUE`) per line, `#` starts a comment.
pub fn parse_parm(text: &str) -> Result<Vec<(String, f64)>, RegistryError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let err = |reason: String| RegistryError::Parm {
            line: i + 1,
            reason,
        };
        let mut parts = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty());
        let (Some(name), Some(value), None) = (parts.next(), parts.next(), parts.next()) else {
            return Err(err(format!("expected `NAME VALUE`, got `{line}`")));
        };
        let v: f64 = value
            .parse()
            .map_err(|_| err(format!("`{value}` is not a number")))?;
        out.push((name.to_string(), v));
    }
    Ok(out)
}

/// Applies `(name, value)` pairs in order and validates the result once at the end; names not
/// in the registry are an error (an ArduSub file for another vehicle would be mostly that).
pub fn apply_all(params: &Params, values: &[(String, f64)]) -> Result<Params, RegistryError> {
    let mut p = params.clone();
    for (name, v) in values {
        let (_, def) = find(name).ok_or_else(|| RegistryError::Unknown(name.clone()))?;
        (def.set)(&mut p, *v).map_err(|source| RegistryError::Invalid {
            name: name.clone(),
            source,
        })?;
    }
    p.validate().map_err(|source| RegistryError::Invalid {
        name: "(file)".into(),
        source,
    })?;
    Ok(p)
}

fn same_value(a: &toml_edit::Value, b: &toml_edit::Value) -> bool {
    use toml_edit::Value as V;
    let num = |v: &V| match v {
        V::Float(f) => Some(*f.value()),
        V::Integer(i) => Some(*i.value() as f64),
        _ => None,
    };
    if let (Some(x), Some(y)) = (a.as_bool(), b.as_bool()) {
        return x == y;
    }
    match (num(a), num(b)) {
        (Some(x), Some(y)) => x == y,
        _ => match (a.as_str(), b.as_str()) {
            (Some(x), Some(y)) => x == y,
            _ => a.to_string().trim() == b.to_string().trim(),
        },
    }
}

/// Writes the registry values of `params` into the TOML text `original`, changing only the
/// values that differ and keeping every comment and the layout. Returns the new text and the
/// names of the parameters that changed.
pub fn save_into_toml(
    original: &str,
    params: &Params,
) -> Result<(String, Vec<&'static str>), RegistryError> {
    use toml_edit::{DocumentMut, Item, Table};
    let tomlerr = |e: &dyn std::fmt::Display| RegistryError::Toml(e.to_string());
    let mut doc: DocumentMut = original.parse().map_err(|e| tomlerr(&e))?;
    let fresh_text = toml::to_string(params).map_err(|e| tomlerr(&e))?;
    let fresh: DocumentMut = fresh_text.parse().map_err(|e| tomlerr(&e))?;
    // What the file says now (a key it leaves out has its default there): a missing key is
    // written only when the value differs from that.
    let before: Option<Params> = toml::from_str(original).ok();
    let mut changed = Vec::new();
    for d in &TABLE {
        let TomlPath {
            section,
            key,
            index,
        } = d.path;
        let Some(new) = fresh
            .get(section)
            .and_then(|s| s.get(key))
            .and_then(Item::as_value)
        else {
            continue; // e.g. a derived saturation box that the file leaves out
        };
        let missing = doc.get(section).and_then(|s| s.get(key)).is_none();
        if missing && before.as_ref().is_some_and(|b| d.get(b) == d.get(params)) {
            continue;
        }
        if !doc.contains_key(section) {
            doc.insert(section, Item::Table(Table::new()));
        }
        let table = doc[section]
            .as_table_like_mut()
            .ok_or_else(|| RegistryError::Toml(format!("[{section}] is not a table")))?;
        let existing = table.get_mut(key).and_then(Item::as_value_mut);
        let did = match (existing, index) {
            (None, _) => {
                table.insert(key, Item::Value(new.clone()));
                true
            }
            (Some(old), Some(i)) => {
                let (Some(old_arr), Some(new_arr)) = (old.as_array_mut(), new.as_array()) else {
                    return Err(RegistryError::Toml(format!(
                        "{section}.{key} is not an array"
                    )));
                };
                let new_el = new_arr
                    .get(i)
                    .ok_or_else(|| RegistryError::Toml(format!("{section}.{key}[{i}] missing")))?;
                match old_arr.get(i) {
                    Some(o) if same_value(o, new_el) => false,
                    Some(_) => {
                        old_arr.replace(i, new_el.clone());
                        true
                    }
                    None => {
                        return Err(RegistryError::Toml(format!("{section}.{key}[{i}] missing")))
                    }
                }
            }
            (Some(old), None) => {
                if same_value(old, new) {
                    false
                } else {
                    let decor = old.decor().clone();
                    *old = new.clone();
                    *old.decor_mut() = decor;
                    true
                }
            }
        };
        if did && !changed.contains(&d.name) {
            changed.push(d.name);
        }
    }
    Ok((doc.to_string(), changed))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bluerov2_text() -> String {
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml"))
            .unwrap()
    }

    fn bluerov2() -> Params {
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

    #[test]
    fn parm_round_trip() {
        let p = bluerov2();
        let text = export_parm(&p);
        assert!(text.lines().any(|l| l.starts_with("PD_KP_X ")));
        let values = parse_parm(&text).unwrap();
        assert_eq!(values.len(), table().len());
        let q = apply_all(&p, &values).unwrap();
        assert_eq!(q, p);
        let e = parse_parm("PD_KP_X\n").unwrap_err().to_string();
        assert!(e.contains("line 1"), "{e}");
        let e = parse_parm("# c\nPD_KP_X abc\n").unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        assert_eq!(
            parse_parm("PD_KP_X,3 # x\n").unwrap(),
            vec![("PD_KP_X".into(), 3.0)]
        );
    }

    #[test]
    fn save_changes_only_what_changed_and_keeps_comments() {
        let text = bluerov2_text();
        let p = bluerov2();
        let (same, changed) = save_into_toml(&text, &p).unwrap();
        assert!(changed.is_empty(), "{changed:?}");
        assert_eq!(same, text);
        let mut q = with_value(&p, "PD_KD_Z", 30.5).unwrap();
        q = with_value(&q, "FS_GCS_ENABLE", 4.0).unwrap();
        q = with_value(&q, "FS_GCS_TIMEOUT", 7.5).unwrap();
        let (new, changed) = save_into_toml(&text, &q).unwrap();
        assert_eq!(changed, vec!["PD_KD_Z", "FS_GCS_ENABLE", "FS_GCS_TIMEOUT"]);
        assert_eq!(Params::from_toml_str(&new).unwrap(), q);
        // Every comment line survives.
        for line in text.lines().filter(|l| l.trim_start().starts_with('#')) {
            assert!(new.contains(line), "lost comment {line}");
        }
        assert!(new.contains("kd = [31.0, 31.0, 30.5, 0.5]"), "{new}");
        assert!(new.contains("gcs_action = \"surface\""), "{new}");
        // Only three lines differ.
        let diff = text
            .lines()
            .zip(new.lines())
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(diff, 3);
    }

    #[test]
    fn save_adds_a_section_the_file_lacks() {
        let text = bluerov2_text();
        let cut = text.find("[failsafe]").unwrap();
        let end = text[cut..].find("[streams]").unwrap() + cut;
        let without = format!("{}{}", &text[..cut], &text[end..]);
        let p = Params::from_toml_str(&without).unwrap();
        let (same, changed) = save_into_toml(&without, &p).unwrap();
        assert!(
            changed.is_empty(),
            "defaults left out are not written: {changed:?}"
        );
        assert_eq!(same, without);
        let q = with_value(&p, "FS_GCS_TIMEOUT", 9.0).unwrap();
        let (new, _) = save_into_toml(&without, &q).unwrap();
        assert_eq!(Params::from_toml_str(&new).unwrap(), q);
        // Without [security], saving SYSID_* adds it.
        let cut = without.find("[security]").unwrap();
        let without = &without[..cut];
        let q = with_value(&q, "SYSID_MYGCS", 200.0).unwrap();
        let q = with_value(&q, "SYSID_ENFORCE", 1.0).unwrap();
        let (new, changed) = save_into_toml(without, &q).unwrap();
        assert!(changed.contains(&"SYSID_MYGCS") && changed.contains(&"SYSID_ENFORCE"));
        assert!(new.contains("[security]"), "{new}");
        assert_eq!(Params::from_toml_str(&new).unwrap(), q);
    }
}
