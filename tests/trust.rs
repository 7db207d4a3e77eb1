//! Process level over real UDP on 127.0.0.1, as an attacker on the same network would try it
//! (issue 13): SETUP_SIGNING from a stranger, replays into a restarted bridge, amplification by
//! unsigned requests, frames with non-standard flags, and the offline `rovbridge signing`.

use rovbridge_testkit as common;

use common::signing::*;
use common::*;
use mavlink::dialects::common::*;
use mavlink::Message as _;
use rovbridge::link::{Encoder, SigningKey};
use std::net::UdpSocket as StdUdpSocket;
use std::time::Duration;

/// The vehicle's heartbeat shows it disarmed in MANUAL (19), twice in a row.
async fn assert_disarmed_in_manual(gcs: &mut Gcs) {
    for _ in 0..2 {
        let hb = gcs.wait_heartbeat().await;
        assert!(!hb
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert_eq!(hb.custom_mode, 19, "still MANUAL");
    }
}

/// Case 1: with signing off, a stranger (system 66) sends an unsigned SETUP_SIGNING while the
/// vehicle is armed. It is refused and the stations are told why; the owner keeps control.
/// Disarmed, the owner's SETUP_SIGNING is obeyed and announced by fingerprint.
#[tokio::test]
async fn setup_signing_while_armed_is_refused_and_said_why() {
    let params = scratch_params("trust-armed");
    let key_file = params.with_file_name("bluerov2.signing.key");
    let log = params.with_file_name("bridge.log");
    let mut gcs = Gcs::bind().await;
    let sim = start_trusting_loopback(&params, &gcs.addr(), &log).await;
    let bridge = ready_field(&sim.ready, "gcs");
    gcs.wait_heartbeat().await;
    gcs.arm_guided().await;

    let mut stranger = Gcs::connect(&bridge, 66).await;
    stranger.send(&setup_signing([0x11; 32]));
    let text = gcs
        .wait_text("refused while armed", Duration::from_secs(5))
        .await;
    assert!(text.contains("66"), "{text}");
    assert!(!key_file.exists(), "no key saved");
    // The owner's unsigned commands still work: signing is still off.
    let r = gcs
        .command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 19.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "the owner's MANUAL");
    gcs.send(&arm_command(false));
    assert_disarmed_in_manual(&mut gcs).await;

    // Disarmed, the owner sets the key: obeyed, and announced with its fingerprint only, to
    // every station (the stranger too: a status text is not an answer to the asker only).
    stranger.drain(Duration::from_millis(1)).await;
    gcs.send(&setup_signing(KEY));
    let fingerprint = SigningKey::from_bytes(KEY).fingerprint();
    gcs.wait_text(&fingerprint, Duration::from_secs(5)).await;
    stranger
        .wait_text(&fingerprint, Duration::from_secs(5))
        .await;
    assert_eq!(SigningKey::from_file(&key_file).unwrap().expose(), &KEY);
    drop(sim);
    let _ = std::fs::remove_dir_all(params.parent().unwrap());
}

/// Case 1, by default: a network (here loopback UDP) link is not trusted with SETUP_SIGNING
/// unless `--setup-signing-on` says so, even disarmed; the owner can still set, show and clear
/// the key offline with `rovbridge signing`.
#[tokio::test]
async fn setup_signing_is_refused_on_an_untrusted_link_and_the_key_is_set_offline() {
    let params = scratch_params("trust-offline");
    let key_file = params.with_file_name("bluerov2.signing.key");
    let log = params.with_file_name("bridge.log");
    let mut gcs = Gcs::bind().await;
    let sim = start_logged(&params, &gcs.addr(), &[], &log).await;
    gcs.wait_heartbeat().await;
    gcs.send(&setup_signing(KEY));
    gcs.wait_text("refused on this link", Duration::from_secs(5))
        .await;
    assert!(!key_file.exists());
    let r = gcs
        .command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 19.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "signing still off");
    sim.stop().await;

    let signing = |args: &[&str], stdin: &str| {
        use std::io::Write;
        let mut child = std::process::Command::new(rovbridge_bin())
            .arg("signing")
            .args(args)
            .args(["--params", params.to_str().unwrap()])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        child
            .stdin
            .take()
            .unwrap()
            .write_all(stdin.as_bytes())
            .unwrap();
        let out = child.wait_with_output().unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).to_string()
                + &String::from_utf8_lossy(&out.stderr),
        )
    };
    let fingerprint = SigningKey::from_bytes(KEY).fingerprint();
    let (ok, out) = signing(&["set"], &(hex(&KEY) + "\n"));
    assert!(ok && out.contains(&fingerprint), "{out}");
    assert!(!out.contains(&hex(&KEY)), "the key printed: {out}");
    assert_eq!(SigningKey::from_file(&key_file).unwrap().expose(), &KEY);
    let (ok, out) = signing(&["show"], "");
    assert!(
        ok && out.contains(&fingerprint) && !out.contains(&hex(&KEY)),
        "{out}"
    );
    // A passphrase: MAVProxy's key, the SHA-256 of it.
    let (ok, out) = signing(&["set", "--passphrase"], "a long enough passphrase\n");
    let derived = SigningKey::from_passphrase("a long enough passphrase").unwrap();
    assert!(ok && out.contains(&derived.fingerprint()), "{out}");
    assert_eq!(SigningKey::from_file(&key_file).unwrap(), derived);
    let (ok, out) = signing(&["clear"], "");
    assert!(ok && !key_file.exists(), "{out}");
    let (ok, out) = signing(&["show"], "");
    assert!(ok && out.contains("no signing key"), "{out}");
    let _ = std::fs::remove_dir_all(params.parent().unwrap());
}

