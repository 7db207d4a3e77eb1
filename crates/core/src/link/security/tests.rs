//! Unit tests of the security layer: key formats and files, signing, replay, SETUP_SIGNING,
//! the allow-list.

use super::replay::{now_timestamp, NEW_STREAM_WINDOW};
use super::*;
use crate::link::{Encoder, FrameDecoder};
use mavlink::dialects::common::*;
use std::path::Path;
use std::sync::Arc;

const KEY: [u8; 32] = [7u8; 32];

fn inbound(frame: &[u8]) -> Inbound {
    let mut d = FrameDecoder::default();
    let mut got = d.decode_all(frame);
    assert_eq!(got.len(), 1, "one frame");
    got.remove(0).inbound
}

fn arm() -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        param1: 1.0,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

/// A SETUP_SIGNING to the vehicle with `key`.
fn setup_signing(key: [u8; 32]) -> MavMessage {
    MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
        initial_timestamp: 0,
        target_system: 1,
        target_component: 1,
        secret_key: key,
    })
}

fn signed_encoder(key: [u8; 32]) -> Encoder {
    let mut e = Encoder::new(255, 190);
    e.set_signing(Some(Arc::new(SigningKey::from_bytes(key).signing_data(0))));
    e
}

/// Signing off on a link trusted for SETUP_SIGNING.
fn trusting() -> Security {
    Security::new(SecurityConfig {
        accept_setup_signing: true,
        ..Default::default()
    })
}

#[test]
fn setup_signing_is_refused_while_armed_and_on_an_untrusted_link_and_each_change_is_told() {
    let (armed, armed_state) = watch::channel(true);
    let sec = Security::new(SecurityConfig {
        accept_setup_signing: true,
        armed: armed_state,
        ..Default::default()
    });
    let mut stranger = Encoder::new(66, 190);
    assert_eq!(
        sec.admit(&inbound(&stranger.encode(&setup_signing(KEY)))),
        Verdict::Refused(Refusal::SetupSigning)
    );
    assert!(!sec.is_signing());
    let notices = sec.take_notices();
    assert_eq!(notices.len(), 1, "{notices:?}");
    assert!(notices[0].text.contains("armed"), "{notices:?}");
    // Disarmed: obeyed, and told with the fingerprint, never the key.
    armed.send_replace(false);
    assert_eq!(
        sec.admit(&inbound(&stranger.encode(&setup_signing(KEY)))),
        Verdict::Consumed
    );
    let notices = sec.take_notices();
    let fingerprint = SigningKey::from_bytes(KEY).fingerprint();
    assert!(notices[0].text.contains(&fingerprint), "{notices:?}");
    assert!(!notices[0].text.contains("0707"), "{notices:?}");

    let untrusted = Security::new(SecurityConfig::default());
    assert_eq!(
        untrusted.admit(&inbound(&stranger.encode(&setup_signing(KEY)))),
        Verdict::Refused(Refusal::SetupSigning)
    );
    assert!(!untrusted.is_signing());
    assert!(untrusted.take_notices()[0]
        .text
        .contains("refused on this link"));
}

#[test]
fn a_passphrase_is_no_key_but_derives_one_as_mavproxy_does() {
    assert!(matches!(
        SigningKey::parse(b"correct horse battery staple 123"),
        Err(KeyFormatError::Passphrase)
    ));
    // MAVProxy: hashlib.sha256("hello".encode()).digest()
    let key = SigningKey::from_passphrase("hello").unwrap();
    assert_eq!(
        key.expose()[..4],
        [0x2c, 0xf2, 0x4d, 0xba],
        "sha256(\"hello\") = 2cf24dba..."
    );
}

