//! The Blue Robotics T200 thruster: bollard thrust against ESC pulse width, and its inverse
//! (pure).
//!
//! Data: Blue Robotics, "T200 Public Performance Data 10-20V, September 2019"
//! (<https://cad.bluerobotics.com/T200-Public-Performance-Data-10-20V-September-2019.xlsx>, linked
//! from the T200's technical details; Basic ESC R3, BLHeli_S 16.6, static bollard thrust), the
//! **16 V sheet**, column "Force (Kg f)", 1100 to 1900 µs in steps of 4 µs. The values are as
//! transcribed from that workbook (sha256 1399b76d...285085) in Tonyc310/px4-uuv-sim
//! (`src/uuv_dynamics/src/thrusters.cpp`), converted here with standard gravity (9.80665 N/kgf).
//! Its end points, 5.245 kgf = 51.44 N forward at 1900 µs and 4.069 kgf = 39.91 N reverse at
//! 1100 µs, are the `max_forward` / `max_reverse` of params/bluerov2.toml (51.4 N, 39.9 N). The
//! dead band (zero thrust from 1472 to 1528 µs) is the data's own; the table is monotone, so the
//! inverse is a function.
//!
//! Between points the thrust is interpolated linearly; [`T200::thrust`] and
//! [`T200::pwm_for`] are exact inverses of each other outside the dead band.

/// The first pulse width of the table (µs).
pub const PWM_MIN: f64 = 1100.0;
/// The last pulse width of the table (µs).
pub const PWM_MAX: f64 = 1900.0;
/// Pulse width step of the table (µs).
pub const PWM_STEP: f64 = 4.0;
/// Standard gravity (N per kgf), by the unit's definition.
pub const NEWTONS_PER_KGF: f64 = 9.80665;

/// Blue Robotics' T200 data at 16 V (kgf), 1100..=1900 µs every 4 µs.
const KGF_16V: [f64; 201] = [
    -4.069476, -4.050577, -4.023361, -3.964394, -3.900891, -3.869140, -3.823781, -3.801101,
    -3.751206, -3.714918, -3.655952, -3.587913, -3.519874, -3.451835, -3.397404, -3.311222,
    -3.252255, -3.202360, -3.107105, -3.039066, -2.993707, -2.939276, -2.862166, -2.821342,
    -2.771447, -2.707944, -2.658049, -2.580938, -2.549187, -2.508364, -2.453933, -2.381358,
    -2.354142, -2.277032, -2.236209, -2.195385, -2.118275, -2.081987, -2.023020, -1.977661,
    -1.941374, -1.859727, -1.814368, -1.764473, -1.700970, -1.669219, -1.610252, -1.555821,
    -1.514997, -1.487782, -1.437887, -1.397063, -1.347168, -1.301809, -1.256450, -1.202019,
    -1.161196, -1.120372, -1.102229, -1.052333, -1.020582, -0.979759, -0.943471, -0.902648,
    -0.870897, -0.821002, -0.784714, -0.743891, -0.716675, -0.680388, -0.648637, -0.616885,
    -0.580598, -0.539774, -0.512559, -0.480808, -0.444520, -0.417305, -0.385553, -0.353802,
    -0.322050, -0.294835, -0.258547, -0.235868, -0.208652, -0.181437, -0.149685, -0.127006,
    -0.104326, -0.086182, -0.068039, -0.049895, -0.036287, 0.000000, 0.000000, 0.000000, 0.000000,
    0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000, 0.000000,
    0.000000, 0.000000, 0.040823, 0.054431, 0.077111, 0.099790, 0.127006, 0.154221, 0.181437,
    0.217724, 0.249476, 0.290299, 0.322050, 0.358338, 0.399161, 0.435448, 0.471736, 0.512559,
    0.557918, 0.603277, 0.639565, 0.680388, 0.721211, 0.775642, 0.816466, 0.870897, 0.907184,
    0.948007, 0.993366, 1.034190, 1.097693, 1.143052, 1.183875, 1.238306, 1.279129, 1.329025,
    1.387992, 1.437887, 1.483246, 1.537677, 1.587572, 1.651075, 1.691898, 1.759937, 1.823440,
    1.877871, 1.932302, 1.991269, 2.045700, 2.122811, 2.177242, 2.218065, 2.277032, 2.381358,
    2.431253, 2.517436, 2.576403, 2.653513, 2.730624, 2.757839, 2.839486, 2.889381, 2.975564,
    3.052674, 3.107105, 3.170608, 3.215967, 3.302150, 3.374724, 3.420084, 3.510802, 3.606056,
    3.683167, 3.737598, 3.819245, 3.887283, 3.955322, 4.059648, 4.145831, 4.254693, 4.304588,
    4.381699, 4.508704, 4.526848, 4.649318, 4.708285, 4.785396, 4.835291, 4.930545, 5.012192,
    5.075694, 5.143733, 5.175485, 5.220844, 5.245035,
];

/// The thrust curve of one T200 at a given supply, as a monotone table (N against µs).
#[derive(Debug, Clone, PartialEq)]
pub struct T200 {
    /// Thrust (N) at `PWM_MIN + k * PWM_STEP`, non-decreasing in k.
    thrust: Vec<f64>,
}

