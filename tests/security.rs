//! Process level over real UDP on 127.0.0.1: MAVLink 2 signing and the ground-station
//! allow-list of `rovbridge sim`. The test ground station signs with the crate's own link
//! security layer (so it also refuses anything unsigned the bridge might send); unsigned and
//! replayed packets come from a second, plain socket.

mod common;

use common::*;
use mavlink::dialects::common::*;
use rovbridge::link::{Encoder, Link, Security, SecurityConfig, SigningKey};
use std::net::UdpSocket as StdUdpSocket;
use std::path::PathBuf;
use std::process::Stdio;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::Command;

const POS_ONLY_WITH_YAW: u16 = 0x09F8;
const KEY: [u8; 32] = [
    0xc4, 0x1f, 0x88, 0x2b, 0x6e, 0x93, 0x05, 0xda, 0x47, 0xb2, 0x19, 0x7c, 0xe0, 0x3d, 0x56, 0xa1,
    0x0b, 0xf8, 0x64, 0x9e, 0x23, 0xc7, 0x5a, 0x81, 0x3f, 0xd4, 0x16, 0x6b, 0xe9, 0x02, 0x75, 0xbc,
];

fn hex(key: &[u8]) -> String {
    key.iter().map(|b| format!("{b:02x}")).collect()
}

/// A scratch directory for this test process.
fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("rovbridge-security-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes KEY as hex into a 0600 file.
fn key_file(name: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let path = scratch(name).join("signing.key");
    std::fs::write(&path, hex(&KEY) + "\n").unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    path
}

/// `rovbridge sim --lockstep` with `extra`, its stdout and stderr logged to a file (with
/// RUST_LOG=debug, so the log is as talkative as it gets).
async fn start_logged(gcs_addr: &str, extra: &[&str], log: &PathBuf) -> Proc {
    let mut args = vec![
        "sim".to_string(),
        "--params".into(),
        default_params().display().to_string(),
        "--gcs".into(),
        gcs_addr.to_string(),
        "--sitl".into(),
        sitl_bin().display().to_string(),
        "--lockstep".into(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let mut child = Command::new(rovbridge_bin())
        .args(&args)
        .current_dir(root())
        .env("RUST_LOG", "debug")
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(log).unwrap())
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let ready = tokio::time::timeout(Duration::from_secs(10), async {
        while let Some(line) = lines.next_line().await.unwrap() {
            if line.contains(" ready ") {
                return line;
            }
        }
        panic!("rovbridge exited before it was ready");
    })
    .await
    .expect("ready within 10 s");
    tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
    Proc { child, ready }
}

/// A ground station whose link signs everything it sends with `key` and refuses whatever
/// arrives unsigned or badly signed.
async fn signing_gcs(key: [u8; 32]) -> Gcs {
    let mut gcs = Gcs::bind().await;
    gcs.link.secure(Arc::new(Security::new(SecurityConfig {
        key: Some(SigningKey::from_bytes(key)),
        link_id: 1,
        ..SecurityConfig::default()
    })));
    gcs
}

fn arm_command(arm: bool) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        param1: if arm { 1.0 } else { 0.0 },
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

fn local_target(xyz: [f32; 3], yaw: f32) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: xyz[0],
        y: xyz[1],
        z: xyz[2],
        yaw,
        type_mask: PositionTargetTypemask::from_bits_truncate(POS_ONLY_WITH_YAW),
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

/// The next `n` heartbeats; their armed bits.
async fn armed_over(gcs: &mut Gcs, n: usize) -> Vec<bool> {
    let mut out = Vec::new();
    for _ in 0..n {
        let hb = gcs.wait_heartbeat().await;
        out.push(
            hb.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
        );
    }
    out
}

fn assert_key_not_in(log: &PathBuf, key: &[u8]) {
    let text = std::fs::read(log).unwrap();
    assert!(!text.is_empty(), "the log is empty: nothing was checked");
    let lower = hex(key);
    let upper = lower.to_uppercase();
    let hay = String::from_utf8_lossy(&text);
    assert!(
        !hay.contains(&lower) && !hay.contains(&upper),
        "hex key in the log"
    );
    assert!(
        !text.windows(key.len()).any(|w| w == key),
        "raw key bytes in the log"
    );
    let decimal = format!("{:?}", key);
    assert!(
        !hay.contains(&decimal[1..decimal.len() - 1]),
        "key as a Debug array in the log"
    );
}

#[tokio::test]
async fn with_signing_on_unsigned_target_unsigned_arm_and_replay_are_refused() {
    let log = scratch("refused").join("bridge.log");
    let key = key_file("refused");
    let mut gcs = signing_gcs(KEY).await;
    let sim = start_logged(&gcs.addr(), &["--signing-key", key.to_str().unwrap()], &log).await;
    let bridge = ready_field(&sim.ready, "gcs");
    let vandal = StdUdpSocket::bind("127.0.0.1:0").unwrap();
    let mut plain = Encoder::new(255, 190);

    // Heartbeats arrive through a link that refuses unsigned frames: the bridge signs.
    gcs.wait_heartbeat().await;
    gcs.wait_for(Duration::from_secs(10), "LOCAL_POSITION_NED", |m| {
        matches!(m, MavMessage::LOCAL_POSITION_NED(_)).then_some(())
    })
    .await;
    let r = gcs
        .command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "signed GUIDED");

    // An unsigned arm command, same system id as the ground station: refused, no ACK.
    vandal
        .send_to(&plain.encode(&arm_command(true)), &bridge)
        .unwrap();
    assert_eq!(
        armed_over(&mut gcs, 2).await,
        [false, false],
        "unsigned arm refused"
    );

    let r = gcs
        .command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "signed arm");

    // A signed target from another signing stream (link id 5), kept for replay.
    let mut other = Encoder::new(255, 190);
    other.set_signing(Some(Arc::new(SigningKey::from_bytes(KEY).signing_data(5))));
    let first = other.encode(&local_target([1.0, 0.5, 0.3], 0.1));
    vandal.send_to(&first, &bridge).unwrap();
    gcs.wait_text("Target accepted", Duration::from_secs(5))
        .await;
    let echo = gcs.echoed_target().await;
    assert_eq!((echo.x, echo.y, echo.z), (1.0, 0.5, 0.3));

    // A signed target from the ground station replaces it.
    gcs.send(&local_target([2.0, 1.0, 0.5], 0.5));
    gcs.wait_text("Target accepted", Duration::from_secs(5))
        .await;

    // Unsigned target, unsigned disarm, and the first target replayed: all refused.
    vandal
        .send_to(
            &plain.encode(&local_target([-3.0, -3.0, 1.0], 0.0)),
            &bridge,
        )
        .unwrap();
    vandal
        .send_to(&plain.encode(&arm_command(false)), &bridge)
        .unwrap();
    vandal.send_to(&first, &bridge).unwrap();
    assert_eq!(armed_over(&mut gcs, 2).await, [true, true], "still armed");
    for _ in 0..3 {
        let echo = gcs.echoed_target().await;
        assert_eq!((echo.x, echo.y, echo.z, echo.yaw), (2.0, 1.0, 0.5, 0.5));
    }
    gcs.wait_position([2.0, 1.0, 0.5], 0.05, Duration::from_secs(60))
        .await;

    // Nothing the bridge sent was unsigned or badly signed.
    let c = gcs.link.security().unwrap().counters();
    assert_eq!((c.unsigned_refused, c.bad_signature), (0, 0), "{c:?}");
    assert!(c.admitted_signed > 10, "{c:?}");
    drop(sim);
    assert_key_not_in(&log, &KEY);
}