/// Case 5: a signed GUIDED + ARM captured from the wire, replayed into the restarted bridge, is
/// a replay: the streams seen are kept beside the key across the restart.
#[tokio::test]
async fn a_signed_arm_captured_before_a_restart_is_a_replay_after_it() {
    let params = scratch_params("trust-replay");
    write_key(&params.with_file_name("bluerov2.signing.key"));
    let log = params.with_file_name("bridge.log");
    let mut gcs = signing_gcs(KEY).await;
    let sim = start_logged(&params, &gcs.addr(), &[], &log).await;
    gcs.wait_heartbeat().await;
    gcs.wait_for(Duration::from_secs(10), "LOCAL_POSITION_NED", |m| {
        matches!(m, MavMessage::LOCAL_POSITION_NED(_)).then_some(())
    })
    .await;
    // Captured as they went on the wire (the station's link signs them).
    let captured: Vec<Vec<u8>> = [guided_command(), arm_command(true)]
        .iter()
        .map(|m| {
            let frame = gcs.enc.encode(m);
            gcs.link.tx.send_frame(&frame).unwrap().into_owned()
        })
        .collect();
    let mut acks = 0;
    gcs.wait_for(Duration::from_secs(5), "two ACKs", |m| match m {
        MavMessage::COMMAND_ACK(a) => {
            assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED, "{a:?}");
            acks += 1;
            (acks == 2).then_some(())
        }
        _ => None,
    })
    .await;
    assert_eq!(armed_over(&mut gcs, 1).await, [true]);
    gcs.send(&arm_command(false));
    assert!(!armed_over(&mut gcs, 2).await[1], "disarmed");
    sim.stop().await;

    let log = params.with_file_name("bridge-restarted.log");
    let sim = start_logged(&params, &gcs.addr(), &[], &log).await;
    let bridge = ready_field(&sim.ready, "gcs");
    gcs.wait_heartbeat().await;
    gcs.wait_for(Duration::from_secs(10), "LOCAL_POSITION_NED", |m| {
        matches!(m, MavMessage::LOCAL_POSITION_NED(_)).then_some(())
    })
    .await;
    let vandal = StdUdpSocket::bind("127.0.0.1:0").unwrap();
    for frame in &captured {
        vandal.send_to(frame, &bridge).unwrap();
    }
    assert_eq!(armed_over(&mut gcs, 3).await, [false, false, false]);
    // The key itself still works after the restart.
    let r = gcs
        .command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "a fresh signed arm");
    drop(sim);
    let _ = std::fs::remove_dir_all(params.parent().unwrap());
}

/// Case 6: with signing on, an unsigned 14-byte PARAM_REQUEST_LIST brings no answer, while a
/// signed one does (the answer path is real), to the station that asked only: the stranger
/// hears none of it.
#[tokio::test]
async fn with_signing_on_an_unsigned_param_request_list_is_not_answered() {
    let key = key_file("trust-amplify");
    let log = key.with_file_name("bridge.log");
    let mut gcs = signing_gcs(KEY).await;
    let sim = start_logged(
        &default_params(),
        &gcs.addr(),
        &["--signing-key", key.to_str().unwrap()],
        &log,
    )
    .await;
    let bridge = ready_field(&sim.ready, "gcs");
    gcs.wait_heartbeat().await;
    let mut stranger = Gcs::connect(&bridge, 66).await;
    let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    });
    stranger.send(&list);
    no_param_value_within_two_heartbeats(&mut stranger, "unsigned list answered").await;
    gcs.send(&list);
    gcs.wait_for(Duration::from_secs(5), "PARAM_VALUE", |m| {
        matches!(m, MavMessage::PARAM_VALUE(_)).then_some(())
    })
    .await;
    no_param_value_within_two_heartbeats(&mut stranger, "the station's list reached the stranger")
        .await;
    drop(sim);
}

