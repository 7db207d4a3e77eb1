//! Property tests (proptest) on the path bytes -> link decoder -> security layer -> vehicle,
//! with the invariants of `rovbridge_testkit::harness` checked after every message: random bytes,
//! mutated flights, and structured messages with any field values (NaN, infinities, huge
//! counts, unknown names), with signing off and on.

#![allow(deprecated)]

use rovbridge_testkit::harness;

use harness::*;
use mavlink::dialects::common::*;
use proptest::prelude::*;
use rovbridge::link::security::{classify, Class};
use rovbridge::link::{Encoder, FrameDecoder, SigningKey};
use rovbridge::params::Params;
use std::sync::{Arc, OnceLock};
use std::time::Duration;

fn params() -> &'static Params {
    static P: OnceLock<Params> = OnceLock::new();
    P.get_or_init(|| default_params(env!("CARGO_MANIFEST_DIR").as_ref()))
}

fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        3 => -30.0f32..30.0,
        1 => proptest::num::f32::ANY,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
    ]
}

fn any_command() -> impl Strategy<Value = MavCmd> {
    use MavCmd::*;
    prop_oneof![
        Just(MAV_CMD_COMPONENT_ARM_DISARM),
        Just(MAV_CMD_DO_SET_MODE),
        Just(MAV_CMD_SET_MESSAGE_INTERVAL),
        Just(MAV_CMD_REQUEST_MESSAGE),
        Just(MAV_CMD_DO_REPOSITION),
        Just(MAV_CMD_NAV_WAYPOINT),
        Just(MAV_CMD_DO_FLIGHTTERMINATION),
        Just(MAV_CMD_PREFLIGHT_STORAGE),
        Just(MAV_CMD_MISSION_START),
    ]
}

fn any_frame() -> impl Strategy<Value = MavFrame> {
    use MavFrame::*;
    prop_oneof![
        Just(MAV_FRAME_LOCAL_NED),
        Just(MAV_FRAME_LOCAL_OFFSET_NED),
        Just(MAV_FRAME_BODY_NED),
        Just(MAV_FRAME_BODY_OFFSET_NED),
        Just(MAV_FRAME_BODY_FRD),
        Just(MAV_FRAME_GLOBAL),
        Just(MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
    ]
}

fn name16() -> impl Strategy<Value = [u8; 16]> {
    prop_oneof![
        Just(*b"FS_GCS_ENABLE\0\0\0"),
        Just(*b"FS_GCS_TIMEOUT\0\0"),
        Just(*b"NO_SUCH_PARAM\0\0\0"),
        any::<[u8; 16]>(),
    ]
}

/// Ground-station messages that matter to the vehicle, with any field values.
fn any_gcs_message() -> impl Strategy<Value = MavMessage> {
    let target = (
        any_frame(),
        any::<u16>(),
        [any_f32(), any_f32(), any_f32()],
        any_f32(),
        prop_oneof![Just(1u8), any::<u8>()],
    )
        .prop_map(|(frame, mask, xyz, yaw, sys)| {
            let mut m = local_target(frame, mask, xyz, yaw);
            if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) = &mut m {
                d.target_system = sys;
            }
            m
        });
    let cmd_long = (
        any_command(),
        proptest::array::uniform7(any_f32()),
        any::<bool>(),
    )
        .prop_map(|(command, p, int)| {
            if int {
                MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                    command,
                    param1: p[0],
                    param2: p[1],
                    param3: p[2],
                    param4: p[3],
                    x: p[4] as i32,
                    y: p[5] as i32,
                    z: p[6],
                    frame: MavFrame::MAV_FRAME_GLOBAL,
                    target_system: 1,
                    target_component: 1,
                    ..Default::default()
                })
            } else {
                MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                    command,
                    param1: p[0],
                    param2: p[1],
                    param3: p[2],
                    param4: p[3],
                    param5: p[4],
                    param6: p[5],
                    param7: p[6],
                    target_system: 1,
                    target_component: 1,
                    confirmation: 0,
                })
            }
        });
    prop_oneof![
        3 => target,
        3 => cmd_long,
        1 => any::<u32>().prop_map(|custom_mode| MavMessage::SET_MODE(SET_MODE_DATA {
            custom_mode,
            target_system: 1,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        })),
        1 => (name16(), any_f32()).prop_map(|(param_id, param_value)| {
            MavMessage::PARAM_SET(PARAM_SET_DATA {
                param_value,
                target_system: 1,
                target_component: 1,
                param_id: param_id.into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            })
        }),
        1 => (name16(), any::<i16>()).prop_map(|(param_id, param_index)| {
            MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index,
                target_system: 1,
                target_component: 1,
                param_id: param_id.into(),
            })
        }),
        1 => (any::<i64>(), any::<i64>()).prop_map(|(tc1, ts1)| MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1,
            ts1,
            ..Default::default()
        })),
        1 => any::<u16>().prop_map(|count| MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })),
        1 => (any::<u16>(), any_f32(), any_f32()).prop_map(|(seq, x, y)| {
            MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                seq,
                x: x as i32,
                y: y as i32,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                current: 2,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            })
        }),
        1 => Just(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            ..Default::default()
        })),
        1 => Just(MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        })),
    ]
}