#[tokio::test]
async fn setup_signing_from_the_gcs_turns_signing_on_and_the_key_is_never_sent() {
    let log = scratch("setup").join("bridge.log");
    let mut gcs = Gcs::bind().await;
    let sim = start_logged(&gcs.addr(), &[], &log).await;
    gcs.wait_heartbeat().await;
    let setup = MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
        initial_timestamp: 0,
        target_system: 1,
        target_component: 1,
        secret_key: KEY,
    });
    gcs.send(&setup);
    // From now on every frame the bridge sends is signed with KEY, and never carries it.
    let check = Security::new(SecurityConfig {
        key: Some(SigningKey::from_bytes(KEY)),
        ..SecurityConfig::default()
    });
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    let mut signed = 0;
    while signed < 20 {
        assert!(tokio::time::Instant::now() < deadline, "no signed frames");
        let m = gcs.recv(Duration::from_secs(2)).await.expect("traffic");
        assert!(!m.frame.windows(32).any(|w| w == KEY), "key on the wire");
        if m.frame[2] & 1 != 0 {
            assert_eq!(
                check.admit(&m),
                rovbridge::link::security::Verdict::Admit,
                "a valid signature"
            );
            signed += 1;
        } else {
            assert_eq!(signed, 0, "an unsigned frame after signing began");
        }
    }
    // The unsigned ground station can no longer arm; once it signs, it can.
    gcs.wait_for(Duration::from_secs(10), "LOCAL_POSITION_NED", |m| {
        matches!(m, MavMessage::LOCAL_POSITION_NED(_)).then_some(())
    })
    .await;
    gcs.send(&arm_command(true));
    assert_eq!(
        armed_over(&mut gcs, 2).await,
        [false, false],
        "unsigned arm refused"
    );
    gcs.enc
        .set_signing(Some(Arc::new(SigningKey::from_bytes(KEY).signing_data(0))));
    let r = gcs
        .command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "signed arm");
    // An unsigned SETUP_SIGNING cannot take the vehicle over now.
    let mut plain = Encoder::new(255, 190);
    let takeover = MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
        initial_timestamp: 0,
        target_system: 1,
        target_component: 1,
        secret_key: [0x11; 32],
    });
    gcs.send_raw(&plain.encode(&takeover));
    let r = gcs
        .command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(
        r,
        MavResult::MAV_RESULT_ACCEPTED,
        "the original key still works"
    );
    drop(sim);
    assert_key_not_in(&log, &KEY);
}