/// Waits for two vehicle heartbeats on `gcs`; a PARAM_VALUE before them panics with `why`.
async fn no_param_value_within_two_heartbeats(gcs: &mut Gcs, why: &str) {
    let mut heartbeats = 0;
    gcs.wait_for(Duration::from_secs(10), "two heartbeats", |m| match m {
        MavMessage::PARAM_VALUE(p) => panic!("{why}: {p:?}"),
        MavMessage::HEARTBEAT(_) => {
            heartbeats += 1;
            (heartbeats == 2).then_some(())
        }
        _ => None,
    })
    .await;
}

/// A MAVLink 2 frame of `message` from system `sysid` (more than 8 bits) with rust-mavlink's
/// 32-bit system id extension (incompatibility flag 0x02).
fn sysid32_frame(message: &MavMessage, sysid: u32, compid: u8) -> Vec<u8> {
    let plain = Encoder::new(1, compid).encode(message);
    let len = usize::from(plain[1]);
    let mut frame = vec![plain[0], plain[1], 0x02, 0, plain[4]];
    frame.extend(sysid.to_le_bytes());
    frame.push(compid);
    frame.extend(&plain[7..10 + len]);
    let crc = mavlink::calculate_crc(&frame[1..], MavMessage::extra_crc(message.message_id()));
    frame.extend(crc.to_le_bytes());
    frame
}

/// Case 8: a GUIDED command in a frame with the 32-bit system id extension (system 0x1FF, which
/// a standard station reads as 255) is dropped; the same command in a standard frame is obeyed.
#[tokio::test]
async fn a_frame_with_the_32_bit_sysid_extension_is_not_obeyed() {
    let mut gcs = Gcs::bind().await;
    let sim = start_sim(&gcs, &["--lockstep"]).await;
    let bridge = ready_field(&sim.ready, "gcs");
    gcs.wait_heartbeat().await;
    let vandal = StdUdpSocket::bind("127.0.0.1:0").unwrap();
    vandal
        .send_to(&sysid32_frame(&guided_command(), 0x1FF, 190), &bridge)
        .unwrap();
    assert_disarmed_in_manual(&mut gcs).await;
    let r = gcs
        .command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "the standard frame");
    drop(sim);
}

/// Case 4: on a `udpin` link with an allow-list, 8 spoofed source ports sending heartbeats as
/// system 66 (16 packets/s in all) cannot crowd out the station whose heartbeat proved it: it
/// keeps hearing the vehicle's heartbeats while they go on.
#[tokio::test]
async fn spoofed_source_ports_cannot_crowd_out_a_proven_station() {
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    let params = default_params();
    let args = sim_args(
        &params,
        "udpin:127.0.0.1:0",
        &["--lockstep", "--allow-gcs", "255"],
    );
    let sim = spawn_ready(&rovbridge_bin(), &args).await;
    let bridge = ready_field(&sim.ready, "gcs");
    let mut station = Gcs::connect(&bridge, 255).await;
    station.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        ..Default::default()
    }));
    station.wait_heartbeat().await;

    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let rounds = std::sync::Arc::new(AtomicU64::new(0));
    let spoofer = {
        let (stop, rounds, bridge) = (stop.clone(), rounds.clone(), bridge.clone());
        std::thread::spawn(move || {
            let sockets: Vec<_> = (0..8)
                .map(|_| StdUdpSocket::bind("127.0.0.1:0").unwrap())
                .collect();
            let mut enc = Encoder::new(66, 190);
            let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                mavtype: MavType::MAV_TYPE_GCS,
                ..Default::default()
            });
            while !stop.load(Ordering::Relaxed) {
                for s in &sockets {
                    let _ = s.send_to(&enc.encode(&hb), &bridge);
                }
                rounds.fetch_add(1, Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(500));
            }
        })
    };
    // Once the spoofers have been heard, the station must go on hearing the vehicle.
    while rounds.load(Ordering::Relaxed) < 2 {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let before = rounds.load(Ordering::Relaxed);
    for _ in 0..5 {
        station.wait_heartbeat().await;
    }
    let during = rounds.load(Ordering::Relaxed) - before;
    stop.store(true, Ordering::Relaxed);
    spoofer.join().unwrap();
    assert!(
        during >= 2,
        "the spoofers went on meanwhile ({during} rounds)"
    );
    drop(sim);
}
