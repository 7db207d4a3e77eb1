//! Ground-station compatibility with real pymavlink (tests/python/gcs_compat.py) against
//! `rovbridge sim --lockstep`: parameters (list, set, refusal, re-certification, save into the
//! TOML with its comments), GLOBAL_INT targets, DO_REPOSITION, a 3-waypoint mission, and the
//! `--tlog` it leaves, read back by pymavlink's mavlogdump.
//!
//! The bridge listens (`--gcs udpin:127.0.0.1:0`) and the script connects to the port from its
//! ready line, so no port is picked and dropped. Each test works on a scratch copy of
//! params/bluerov2.toml (with its cached certificates), so saving and re-certifying never touch
//! the repository. Real pymavlink from the project's `.venv` (made by `scripts/test`).

use rovbridge_testkit as common;

use common::*;
use std::path::Path;
use std::time::Duration;

/// Starts `rovbridge sim --lockstep` on `params`, listening for the ground station.
async fn start(params: &Path, extra: &[&str]) -> (Proc, String) {
    let mut args = sim_args(params, "udpin:127.0.0.1:0", &["--lockstep"]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let sim = spawn_ready(&rovbridge_bin(), &args).await;
    let gcs = ready_field(&sim.ready, "gcs");
    (sim, gcs)
}

/// Runs the script's `scenario` against the bridge at `gcs`; panics with its output on failure.
async fn script(scenario: &str, gcs: &str) -> String {
    let connect = format!("udpout:{gcs}");
    run_scenario(
        "gcs_compat.py",
        scenario,
        &connect,
        Duration::from_secs(400),
    )
    .await
}

#[tokio::test]
async fn pymavlink_parameters_round_trip_refuse_recertify_and_save() {
    let params = scratch_params("gcs-params");
    let dir = params.parent().unwrap().to_path_buf();
    let before = std::fs::read_to_string(&params).unwrap();
    let (sim, gcs) = start(&params, &[]).await;
    script("params", &gcs).await;
    sim.stop().await;
    let after = std::fs::read_to_string(&params).unwrap();
    assert!(after.contains("kd = [31.0, 31.0, 30.0, 0.5]"), "{after}");
    assert!(after.contains("gcs_timeout = 7.0"), "{after}");
    assert!(
        after.contains("kp = [60.0, 60.0, 60.0, 1.0]"),
        "refused values not saved"
    );
    for line in before.lines().filter(|l| l.trim_start().starts_with('#')) {
        assert!(after.contains(line), "comment lost: {line}");
    }
    let changed = before
        .lines()
        .zip(after.lines())
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(changed, 2, "only the two saved values change");
    rovbridge::params::Params::load(&params).expect("the saved file loads");
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn pymavlink_global_target_reposition_and_mission_with_tlog() {
    let params = scratch_params("gcs-flight");
    let dir = params.parent().unwrap().to_path_buf();
    let tlog = dir.join("flight.tlog");
    let tlog_arg = tlog.display().to_string();
    let (sim, gcs) = start(&params, &["--tlog", &tlog_arg]).await;
    script("flight", &gcs).await;
    sim.stop().await;

    // pymavlink's own reader parses the log, both directions included.
    let out = tokio::process::Command::new(python())
        .args([
            "-m",
            "pymavlink.tools.mavlogdump",
            "--show-source",
            "--types",
        ])
        .arg("MISSION_ITEM_REACHED,MISSION_COUNT,HEARTBEAT")
        .arg(&tlog)
        .output();
    let out = tokio::time::timeout(Duration::from_secs(60), out)
        .await
        .expect("mavlogdump finishes")
        .expect("python runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let reached = text
        .lines()
        .filter(|l| l.contains("MISSION_ITEM_REACHED"))
        .count();
    assert_eq!(reached, 3, "{text}");
    assert!(
        text.lines()
            .any(|l| l.contains("MISSION_COUNT") && l.contains("srcSystem=255")),
        "the ground station's own messages are logged too:\n{text}"
    );
    assert!(
        text.lines()
            .any(|l| l.contains("HEARTBEAT") && l.contains("srcSystem=1")),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `rovbridge params ARGS...`; returns (success, stderr).
async fn params_cli(args: &[&str]) -> (bool, String) {
    let out = tokio::process::Command::new(rovbridge_bin())
        .arg("params")
        .args(args)
        .current_dir(root())
        .output();
    let out = tokio::time::timeout(Duration::from_secs(120), out)
        .await
        .expect("rovbridge params finishes")
        .expect("rovbridge runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

#[tokio::test]
async fn params_export_and_import_parm_files() {
    let params = scratch_params("parm");
    let dir = params.parent().unwrap().to_path_buf();
    let p = params.display().to_string();
    let parm = dir.join("sub.parm");
    let f = parm.display().to_string();
    let (ok, err) = params_cli(&["export", &f, "--params", &p]).await;
    assert!(ok, "{err}");
    let exported = std::fs::read_to_string(&parm).unwrap();
    assert!(exported
        .lines()
        .any(|l| l.split_whitespace().collect::<Vec<_>>() == ["PD_KP_X", "60"]));

    // Edit two values the ArduPilot way and import them back.
    let edited: String = exported
        .lines()
        .map(|l| match l.split_whitespace().next() {
            Some("FS_GCS_TIMEOUT") => "FS_GCS_TIMEOUT 8 # longer tether\n".to_string(),
            Some("PD_KD_Y") => "PD_KD_Y,30\n".to_string(),
            _ => format!("{l}\n"),
        })
        .collect();
    assert_ne!(edited, exported);
    std::fs::write(&parm, &edited).unwrap();
    let before = std::fs::read_to_string(&params).unwrap();
    let (ok, err) = params_cli(&["import", &f, "--params", &p]).await;
    assert!(ok, "{err}");
    assert!(
        err.contains("PD_KD_Y") && err.contains("FS_GCS_TIMEOUT"),
        "{err}"
    );
    let after = std::fs::read_to_string(&params).unwrap();
    assert!(after.contains("kd = [31.0, 30.0, 31.0, 0.5]"), "{after}");
    assert!(after.contains("gcs_timeout = 8.0"), "{after}");
    for line in before.lines().filter(|l| l.trim_start().starts_with('#')) {
        assert!(after.contains(line), "comment lost: {line}");
    }

    // Refusals leave the file alone: a bad value, an unknown name, an uncertifiable gain.
    for (text, why) in [
        ("PD_KP_X -1\n", "control.kp[0]"),
        ("NOT_A_PARAM 1\n", "unknown parameter"),
        ("PD_KP_YAW 4\n", "uncertifiable"),
    ] {
        std::fs::write(&parm, text).unwrap();
        let (ok, err) = params_cli(&["import", &f, "--params", &p]).await;
        assert!(!ok && err.contains(why), "{text}: {err}");
        assert_eq!(std::fs::read_to_string(&params).unwrap(), after);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
