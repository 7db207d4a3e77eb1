//! The trajectory CSV: one line per state sample (time, pose eta in the world frame, body
//! velocity nu), as `rov-sitl --trajectory FILE` writes it and `rovbridge plot` reads it.

use crate::control::StateSample;
use nalgebra::Vector6;

/// Header line of a trajectory CSV: time (s), eta (m, rad), nu (m/s, rad/s).
pub const CSV_HEADER: &str = "t,x,y,z,roll,pitch,yaw,u,v,w,p,q,r";

/// Number of fields of a trajectory CSV line.
pub const CSV_FIELDS: usize = 13;

/// One line of a trajectory CSV (no newline) for a sample taken at `t` seconds.
pub fn csv_line(t: f64, s: &StateSample) -> String {
    let mut out = format!("{t}");
    for x in s.eta.iter().chain(s.nu.iter()) {
        out.push(',');
        out.push_str(&x.to_string());
    }
    out
}

/// One state sample read from a trajectory CSV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectorySample {
    /// Time (s).
    pub t: f64,
    /// eta = [x, y, z, roll, pitch, yaw] (m, rad), world frame.
    pub eta: Vector6<f64>,
    /// nu = [u, v, w, p, q, r] (m/s, rad/s), body frame.
    pub nu: Vector6<f64>,
}

/// A trajectory CSV that cannot be read; the message names the (1-based) line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct TrajectoryError(String);

/// Returns a [`TrajectoryError`] with a formatted message.
macro_rules! fail {
    ($($arg:tt)*) => {
        return Err(TrajectoryError(format!($($arg)*)))
    };
}

/// Parses a trajectory CSV: an optional [`CSV_HEADER`] line, then one line of
/// [`CSV_FIELDS`] finite numbers per sample with non-decreasing time. Blank lines and lines
/// starting with `#` are skipped. Errors name the (1-based) line.
pub fn parse_trajectory(text: &str) -> Result<Vec<TrajectorySample>, TrajectoryError> {
    let names: Vec<&str> = CSV_HEADER.split(',').collect();
    let mut out: Vec<TrajectorySample> = Vec::new();
    let mut seen_data = false;
    for (i, raw) in text.lines().enumerate() {
        let n = i + 1;
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if !seen_data && fields == names {
            seen_data = true;
            continue;
        }
        seen_data = true;
        if fields.len() != CSV_FIELDS {
            fail!(
                "line {n}: expected {CSV_FIELDS} comma-separated fields ({CSV_HEADER}), found {}",
                fields.len()
            );
        }
        let mut v = [0.0; CSV_FIELDS];
        for (k, f) in fields.iter().enumerate() {
            v[k] = match f.parse::<f64>() {
                Ok(x) if x.is_finite() => x,
                Ok(_) => fail!("line {n}, field {}: {f:?} is not finite", names[k]),
                Err(_) => fail!("line {n}, field {}: {f:?} is not a number", names[k]),
            };
        }
        let s = TrajectorySample {
            t: v[0],
            eta: Vector6::from_column_slice(&v[1..7]),
            nu: Vector6::from_column_slice(&v[7..13]),
        };
        if let Some(prev) = out.last() {
            if s.t < prev.t {
                fail!("line {n}: time {} is before the previous {}", s.t, prev.t);
            }
        }
        out.push(s);
    }
    if out.is_empty() {
        fail!("no samples (expected a {CSV_HEADER} header and one line per sample)");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trips_and_names_bad_lines() {
        let s = StateSample {
            stamp: crate::control::Stamp(0),
            eta: Vector6::new(1.0, 2.0, 3.0, 0.1, 0.2, -0.3),
            nu: Vector6::new(0.5, 0.0, -0.5, 0.0, 0.01, 0.02),
        };
        let text = format!(
            "{CSV_HEADER}\n{}\n\n# note\n{}\n",
            csv_line(0.0, &s),
            csv_line(0.02, &s)
        );
        let v = parse_trajectory(&text).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v[1].t, 0.02);
        assert_eq!(v[0].eta, s.eta);
        assert_eq!(v[0].nu, s.nu);
        let bad = format!("{CSV_HEADER}\n{}\n1,2,3\n", csv_line(0.0, &s));
        let e = format!("{:#}", parse_trajectory(&bad).unwrap_err());
        assert!(e.contains("line 3") && e.contains("found 3"), "{e}");
        let bad = format!("{}\n{}", csv_line(1.0, &s), csv_line(0.5, &s));
        let e = format!("{:#}", parse_trajectory(&bad).unwrap_err());
        assert!(e.contains("line 2"), "{e}");
        let e = format!(
            "{:#}",
            parse_trajectory(&format!("{CSV_HEADER}\n")).unwrap_err()
        );
        assert!(e.contains("no samples"), "{e}");
    }
}
