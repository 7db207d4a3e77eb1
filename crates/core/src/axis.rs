//! The four axes the bridge controls: x, y, z (NED, m) and yaw (rad). Roll and pitch are not
//! controlled by the PD law. Per-axis arrays (`[T; 4]`) are indexed by [`Axis::index`]; the
//! 6-DOF vectors eta, nu and tau by [`Axis::dof`].

use serde::{Deserialize, Serialize};
use std::fmt;

/// A controlled axis (by its name in files and JSON: `x`, `y`, `z`, `yaw`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// North (world) / surge (body), m.
    X,
    /// East (world) / sway (body), m.
    Y,
    /// Down (world) / heave (body), m.
    Z,
    /// Heading, rad.
    Yaw,
}

/// The axes' names, in [`Axis::ALL`] order, as files, messages and reports spell them.
pub const AXIS_NAMES: [&str; 4] = [
    Axis::X.name(),
    Axis::Y.name(),
    Axis::Z.name(),
    Axis::Yaw.name(),
];

impl Axis {
    /// Every controlled axis, in the order of per-axis arrays.
    pub const ALL: [Axis; 4] = [Axis::X, Axis::Y, Axis::Z, Axis::Yaw];

    /// The position in a per-axis array `[T; 4]`.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The position in a 6-DOF vector (eta, nu, tau): x, y, z are 0, 1, 2; yaw is 5.
    pub const fn dof(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
            Axis::Yaw => 5,
        }
    }

    /// The axis at per-axis array position `i` (0..4).
    pub fn from_index(i: usize) -> Option<Axis> {
        Self::ALL.get(i).copied()
    }

    /// The name: `x`, `y`, `z` or `yaw`.
    pub const fn name(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
            Axis::Yaw => "yaw",
        }
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_and_dofs_follow_the_axes() {
        let idx: Vec<usize> = Axis::ALL.iter().map(|a| a.index()).collect();
        assert_eq!(idx, [0, 1, 2, 3]);
        let dof: Vec<usize> = Axis::ALL.iter().map(|a| a.dof()).collect();
        assert_eq!(dof, [0, 1, 2, 5]);
        for a in Axis::ALL {
            assert_eq!(Axis::from_index(a.index()), Some(a));
            assert_eq!(AXIS_NAMES[a.index()], a.to_string());
        }
        assert_eq!(Axis::from_index(4), None);
    }
}
