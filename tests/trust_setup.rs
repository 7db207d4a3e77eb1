//! Process level over real UDP on 127.0.0.1 (issue 13, "signing setup rules" and "bounds and
//! files"): what the unit tests of the security layer show, through the real `rovbridge sim`
//! and its rov-sitl child: a key file that group or others may read stops the start, only an
//! allowed station may set up signing, and a key change is announced on every link.

use rovbridge_testkit as common;

use common::signing::*;
use common::*;
use mavlink::dialects::common::*;
use rovbridge::link::SigningKey;
use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// `rovbridge sim` with a key file of mode 0644 beside its params file stops at once with an
/// error naming the mode, as ssh refuses a private key others may read; with mode 0600 the
/// same key is taken and the bridge comes up.
#[tokio::test]
async fn a_key_file_others_may_read_stops_the_start() {
    let params = scratch_params("trust-keymode");
    let key_file = params.with_file_name("bluerov2.signing.key");
    std::fs::write(&key_file, hex(&KEY)).unwrap();
    std::fs::set_permissions(&key_file, std::fs::Permissions::from_mode(0o644)).unwrap();
    let gcs = Gcs::bind().await;
    let mut child = Command::new(rovbridge_bin())
        .args(sim_args(&params, &gcs.addr(), &["--lockstep"]))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("the bridge kept running with a key file others may read");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    assert!(!status.success(), "{stderr}");
    assert!(stderr.contains("644"), "names the mode: {stderr}");
    assert!(!stderr.contains(&hex(&KEY)), "the key is never printed");

    std::fs::set_permissions(&key_file, std::fs::Permissions::from_mode(0o600)).unwrap();
    let sim = spawn_ready(
        &rovbridge_bin(),
        &sim_args(&params, &gcs.addr(), &["--lockstep"]),
    )
    .await;
    drop(sim);
    let _ = std::fs::remove_dir_all(params.parent().unwrap());
}

/// With an allow-list (`--allow-gcs 255`) on a link trusted with SETUP_SIGNING, a stranger's
/// SETUP_SIGNING (system 66) sets no key: signing stays off and the owner's unsigned commands
/// still work. The owner's own SETUP_SIGNING is obeyed.
#[tokio::test]
async fn only_an_allowed_station_may_set_up_signing() {
    let params = scratch_params("trust-allowed");
    let key_file = params.with_file_name("bluerov2.signing.key");
    let log = params.with_file_name("bridge.log");
    let mut gcs = Gcs::bind().await;
    let sim = start_logged(
        &params,
        &gcs.addr(),
        &["--setup-signing-on", "loopback", "--allow-gcs", "255"],
        &log,
    )
    .await;
    let bridge = ready_field(&sim.ready, "gcs");
    gcs.wait_heartbeat().await;

    let mut stranger = Gcs::connect(&bridge, 66).await;
    stranger.send(&setup_signing([0x11; 32]));
    // Two of the vehicle's heartbeats: the stranger's frame has long been handled.
    gcs.wait_heartbeat().await;
    gcs.wait_heartbeat().await;
    assert!(!key_file.exists(), "the stranger set no key");
    let r = gcs
        .command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 19.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(
        r,
        MavResult::MAV_RESULT_ACCEPTED,
        "signing still off: the owner's unsigned command is obeyed"
    );

    gcs.send(&setup_signing(KEY));
    let fingerprint = SigningKey::from_bytes(KEY).fingerprint();
    gcs.wait_text(&fingerprint, Duration::from_secs(5)).await;
    assert_eq!(SigningKey::from_file(&key_file).unwrap().expose(), &KEY);
    drop(sim);
    let _ = std::fs::remove_dir_all(params.parent().unwrap());
}

/// Two ground-station links (two `--gcs udpout:` endpoints): a key set up on one is announced,
/// by fingerprint, on the other too, so a station on any link learns that its unsigned
/// messages will no longer be obeyed.
#[tokio::test]
async fn a_key_change_is_announced_on_every_link() {
    let params = scratch_params("trust-everylink");
    let log = params.with_file_name("bridge.log");
    let mut first = Gcs::bind().await;
    let mut second = Gcs::bind_as(254).await;
    let second_addr = second.addr();
    let sim = start_trusting_loopback_with(&params, &first.addr(), &second_addr, &log).await;
    first.wait_heartbeat().await;
    second.wait_heartbeat().await;

    first.send(&setup_signing(KEY));
    let fingerprint = SigningKey::from_bytes(KEY).fingerprint();
    first.wait_text(&fingerprint, Duration::from_secs(5)).await;
    let told = second.wait_text(&fingerprint, Duration::from_secs(5)).await;
    assert!(told.contains("Signing"), "{told}");
    drop(sim);
    let _ = std::fs::remove_dir_all(params.parent().unwrap());
}

/// [`start_trusting_loopback`] with a second ground-station link.
async fn start_trusting_loopback_with(
    params: &std::path::Path,
    first: &str,
    second: &str,
    log: &std::path::Path,
) -> Proc {
    start_logged(
        params,
        first,
        &["--setup-signing-on", "loopback", "--gcs", second],
        log,
    )
    .await
}

/// Lower-case hex, the key file's format.
fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