#[tokio::test]
async fn allow_list_drops_commands_from_other_systems_while_telemetry_flows() {
    let mut gcs = Gcs::bind().await;
    let sim = start_sim(&gcs, &["--lockstep", "--allow-gcs", "255,254"]).await;
    let bridge = ready_field(&sim.ready, "gcs");
    gcs.wait_heartbeat().await;
    gcs.wait_for(Duration::from_secs(10), "LOCAL_POSITION_NED", |m| {
        matches!(m, MavMessage::LOCAL_POSITION_NED(_)).then_some(())
    })
    .await;

    // System 42 (not allowed) on its own socket: its commands are dropped, its reads
    // answered, and it gets the telemetry.
    let sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    sock.connect(&bridge).await.unwrap();
    let mut stranger = Gcs {
        link: Link::from_udp_socket(sock, Some(bridge.parse().unwrap())),
        enc: Encoder::new(42, 190),
        port: 0,
    };
    stranger.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        param1: 1.0,
        param2: 4.0,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    stranger.send(&arm_command(true));
    stranger.send(&MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1: 4242,
        ..Default::default()
    }));
    stranger
        .wait_for(Duration::from_secs(5), "TIMESYNC answer", |m| match m {
            MavMessage::TIMESYNC(t) if t.ts1 == 4242 && t.tc1 != 0 => Some(()),
            MavMessage::COMMAND_ACK(a) => panic!("system 42 got an ACK: {a:?}"),
            _ => None,
        })
        .await;
    let hb = stranger.wait_heartbeat().await;
    assert!(!hb
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
    assert_eq!(hb.custom_mode, 19, "still MANUAL");
    assert_eq!(armed_over(&mut gcs, 2).await, [false, false]);

    // The allowed ground station flies.
    gcs.arm_guided().await;
    gcs.target(
        MavFrame::MAV_FRAME_LOCAL_NED,
        POS_ONLY_WITH_YAW,
        [1.0, -1.0, 0.3],
        0.2,
    );
    gcs.wait_text("Target accepted", Duration::from_secs(5))
        .await;
    // A target from system 42 changes nothing.
    stranger.send(&local_target([-2.0, 2.0, 1.0], 0.0));
    stranger.send(&arm_command(false));
    assert_eq!(armed_over(&mut gcs, 2).await, [true, true]);
    let echo = gcs.echoed_target().await;
    assert_eq!((echo.x, echo.y, echo.z, echo.yaw), (1.0, -1.0, 0.3, 0.2));
    drop(sim);
}

#[tokio::test]
async fn pymavlink_with_the_key_flies_a_target() {
    let log = scratch("pymavlink").join("bridge.log");
    let key = key_file("pymavlink");
    let sim = start_logged(
        "udpin:127.0.0.1:0",
        &["--signing-key", key.to_str().unwrap()],
        &log,
    )
    .await;
    let bridge = ready_field(&sim.ready, "gcs");
    let python = std::env::var("ROVBRIDGE_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = tokio::time::timeout(
        Duration::from_secs(120),
        Command::new(python)
            .arg(root().join("tests/python/signing_goto.py"))
            .args(["--connect", &format!("udpout:{bridge}")])
            .args(["--key-hex", &hex(&KEY), "--timeout", "90"])
            .kill_on_drop(true)
            .output(),
    )
    .await
    .expect("signing_goto.py finishes")
    .expect("python runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "signing_goto.py failed:\n{stdout}\n{stderr}"
    );
    assert!(stdout.contains("arrived"), "{stdout}");
    assert!(stdout.contains("unsigned target ignored"), "{stdout}");
    drop(sim);
    assert_key_not_in(&log, &KEY);
}
