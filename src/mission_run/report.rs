//! The mission runner's verdict as a CI system reads it: the JSON report and JUnit XML (one
//! test case per waypoint and one for the mission), and the exit code (pure).
//!
//! Nothing in a report depends on the wall clock, so two lockstep runs with the same seed write
//! the same bytes.

use serde::Serialize;

/// Why a mission failed; each kind has its own exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// A waypoint not reached in time, or the mission's time limit.
    Timeout,
    /// The vehicle refused: the upload, arming, a mode, or a target (the certificate's
    /// decision); or the plan is too far from the start.
    Refused,
    /// The vehicle announced a failsafe.
    Failsafe,
    /// The tilt or speed envelope was broken.
    Envelope,
}

impl FailureKind {
    /// The process's exit code for this failure (0 is a pass, 1 an error before any flight).
    pub fn exit_code(self) -> i32 {
        match self {
            Self::Timeout => 10,
            Self::Refused => 11,
            Self::Failsafe => 12,
            Self::Envelope => 13,
        }
    }
}

/// Why the mission failed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Failure {
    /// The kind (and exit code).
    pub kind: FailureKind,
    /// In words.
    pub reason: String,
    /// When (simulated s).
    pub at_s: f64,
}

/// One waypoint of the mission.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WaypointReport {
    /// Mission sequence number (home is 0).
    pub seq: u16,
    /// Its command, as MAVLink names it.
    pub command: String,
    /// Its position in the local NED frame (m) from the start.
    pub local_ned: [f64; 3],
    /// Whether the vehicle reported it reached (MISSION_ITEM_REACHED).
    pub reached: bool,
    /// When it was reached (simulated s).
    pub reached_at_s: Option<f64>,
    /// The closest the vehicle came to it (m, true position of the simulated plant).
    pub closest_approach_m: f64,
    /// The vehicle's decision on its target: the certificate's words on acceptance, or the
    /// refusal.
    pub decision: Option<String>,
}

/// A failsafe the vehicle announced.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FailsafeReport {
    /// When (simulated s).
    pub at_s: f64,
    /// What the vehicle said.
    pub text: String,
}

/// The report of one flight.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// The mission file, as given.
    pub mission: String,
    /// The link model's seed.
    pub seed: u64,
    /// Whether it passed.
    pub passed: bool,
    /// Why not.
    pub failure: Option<Failure>,
    /// The process's exit code.
    pub exit_code: i32,
    /// Simulated time flown (s).
    pub sim_time_s: f64,
    /// Where the vehicle started: latitude, longitude (deg).
    pub start: [f64; 2],
    /// Per waypoint.
    pub waypoints: Vec<WaypointReport>,
    /// The largest round-trip delay the bridge measured (ms).
    pub max_delay_ms: Option<f64>,
    /// The largest tilt (deg, from vertical) of the simulated plant.
    pub max_tilt_deg: f64,
    /// The largest speed (m/s) of the simulated plant.
    pub max_speed_mps: f64,
    /// The failsafes announced.
    pub failsafes: Vec<FailsafeReport>,
    /// The plant corner flown (`--plant-corners`); absent for the nominal plant.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant: Option<super::corners::PlantCorner>,
}

/// Rounds to `digits` decimals (reports stay readable; identical inputs stay identical).
pub fn round(x: f64, digits: i32) -> f64 {
    let k = 10f64.powi(digits);
    (x * k).round() / k
}

