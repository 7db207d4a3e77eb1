//! MAVProxy, headless, against `rovbridge sim --lockstep`: commands go into its stdin one at a
//! time, each when MAVProxy's output shows the previous one done (never after a fixed sleep).
//! It connects, downloads the parameters (its FTP attempt is NAKed at once and it falls back to
//! PARAM_REQUEST_LIST), switches to GUIDED, arms, loads a 3-waypoint mission and lists it back.
//!
//! Real MAVProxy (headless, installed without its GUI dependencies) from the project's `.venv`
//! (made by `scripts/test`).

use rovbridge_testkit as common;

use common::*;
use std::process::Stdio;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader, Lines};
use tokio::process::{ChildStdout, Command};

/// MAVProxy's stdout, line by line, with everything seen so far kept for failure reports.
struct Output {
    lines: Lines<BufReader<ChildStdout>>,
    seen: String,
}

impl Output {
    /// Waits (at most `within`) for a line containing `needle`; returns it.
    async fn wait(&mut self, needle: &str, within: Duration) -> String {
        let found = tokio::time::timeout(within, async {
            while let Ok(Some(line)) = self.lines.next_line().await {
                self.seen.push_str(&line);
                self.seen.push('\n');
                if line.contains(needle) {
                    return Some(line);
                }
            }
            None
        })
        .await;
        match found {
            Ok(Some(line)) => line,
            _ => panic!(
                "MAVProxy never printed {needle:?} within {within:?}; output:\n{}",
                self.seen
            ),
        }
    }
}

const MISSION: &str = "QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.3977418\t8.5455938\t0\t1
1\t0\t3\t16\t0\t0.1\t0\t0\t47.3977508\t8.5455938\t-1\t1
2\t0\t3\t16\t0\t0.1\t0\t0\t47.3977508\t8.5456072\t-1\t1
3\t0\t3\t16\t0\t0.1\t0\t0\t47.3977418\t8.5456072\t-1.5\t1
";

#[tokio::test]
async fn mavproxy_connects_loads_params_arms_guided_and_loads_a_mission() {
    let dir = std::env::temp_dir().join(format!("rovbridge-mavproxy-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mission = dir.join("mission.txt");
    std::fs::write(&mission, MISSION).unwrap();
    let args = vec![
        "sim".to_string(),
        "--params".into(),
        default_params().display().to_string(),
        "--gcs".into(),
        "udpin:127.0.0.1:0".into(),
        "--sitl".into(),
        sitl_bin().display().to_string(),
        "--lockstep".into(),
    ];
    let _sim = spawn_ready(&rovbridge_bin(), &args).await;
    let gcs = ready_field(&_sim.ready, "gcs");

    let mut mp = Command::new(python())
        .args(["-m", "MAVProxy.mavproxy"])
        .arg(format!("--master=udpout:{gcs}"))
        .args(["--source-system=255", "--nowait"])
        .arg(format!("--state-basedir={}", dir.display()))
        .current_dir(&dir)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .expect("MAVProxy starts");
    let mut stdin = mp.stdin.take().unwrap();
    let mut out = Output {
        lines: BufReader::new(mp.stdout.take().unwrap()).lines(),
        seen: String::new(),
    };
    let t = Duration::from_secs(30);

    out.wait("Detected vehicle 1:1", t).await;
    let count = rovbridge::registry::table().len();
    let got = out.wait(&format!("Received {count} parameters"), t).await;
    assert!(
        !got.contains("ftp"),
        "parameters came over PARAM_VALUE: {got}"
    );

    stdin.write_all(b"mode GUIDED\n").await.unwrap();
    out.wait("DO_SET_MODE: ACCEPTED", t).await;
    out.wait("Mode GUIDED", t).await;

    stdin.write_all(b"arm throttle\n").await.unwrap();
    out.wait("COMPONENT_ARM_DISARM: ACCEPTED", t).await;

    let load = format!("wp load {}\n", mission.display());
    stdin.write_all(load.as_bytes()).await.unwrap();
    out.wait("AP: Mission stored: 3 waypoints", t).await;
    out.wait("MISSION_ACK: TYPE_MISSION: ACCEPTED", t).await;

    stdin.write_all(b"wp list\n").await.unwrap();
    out.wait("Saved 4 waypoints", t).await;
    // The listing printed the items back: item 3's latitude and its depth as -1.5 m altitude.
    assert!(
        out.seen.contains("16 3 47.3977418") && out.seen.contains("-1.500000"),
        "{}",
        out.seen
    );

    stdin.write_all(b"exit\n").await.unwrap();
    let _ = tokio::time::timeout(Duration::from_secs(10), mp.wait()).await;
    let _ = std::fs::remove_dir_all(&dir);
}