impl T200 {
    /// The curve at 16 V, Blue Robotics' data as it stands (see the module doc).
    pub fn at_16v() -> Self {
        Self {
            thrust: KGF_16V.iter().map(|k| k * NEWTONS_PER_KGF).collect(),
        }
    }

    /// Largest forward thrust (N).
    pub fn max_forward(&self) -> f64 {
        self.thrust[self.thrust.len() - 1]
    }

    /// Largest reverse thrust (N, positive).
    pub fn max_reverse(&self) -> f64 {
        -self.thrust[0]
    }

    /// Thrust (N) at pulse width `pwm` (µs), clamped to the table's range.
    pub fn thrust(&self, pwm: f64) -> f64 {
        let pos = ((pwm.clamp(PWM_MIN, PWM_MAX) - PWM_MIN) / PWM_STEP).max(0.0);
        let k = (pos.floor() as usize).min(self.thrust.len() - 2);
        let frac = pos - k as f64;
        self.thrust[k] + (self.thrust[k + 1] - self.thrust[k]) * frac
    }

    /// The slope dF/dpwm (N/µs) at `pwm` (the right-hand slope at a table point).
    pub fn slope(&self, pwm: f64) -> f64 {
        let pos = ((pwm.clamp(PWM_MIN, PWM_MAX) - PWM_MIN) / PWM_STEP).max(0.0);
        let k = (pos.floor() as usize).min(self.thrust.len() - 2);
        (self.thrust[k + 1] - self.thrust[k]) / PWM_STEP
    }

    /// The pulse width (µs) giving `thrust` (N): inside the dead band 1500 µs, beyond the
    /// curve's ends 1100 / 1900 µs; elsewhere the exact inverse of [`T200::thrust`] (the pulse
    /// nearest 1500 µs where thrust is reached, so that the dead band's edge is where thrust
    /// starts).
    pub fn pwm_for(&self, thrust: f64) -> f64 {
        if !thrust.is_finite() || thrust == 0.0 {
            return 1500.0;
        }
        let t = &self.thrust;
        if thrust >= self.max_forward() {
            return PWM_MAX;
        }
        if thrust <= t[0] {
            return PWM_MIN;
        }
        let at = |k: usize| PWM_MIN + k as f64 * PWM_STEP;
        if thrust > 0.0 {
            // First segment [k, k+1] with t[k] < thrust <= t[k+1].
            let k = t.partition_point(|&v| v < thrust) - 1;
            at(k) + PWM_STEP * (thrust - t[k]) / (t[k + 1] - t[k])
        } else {
            // Last segment [k, k+1] with t[k] <= thrust < t[k+1].
            let k = t.partition_point(|&v| v <= thrust) - 1;
            at(k) + PWM_STEP * (thrust - t[k]) / (t[k + 1] - t[k])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn end_points_dead_band_and_hand_computed_points() {
        let c = T200::at_16v();
        // 5.245035 and 4.069476 kgf: the 16 V sheet's ends.
        assert!((c.thrust(1900.0) - 5.245035 * 9.80665).abs() < 1e-9);
        assert!((c.thrust(1100.0) + 4.069476 * 9.80665).abs() < 1e-9);
        assert!((c.max_forward() - 51.436).abs() < 1e-3);
        assert!((c.max_reverse() - 39.908).abs() < 1e-3);
        for pwm in [1472.0, 1480.0, 1500.0, 1520.0, 1528.0] {
            assert_eq!(c.thrust(pwm), 0.0, "dead band at {pwm}");
        }
        assert!(c.thrust(1468.0) < 0.0 && c.thrust(1532.0) > 0.0);
        // 1700 µs is table point 150: 1.823440 kgf.
        assert!((c.thrust(1700.0) - 1.823440 * 9.80665).abs() < 1e-9);
        // 1300 µs is point 50: -1.437887 kgf.
        assert!((c.thrust(1300.0) + 1.437887 * 9.80665).abs() < 1e-9);
        // Halfway between 1532 (0.040823) and 1536 (0.054431).
        let mid = (0.040823 + 0.054431) / 2.0 * 9.80665;
        assert!((c.thrust(1534.0) - mid).abs() < 1e-9);
    }

    #[test]
    fn the_table_is_monotone() {
        assert!(KGF_16V.windows(2).all(|w| w[1] >= w[0]));
    }

    #[test]
    fn inverse_round_trips_outside_the_dead_band() {
        let c = T200::at_16v();
        let mut pwm = 1100.0;
        while pwm <= 1900.0 {
            let f = c.thrust(pwm);
            if f != 0.0 && pwm < 1899.0 {
                let back = c.pwm_for(f);
                assert!(
                    (c.thrust(back) - f).abs() < 1e-9,
                    "{pwm}: {f} N -> {back} µs"
                );
            }
            pwm += 0.7;
        }
        assert_eq!(c.pwm_for(0.0), 1500.0);
        assert_eq!(c.pwm_for(100.0), 1900.0);
        assert_eq!(c.pwm_for(-100.0), 1100.0);
        // The smallest thrusts sit at the dead band's edges.
        assert!((c.pwm_for(1e-6) - 1528.0).abs() < 1e-3);
        assert!((c.pwm_for(-1e-6) - 1472.0).abs() < 1e-3);
    }
}