impl Report {
    /// As pretty JSON, with a final newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("a report serializes");
        s.push('\n');
        s
    }

    /// As JUnit XML: a test suite named after the mission, one test case per waypoint and one
    /// for the mission as a whole.
    pub fn to_junit(&self) -> String {
        let mut cases: Vec<JunitCase> = self
            .waypoints
            .iter()
            .map(|w| JunitCase {
                name: format!("waypoint {} ({})", w.seq, w.command),
                time_s: w.reached_at_s.unwrap_or(self.sim_time_s),
                failure: (!w.reached).then(|| {
                    format!(
                        "not reached: closest approach {:.2} m{}",
                        w.closest_approach_m,
                        w.decision
                            .as_ref()
                            .map(|d| format!("; {d}"))
                            .unwrap_or_default()
                    )
                }),
            })
            .collect();
        cases.push(JunitCase {
            name: "mission".into(),
            time_s: self.sim_time_s,
            failure: self
                .failure
                .as_ref()
                .map(|f| format!("{:?}: {}", f.kind, f.reason)),
        });
        junit(&self.mission, &cases)
    }

    /// How bad this run is, for the worst case of a sweep: any failure is worse than any pass
    /// (the earlier the worse); among passes, the larger delay, tilt and time.
    pub fn badness(&self) -> (bool, f64, f64, f64, f64) {
        let failed_early = self.failure.as_ref().map_or(0.0, |f| -f.at_s);
        (
            !self.passed,
            failed_early,
            self.max_delay_ms.unwrap_or(0.0),
            self.max_tilt_deg,
            self.sim_time_s,
        )
    }
}

/// One JUnit test case.
#[derive(Debug, Clone, PartialEq)]
pub struct JunitCase {
    /// Its name.
    pub name: String,
    /// Its time (simulated s).
    pub time_s: f64,
    /// Its failure message, if it failed.
    pub failure: Option<String>,
}

/// A JUnit XML document of one test suite.
pub fn junit(suite: &str, cases: &[JunitCase]) -> String {
    let suite = xml_escape(suite);
    let mut body = String::new();
    for c in cases {
        body.push_str(&format!(
            "    <testcase classname=\"{suite}\" name=\"{}\" time=\"{:.3}\"",
            xml_escape(&c.name),
            c.time_s
        ));
        match &c.failure {
            Some(f) => body.push_str(&format!(
                ">\n      <failure message=\"{}\"/>\n    </testcase>\n",
                xml_escape(f)
            )),
            None => body.push_str("/>\n"),
        }
    }
    let failures = cases.iter().filter(|c| c.failure.is_some()).count();
    let time: f64 = cases.iter().map(|c| c.time_s).fold(0.0, f64::max);
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites>\n  <testsuite name=\"{suite}\" \
         tests=\"{}\" failures=\"{failures}\" errors=\"0\" time=\"{time:.3}\">\n{body}  \
         </testsuite>\n</testsuites>\n",
        cases.len()
    )
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(passed: bool) -> Report {
        Report {
            mission: "a<b>.plan".into(),
            seed: 1,
            passed,
            failure: (!passed).then(|| Failure {
                kind: FailureKind::Refused,
                reason: "above the surface".into(),
                at_s: 3.0,
            }),
            exit_code: if passed { 0 } else { 11 },
            sim_time_s: 12.5,
            start: [47.0, 8.0],
            waypoints: vec![WaypointReport {
                seq: 1,
                command: "MAV_CMD_NAV_WAYPOINT".into(),
                local_ned: [1.0, 0.0, 1.0],
                reached: passed,
                reached_at_s: passed.then_some(10.0),
                closest_approach_m: 0.1,
                decision: Some("global ok (0.02)".into()),
            }],
            max_delay_ms: Some(40.0),
            max_tilt_deg: 2.0,
            max_speed_mps: 0.3,
            failsafes: vec![],
            plant: None,
        }
    }

    #[test]
    fn junit_counts_failures_and_escapes() {
        let ok = report(true).to_junit();
        assert!(ok.contains("tests=\"2\" failures=\"0\""), "{ok}");
        assert!(ok.contains("a&lt;b&gt;.plan"), "{ok}");
        let bad = report(false).to_junit();
        assert!(bad.contains("failures=\"2\""), "{bad}");
        assert!(bad.contains("Refused: above the surface"), "{bad}");
    }

    #[test]
    fn a_failure_is_worse_than_a_pass() {
        assert!(report(false).badness() > report(true).badness());
    }
}