#[test]
fn a_key_file_others_may_read_is_refused() {
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("rovbridge-keymode-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("k.key");
    SigningKey::from_bytes(KEY).save(&path).unwrap();
    assert!(SigningKey::from_file(&path).is_ok());
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o640)).unwrap();
    assert!(matches!(
        SigningKey::from_file(&path),
        Err(KeyError::Format {
            source: KeyFormatError::Readable(0o640),
            ..
        })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

fn signing_on() -> Security {
    Security::new(SecurityConfig {
        key: Some(SigningKey::from_bytes(KEY)),
        ..Default::default()
    })
}

#[test]
fn key_parses_hex_and_raw_and_refuses_the_rest() {
    let hex = "07".repeat(32) + "\n";
    assert_eq!(SigningKey::parse(hex.as_bytes()).unwrap().expose(), &KEY);
    assert_eq!(SigningKey::parse(&KEY).unwrap().expose(), &KEY);
    assert!(matches!(
        SigningKey::parse(b"abc"),
        Err(KeyFormatError::Length(3))
    ));
    assert!(matches!(
        SigningKey::parse("zz".repeat(32).as_bytes()),
        Err(KeyFormatError::NotHex)
    ));
    assert!(matches!(
        SigningKey::parse(&[0u8; 32]),
        Err(KeyFormatError::Zero)
    ));
    let dbg = format!("{:?}", SigningKey::from_bytes(KEY));
    assert!(!dbg.contains('7'), "{dbg}");
}

#[test]
fn signing_on_refuses_unsigned_changes_and_reads_but_not_radio_status() {
    let sec = signing_on();
    let mut plain = Encoder::new(255, 190);
    let arm = inbound(&plain.encode(&arm()));
    assert_eq!(sec.admit(&arm), Verdict::Refused(Refusal::Unsigned));
    let read = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    });
    assert_eq!(
        sec.admit(&inbound(&plain.encode(&read))),
        Verdict::Refused(Refusal::Unsigned),
        "an unsigned read would make the vehicle answer: an amplifier"
    );
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
    assert_eq!(
        sec.admit(&inbound(&plain.encode(&hb))),
        Verdict::Refused(Refusal::Unsigned)
    );
    let radio = MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default());
    assert_eq!(sec.admit(&inbound(&plain.encode(&radio))), Verdict::Admit);
    let c = sec.counters();
    assert_eq!((c.unsigned_refused, c.admitted), (3, 1));
}

#[test]
fn right_key_admits_wrong_key_and_replay_are_refused() {
    let sec = signing_on();
    let frame = signed_encoder(KEY).encode(&arm());
    assert_eq!(sec.admit(&inbound(&frame)), Verdict::Admit);
    assert_eq!(
        sec.admit(&inbound(&frame)),
        Verdict::Refused(Refusal::Replay)
    );
    let wrong = signed_encoder([8u8; 32]).encode(&arm());
    assert_eq!(
        sec.admit(&inbound(&wrong)),
        Verdict::Refused(Refusal::BadSignature)
    );
    let c = sec.counters();
    assert_eq!((c.admitted_signed, c.replayed, c.bad_signature), (1, 1, 1));
}

#[test]
fn a_new_stream_far_in_the_past_is_a_replay() {
    let sec = signing_on();
    let mut frame = signed_encoder(KEY).encode(&arm());
    // Rewrite the timestamp to two minutes ago and re-sign by hand.
    let mut raw = v2_raw(&frame).unwrap();
    let old = now_timestamp() - 2 * NEW_STREAM_WINDOW;
    raw.signature_timestamp_bytes_mut()
        .copy_from_slice(&old.to_le_bytes()[..6]);
    let mut sig = [0u8; 6];
    raw.calculate_signature(&KEY, &mut sig);
    raw.signature_value_mut().copy_from_slice(&sig);
    frame = raw.raw_bytes().to_vec();
    assert_eq!(
        sec.admit(&inbound(&frame)),
        Verdict::Refused(Refusal::Replay)
    );
}

#[test]
fn outgoing_frames_are_signed_and_verify_with_the_key() {
    let sec = signing_on();
    let mut plain = Encoder::new(1, 1);
    let frame = plain.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    let signed = sec.outgoing(&frame).unwrap().into_owned();
    assert_eq!(signed.len(), frame.len() + v2::SIGNATURE_SIZE);
    let raw = v2_raw(&signed).unwrap();
    let check = SigningKey::from_bytes(KEY).signing_data(0);
    assert!(check.verify_signature(&raw));
    // The frame still decodes (the CRC was recomputed for the new flag).
    let got = FrameDecoder::default().decode_all(&signed);
    assert!(got[0].signed);
    // Two frames back to back (rov-sitl's echo and sample in one datagram): each signed.
    let two = [frame.clone(), frame.clone()].concat();
    let both = sec.outgoing(&two).unwrap().into_owned();
    assert_eq!(both.len(), two.len() + 2 * v2::SIGNATURE_SIZE);
    let got = FrameDecoder::default().decode_datagram(&both);
    assert_eq!(got.len(), 2);
    assert!(got.iter().all(|d| d.signed));
    // Garbage, a frame with garbage after it, and nothing at all are not signed and not sent.
    assert!(sec.outgoing(&[0xFD, 1, 2]).is_none());
    assert!(sec
        .outgoing(&[frame.clone(), vec![0x00, 1]].concat())
        .is_none());
    assert!(sec.outgoing(&[]).is_none());
    assert_eq!(sec.counters().unsignable_dropped, 3);
    // Signing off: bytes pass unchanged.
    let off = Security::new(SecurityConfig::default());
    assert_eq!(&*off.outgoing(&two).unwrap(), &two[..]);
}