/// A step of a structured run: a ground-station message, a state sample, or a clock tick.
#[derive(Debug, Clone)]
enum Step {
    Gcs(Box<MavMessage>),
    State([f64; 6]),
    Tick(u16),
}

fn any_step() -> impl Strategy<Value = Step> {
    prop_oneof![
        4 => any_gcs_message().prop_map(|m| Step::Gcs(Box::new(m))),
        2 => proptest::array::uniform6(-5.0f64..5.0).prop_map(Step::State),
        1 => (0u16..3000).prop_map(Step::Tick),
    ]
}

fn mutate(mut seed: Vec<u8>, edits: &[(usize, u8)]) -> Vec<u8> {
    for &(at, b) in edits {
        if !seed.is_empty() {
            let i = at % seed.len();
            seed[i] ^= b;
        }
    }
    seed
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_keep_the_invariants(input in proptest::collection::vec(any::<u8>(), 0..2048)) {
        Rig::feed(params(), &input);
    }

    #[test]
    fn mutated_flights_keep_the_invariants(
        which in 0usize..3,
        edits in proptest::collection::vec((any::<usize>(), 1u8..=255), 0..8),
    ) {
        let seed = seeds().swap_remove(which);
        Rig::feed(params(), &mutate(seed, &edits));
    }

    #[test]
    fn structured_messages_keep_the_invariants(
        signing in any::<bool>(),
        steps in proptest::collection::vec(any_step(), 1..40),
    ) {
        let mut rig = Rig::new(params(), signing);
        rig.armed_in_guided();
        for step in steps {
            match step {
                Step::Gcs(m) => rig.gcs_send_auth(&m),
                Step::State(eta) => rig.plant_state(eta),
                Step::Tick(ms) => rig.tick(Duration::from_millis(u64::from(ms))),
            }
        }
    }

    #[test]
    fn with_signing_on_unsigned_or_wrongly_signed_messages_change_nothing(
        steps in proptest::collection::vec((any_gcs_message(), any::<bool>()), 1..30),
    ) {
        let mut rig = Rig::new(params(), true);
        rig.armed_in_guided();
        rig.gcs_send_signed(&local_target(MavFrame::MAV_FRAME_LOCAL_NED, 0x09F8, [1.0, 1.0, 0.5], 0.0));
        let target = rig.vehicle.target();
        prop_assert!(target.is_some());
        let mut wrong = Encoder::new(255, 190);
        wrong.set_signing(Some(Arc::new(SigningKey::from_bytes([0x55; 32]).signing_data(0))));
        let refused_before = rig.security.counters().refused();
        let mut changing = 0u64;
        for (m, signed_wrongly) in steps {
            if classify(&m) == Class::Changing {
                changing += 1;
            }
            if signed_wrongly {
                let frame = wrong.encode(&m);
                rig.gcs_bytes(&frame);
            } else {
                rig.gcs_send(&m);
            }
        }
        // A wrongly signed read-only message is refused too, so at least every changing one.
        prop_assert!(rig.security.counters().refused() - refused_before >= changing);
        prop_assert_eq!(rig.vehicle.target(), target);
        prop_assert!(rig.vehicle.is_armed());
    }

    #[test]
    fn a_replayed_signed_frame_is_refused(m in any_gcs_message()) {
        let mut rig = Rig::new(params(), true);
        let mut enc = Encoder::new(255, 190);
        enc.set_signing(Some(Arc::new(SigningKey::from_bytes(KEY).signing_data(0))));
        let frame = enc.encode(&m);
        let mut dec = FrameDecoder::default();
        let first = dec.decode_all(&frame).remove(0).inbound;
        prop_assert_eq!(rig.security.admit(&first), rovbridge::link::security::Verdict::Admit);
        let replayed = rig.security.counters().replayed;
        rig.gcs_bytes(&frame);
        prop_assert_eq!(rig.security.counters().replayed, replayed + 1);
    }

    #[test]
    fn key_files_parse_as_hex_or_raw(key in any::<[u8; 32]>(), upper in any::<bool>(), pad in "[ \n\t]{0,3}") {
        prop_assume!(key.iter().any(|&b| b != 0));
        let hex: String = key.iter().map(|b| if upper { format!("{b:02X}") } else { format!("{b:02x}") }).collect();
        let text = format!("{pad}{hex}{pad}");
        prop_assert_eq!(*SigningKey::parse(text.as_bytes()).unwrap().expose(), key);
        prop_assert_eq!(*SigningKey::parse(&key).unwrap().expose(), key);
    }
}

#[test]
fn the_seeds_fly_so_the_fuzzer_starts_deep() {
    let seeds = seeds();
    let unsigned = Rig::feed(params(), &seeds[0]);
    assert!(unsigned.vehicle.is_armed(), "the unsigned seed arms");
    assert!(unsigned.vehicle.target().is_some());
    let signed = Rig::feed(params(), &seeds[1]);
    assert!(signed.vehicle.is_armed(), "the holder-signed seed arms");
    let refused = Rig::feed(params(), &seeds[2]);
    assert!(
        !refused.vehicle.is_armed(),
        "unsigned commands do not arm a signing vehicle"
    );
    assert!(refused.security.counters().unsigned_refused >= 3);
}
