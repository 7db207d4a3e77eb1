//! Files of parameters, derived from the registry's table: ArduPilot `.parm` files (export,
//! parse, apply) and saving changed values back into the TOML parameter file without losing its
//! comments or layout (`toml_edit`).

use super::{find, table, RegistryError, TomlPath};
use crate::params::Params;

/// The parameters as an ArduPilot `.parm` file: a header comment, then `NAME VALUE` lines.
pub fn export_parm(params: &Params) -> String {
    let mut out = format!(
        "# rovbridge parameters for {} ({} parameters)\n",
        params.vehicle.name,
        table().len()
    );
    for d in table() {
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
        def.set(&mut p, *v)
            .map_err(|source| RegistryError::Invalid {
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
    for d in table() {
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
    use super::super::tests::{bluerov2, bluerov2_text};
    use super::super::with_value;
    use super::*;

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
    fn a_button_function_is_saved_into_its_element_or_a_new_section() {
        let text = bluerov2_text();
        let p = bluerov2();
        let q = with_value(&p, "BTN6_FUNCTION", 2.0).unwrap();
        let (new, changed) = save_into_toml(&text, &q).unwrap();
        assert_eq!(changed, vec!["BTN6_FUNCTION"]);
        assert!(
            new.contains("function = [0, 5, 7, 6, 4, 1, 2, 21,"),
            "{new}"
        );
        assert_eq!(Params::from_toml_str(&new).unwrap(), q);
        // A file without [buttons] has ArduSub's defaults; saving a change adds the section.
        let (start, end) = (
            text.find("[buttons]").unwrap(),
            text.find("[streams]").unwrap(),
        );
        let without = format!("{}{}", &text[..start], &text[end..]);
        assert_eq!(Params::from_toml_str(&without).unwrap(), p);
        let (new, changed) = save_into_toml(&without, &q).unwrap();
        assert_eq!(changed, vec!["BTN6_FUNCTION"]);
        assert!(new.contains("[buttons]"), "{new}");
        assert_eq!(Params::from_toml_str(&new).unwrap(), q);
    }

    #[test]
    fn a_file_without_a_section_does_not_load_and_saving_adds_it() {
        let text = bluerov2_text();
        let mut full = Params::from_toml_str(&text).unwrap();
        // The cut also drops the optional [origin] that follows [security].
        full.origin = None;
        let cut = text.find("[security]").unwrap();
        let truncated = &text[..cut];
        let e = Params::from_toml_str(truncated).unwrap_err().to_string();
        assert!(e.contains("missing field `security`"), "{e}");
        // Saving SYSID_* into a file that lacks [security] adds it.
        let q = with_value(&full, "SYSID_MYGCS", 200.0).unwrap();
        let q = with_value(&q, "SYSID_ENFORCE", 1.0).unwrap();
        let (new, changed) = save_into_toml(truncated, &q).unwrap();
        assert!(changed.contains(&"SYSID_MYGCS") && changed.contains(&"SYSID_ENFORCE"));
        assert!(new.contains("[security]"), "{new}");
        assert_eq!(Params::from_toml_str(&new).unwrap(), q);
    }
}