#[test]
fn setup_signing_turns_signing_on_then_needs_a_signature() {
    let sec = trusting();
    let mut plain = Encoder::new(255, 190);
    assert_eq!(
        sec.admit(&inbound(&plain.encode(&setup_signing(KEY)))),
        Verdict::Consumed
    );
    assert!(sec.is_signing());
    // Unsigned attempts to change or clear the key are refused.
    assert_eq!(
        sec.admit(&inbound(&plain.encode(&setup_signing([0; 32])))),
        Verdict::Refused(Refusal::Unsigned)
    );
    assert!(sec.is_signing());
    // A signed zero key turns signing off.
    let off = signed_encoder(KEY).encode(&setup_signing([0; 32]));
    assert_eq!(sec.admit(&inbound(&off)), Verdict::Consumed);
    assert!(!sec.is_signing());
    assert_eq!(sec.counters().setup_signing_accepted, 2);
}

#[test]
fn setup_signing_writes_the_key_file_and_signing_off_removes_it() {
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("rovbridge-keyfile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("vehicle.signing.key");
    let _ = std::fs::remove_file(&path);
    assert!(SigningKey::from_file_if_exists(&path).unwrap().is_none());
    let sec = Security::new(SecurityConfig {
        key_file: Some(path.clone()),
        accept_setup_signing: true,
        ..Default::default()
    });
    let mut plain = Encoder::new(255, 190);
    assert_eq!(
        sec.admit(&inbound(&plain.encode(&setup_signing(KEY)))),
        Verdict::Consumed
    );
    let meta = std::fs::metadata(&path).unwrap();
    assert_eq!(meta.permissions().mode() & 0o777, 0o600);
    let saved = SigningKey::from_file_if_exists(&path).unwrap().unwrap();
    assert_eq!(saved.expose(), &KEY);
    // A refused SETUP_SIGNING (unsigned while signing is on) leaves the file alone.
    assert_eq!(
        sec.admit(&inbound(&plain.encode(&setup_signing([9; 32])))),
        Verdict::Refused(Refusal::Unsigned)
    );
    assert_eq!(SigningKey::from_file(&path).unwrap().expose(), &KEY);
    // A signed new key replaces it; a signed zero key removes the file.
    let mut signed = signed_encoder(KEY);
    assert_eq!(
        sec.admit(&inbound(&signed.encode(&setup_signing([5; 32])))),
        Verdict::Consumed
    );
    assert_eq!(SigningKey::from_file(&path).unwrap().expose(), &[5; 32]);
    let mut signed = signed_encoder([5; 32]);
    assert_eq!(
        sec.admit(&inbound(&signed.encode(&setup_signing([0; 32])))),
        Verdict::Consumed
    );
    assert!(!path.exists());
    // No temporary file is left behind.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_key_change_is_announced_only_once_its_file_is_written() {
    // Another link's task takes the notices while SETUP_SIGNING is obeyed on this one. Before,
    // the notice was out as soon as the lock was let go and the file written after it: a
    // station told "Signing on, key ..." could find no key file yet (tests/trust.rs, 1 run in 3).
    let dir = std::env::temp_dir().join(format!("rovbridge-keyorder-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("vehicle.signing.key");
    for round in 0..20 {
        let _ = std::fs::remove_file(&path);
        let sec = Arc::new(Security::new(SecurityConfig {
            key_file: Some(path.clone()),
            accept_setup_signing: true,
            ..Default::default()
        }));
        let watcher = {
            let (sec, path) = (Arc::clone(&sec), path.clone());
            std::thread::spawn(move || loop {
                if !sec.take_notices().is_empty() {
                    return path.exists();
                }
                std::thread::yield_now();
            })
        };
        let frame = Encoder::new(255, 190).encode(&setup_signing(KEY));
        assert_eq!(sec.admit(&inbound(&frame)), Verdict::Consumed);
        assert!(
            watcher.join().unwrap(),
            "round {round}: the notice was out before the key file"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unwritable_key_file_keeps_the_key_in_memory() {
    let sec = Security::new(SecurityConfig {
        key_file: Some("/nonexistent-dir/rovbridge/signing.key".into()),
        accept_setup_signing: true,
        ..Default::default()
    });
    let setup = MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
        initial_timestamp: 0,
        target_system: 1,
        target_component: 1,
        secret_key: KEY,
    });
    let mut plain = Encoder::new(255, 190);
    assert_eq!(
        sec.admit(&inbound(&plain.encode(&setup))),
        Verdict::Consumed
    );
    assert!(sec.is_signing());
}

#[test]
fn the_default_key_file_sits_beside_the_params_file() {
    assert_eq!(
        default_key_file(Path::new("params/bluerov2.toml")),
        Path::new("params/bluerov2.signing.key")
    );
}

#[test]
fn a_published_allow_list_takes_effect_at_the_next_message() {
    let (publish, allowed_gcs) = watch::channel(None);
    let sec = Security::new(SecurityConfig {
        allowed_gcs,
        ..Default::default()
    });
    let mut other = Encoder::new(42, 190);
    assert_eq!(sec.admit(&inbound(&other.encode(&arm()))), Verdict::Admit);
    publish.send_replace(Some([255u8].into_iter().collect()));
    assert_eq!(
        sec.admit(&inbound(&other.encode(&arm()))),
        Verdict::Refused(Refusal::NotAllowed)
    );
    publish.send_replace(Some([255u8, 42].into_iter().collect()));
    assert_eq!(sec.admit(&inbound(&other.encode(&arm()))), Verdict::Admit);
    // The publisher gone, the last list stays in force.
    publish.send_replace(Some([255u8].into_iter().collect()));
    drop(publish);
    assert_eq!(
        sec.admit(&inbound(&other.encode(&arm()))),
        Verdict::Refused(Refusal::NotAllowed)
    );
}

#[test]
fn allow_list_drops_changes_from_others_but_not_reads() {
    let sec = Security::new(SecurityConfig {
        allowed_gcs: fixed_allow_list(Some([255u8].into_iter().collect())),
        ..Default::default()
    });
    let mut other = Encoder::new(42, 190);
    assert_eq!(
        sec.admit(&inbound(&other.encode(&arm()))),
        Verdict::Refused(Refusal::NotAllowed)
    );
    let ts = MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1: 5,
        ..Default::default()
    });
    assert_eq!(sec.admit(&inbound(&other.encode(&ts))), Verdict::Admit);
    let mut ours = Encoder::new(255, 190);
    assert_eq!(sec.admit(&inbound(&ours.encode(&arm()))), Verdict::Admit);
    assert_eq!(sec.counters().not_allowed, 1);
}

/// Several ground-station links: one key for the vehicle (set on the trusted link, in force
/// on the other at once, unsigned changes refused there too), but SETUP_SIGNING obeyed only
/// on the link whose own kind is trusted, and each link's signatures carry its own link id.
#[test]
fn another_links_layer_shares_the_key_but_not_the_trust_for_setup_signing() {
    let serial = trusting();
    let network = serial.for_another_link(false, 1);
    let mut plain = Encoder::new(255, 190);
    assert_eq!(
        network.admit(&inbound(&plain.encode(&setup_signing(KEY)))),
        Verdict::Refused(Refusal::SetupSigning),
        "not obeyed on an untrusted link because another link is trusted"
    );
    assert!(!network.is_signing() && !serial.is_signing());
    assert_eq!(
        serial.admit(&inbound(&plain.encode(&setup_signing(KEY)))),
        Verdict::Consumed
    );
    assert!(network.is_signing(), "one key for every link");
    assert_eq!(
        network.admit(&inbound(&plain.encode(&arm()))),
        Verdict::Refused(Refusal::Unsigned)
    );
    assert_eq!(
        network.admit(&inbound(&signed_encoder(KEY).encode(&arm()))),
        Verdict::Admit
    );
    let out = Encoder::new(1, 1).encode(&arm());
    let signed = network.outgoing(&out).expect("signed");
    let raw = inbound(&signed);
    assert_eq!(
        raw.frame[raw.frame.len() - 13],
        1,
        "link id 1 in the signature"
    );
}

#[test]
fn with_an_allow_list_only_an_allowed_station_may_set_up_signing() {
    let sec = Security::new(SecurityConfig {
        accept_setup_signing: true,
        allowed_gcs: fixed_allow_list(Some([255u8].into_iter().collect())),
        ..Default::default()
    });
    let mut stranger = Encoder::new(66, 190);
    assert_eq!(
        sec.admit(&inbound(&stranger.encode(&setup_signing(KEY)))),
        Verdict::Refused(Refusal::NotAllowed)
    );
    assert!(!sec.is_signing(), "a stranger's key is not taken");
    let mut ours = Encoder::new(255, 190);
    assert_eq!(
        sec.admit(&inbound(&ours.encode(&setup_signing(KEY)))),
        Verdict::Consumed
    );
    assert!(sec.is_signing());
}
