//! Process level (issue 13, case 7): MAV_CMD_PREFLIGHT_STORAGE writes the parameter file back
//! without changing what the owner decided about it: a read-only file is refused with a FAILED
//! ack and the reason, a symlink stays a symlink to its updated target, the mode is kept, and
//! no temporary file is left behind. A file cut short, or durations out of their range, keep
//! the bridge from starting, and the same values are refused over PARAM_SET.

use rovbridge_testkit as common;

use common::*;
use mavlink::dialects::common::*;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::time::Duration;

fn mode(p: &Path) -> u32 {
    std::fs::metadata(p).unwrap().permissions().mode() & 0o7777
}

/// Starts `rovbridge sim --lockstep` on `params`, sets FS_GCS_TIMEOUT to 7.5 and asks for the
/// parameters to be saved; returns the ACK's result and the status texts that came with it.
async fn set_and_save(params: &Path, gcs: &mut Gcs) -> (Proc, MavResult, Vec<String>) {
    let sim = spawn_ready(
        &rovbridge_bin(),
        &sim_args(params, &gcs.addr(), &["--lockstep"]),
    )
    .await;
    gcs.wait_heartbeat().await;
    assert_eq!(gcs.param_set("FS_GCS_TIMEOUT", 7.5).await, 7.5);
    gcs.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_PREFLIGHT_STORAGE,
        param1: 1.0,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    let mut texts = Vec::new();
    let r = gcs
        .wait_for(
            Duration::from_secs(10),
            "PREFLIGHT_STORAGE ACK",
            |m| match m {
                MavMessage::STATUSTEXT(t) => {
                    texts.push(String::from_utf8_lossy(&t.text[..]).to_string());
                    None
                }
                MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_PREFLIGHT_STORAGE => {
                    Some(a.result)
                }
                _ => None,
            },
        )
        .await;
    (sim, r, texts)
}

#[tokio::test]
async fn a_read_only_params_file_is_refused_with_the_reason() {
    let params = scratch_params("save-ro");
    std::fs::set_permissions(&params, std::fs::Permissions::from_mode(0o444)).unwrap();
    let before = std::fs::read_to_string(&params).unwrap();
    let mut gcs = Gcs::bind().await;
    let (sim, r, texts) = set_and_save(&params, &mut gcs).await;
    assert_eq!(r, MavResult::MAV_RESULT_FAILED);
    assert!(
        texts
            .iter()
            .any(|t| t.contains("Params not saved: read-only")),
        "{texts:?}"
    );
    drop(sim);
    assert_eq!(mode(&params), 0o444, "mode kept");
    assert_eq!(std::fs::read_to_string(&params).unwrap(), before);
    let dir = params.parent().unwrap();
    let temps = std::fs::read_dir(dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .contains(".tmp")
        })
        .count();
    assert_eq!(temps, 0, "no temporary file");
    let _ = std::fs::remove_dir_all(dir);
}

#[tokio::test]
async fn saving_through_a_symlink_updates_its_target_and_keeps_the_mode() {
    let real = scratch_params("save-link");
    std::fs::set_permissions(&real, std::fs::Permissions::from_mode(0o640)).unwrap();
    let link = real.with_file_name("current.toml");
    std::os::unix::fs::symlink(&real, &link).unwrap();
    let mut gcs = Gcs::bind().await;
    let (sim, r, _) = set_and_save(&link, &mut gcs).await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
    drop(sim);
    let meta = std::fs::symlink_metadata(&link).unwrap();
    assert!(meta.file_type().is_symlink(), "still a symlink");
    let saved = std::fs::read_to_string(&real).unwrap();
    assert!(saved.contains("gcs_timeout = 7.5"), "{saved}");
    assert_eq!(mode(&real), 0o640, "mode kept");
    let _ = std::fs::remove_dir_all(real.parent().unwrap());
}

/// `rovbridge run` on `params`: it must refuse to start (exit within 10 s, without a ready
/// line); returns what it said.
fn refused_start(params: &Path) -> String {
    use std::io::Read;
    let mut child = std::process::Command::new(rovbridge_bin())
        .args(["run", "--params", params.to_str().unwrap()])
        .args([
            "--gcs",
            "udpout:127.0.0.1:9",
            "--plant",
            "udpin:127.0.0.1:0",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("started on {}", params.display());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut text = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut text)
        .unwrap();
    assert!(!status.success(), "{text}");
    text
}

#[tokio::test]
async fn a_truncated_file_or_an_absurd_duration_is_refused_and_so_is_the_same_over_param_set() {
    let params = scratch_params("values");
    let text = std::fs::read_to_string(&params).unwrap();
    let truncated = params.with_file_name("truncated.toml");
    std::fs::write(&truncated, &text[..text.find("[security]").unwrap()]).unwrap();
    let said = refused_start(&truncated);
    assert!(said.contains("security"), "{said}");
    for (field, bad) in [
        ("gcs_timeout = 5.0", "gcs_timeout = 1e300"),
        ("plant_timeout = 1.0", "plant_timeout = 1e-9"),
    ] {
        let absurd = params.with_file_name("absurd.toml");
        assert!(text.contains(field), "{field}");
        std::fs::write(&absurd, text.replace(field, bad)).unwrap();
        let said = refused_start(&absurd);
        let name = field.split(' ').next().unwrap();
        assert!(said.contains(&format!("failsafe.{name}")), "{said}");
    }
    // Over PARAM_SET: refused, the value in force echoed.
    let mut gcs = Gcs::bind().await;
    let sim = spawn_ready(
        &rovbridge_bin(),
        &sim_args(&params, &gcs.addr(), &["--lockstep"]),
    )
    .await;
    gcs.wait_heartbeat().await;
    for v in [1e30, 1e-9] {
        assert_eq!(gcs.param_set("FS_GCS_TIMEOUT", v).await, 5.0);
        assert_eq!(gcs.param_set("FS_PLANT_TIMEOUT", v).await, 1.0);
    }
    assert_eq!(gcs.param_set("FS_DLY_GRACE", 1e30).await, 1.0);
    drop(sim);
    let _ = std::fs::remove_dir_all(params.parent().unwrap());
}
