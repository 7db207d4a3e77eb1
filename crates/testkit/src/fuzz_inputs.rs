//! Inputs for the vehicle rig ([`crate::harness`]): the fuzzer's seed flights ([`seeds`]) and
//! a deterministic stream of random inputs ([`Inputs`]) for runs without a coverage-guided
//! fuzzer (`benches/fuzz_steps.rs`, `tests/fuzz_datagrams.rs`). Each random input mixes
//! mutated seed flights, clock ticks and whole datagrams of up to 65,535 bytes on both links:
//! start bytes (0xFE, 0xFD) back to back, random bytes, valid frames back to back (unsigned,
//! signed with a forger's key or with the plant key, with the 32-bit system id flag or an
//! unknown incompatibility flag), with a corrupted byte or a truncated end.

#![allow(deprecated)]

use crate::harness::{command, local_target, PLANT_KEY};
use mavlink::dialects::common::*;
use rovbridge::control::{Stamp, StateSample};
use rovbridge::link::{Encoder, SigningKey};
use std::sync::Arc;

/// Seed inputs for the fuzzer: a flight (state, GUIDED, arm, target, ticks), with and
/// without signing, plus the same commands unsigned against a signing vehicle.
pub fn seeds() -> Vec<Vec<u8>> {
    let mut plant = Encoder::new(1, 1);
    let mut gcs = Encoder::new(255, 190);
    let sample = |stamp| StateSample {
        stamp: Stamp(stamp),
        eta: [0.0; 6].into(),
        nu: [0.0; 6].into(),
    };
    let flight = [
        command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0]),
        command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0]),
        local_target(MavFrame::MAV_FRAME_LOCAL_NED, 0x09F8, [1.0, 2.0, 0.5], 0.3),
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            ..Default::default()
        }),
        MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        }),
        MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
            target_system: 1,
            target_component: 1,
            initial_timestamp: 0,
            secret_key: [9; 32],
        }),
    ];
    let mut out = Vec::new();
    for (flags, gcs_tag) in [(0u8, 0u8), (1, 3), (1, 0)] {
        let mut input = vec![flags];
        let mut rec = |tag: u8, bytes: &[u8]| {
            input.push(tag);
            input.push(bytes.len() as u8);
            input.extend_from_slice(bytes);
        };
        rec(
            1,
            &plant.encode(&rovbridge::contract::state_message(&sample(1_000_000))),
        );
        for m in &flight {
            rec(gcs_tag, &gcs.encode(m));
            rec(
                1,
                &plant.encode(&rovbridge::contract::state_message(&sample(1_020_000))),
            );
        }
        input.extend_from_slice(&[2, 50]);
        out.push(input);
    }
    out
}

/// Random inputs, the same sequence for the same seed (xorshift64*: no dependency, and a
/// failing input is found again from its seed and index).
pub struct Inputs {
    state: u64,
    seeds: Vec<Vec<u8>>,
    /// Valid frames to build datagrams from.
    frames: Vec<Vec<u8>>,
}

/// The largest datagram generated (bytes): UDP's largest payload over IPv4 is 65,507; the
/// record's length field allows 65,535.
pub const MAX_RANDOM_DATAGRAM: usize = 65_535;

impl Inputs {
    /// The stream for `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            seeds: seeds(),
            frames: frames(),
        }
    }

    fn next_u64(&mut self) -> u64 {
        let mut x = self.state;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.state = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// A number in `0..n` (`n > 0`).
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// A length: small, frame-sized, up to the UDP link's limit, or up to 64 KB, alike.
    fn length(&mut self) -> usize {
        match self.below(4) {
            0 => self.below(64),
            1 => self.below(300),
            2 => self.below(4097),
            _ => self.below(MAX_RANDOM_DATAGRAM + 1),
        }
    }

    /// One datagram's bytes.
    fn datagram(&mut self) -> Vec<u8> {
        let len = self.length();
        let mut bytes = match self.below(4) {
            0 => vec![[0xFE, 0xFD][self.below(2)]; len],
            1 => (0..len).map(|_| self.next_u64() as u8).collect(),
            _ => {
                let mut b = Vec::with_capacity(len + 300);
                while b.len() < len.max(1) {
                    let f = self.below(self.frames.len());
                    b.extend_from_slice(&self.frames[f]);
                }
                b
            }
        };
        match self.below(4) {
            0 if !bytes.is_empty() => {
                let at = self.below(bytes.len());
                bytes[at] ^= 1 << self.below(8);
            }
            1 if !bytes.is_empty() => {
                let keep = self.below(bytes.len());
                bytes.truncate(keep);
            }
            _ => {}
        }
        bytes.truncate(MAX_RANDOM_DATAGRAM);
        bytes
    }

    /// One input in the rig's record format.
    fn input(&mut self) -> Vec<u8> {
        let mut input = vec![self.below(4) as u8];
        for _ in 0..1 + self.below(6) {
            match self.below(5) {
                // A seed flight's records, a few bytes changed.
                0 => {
                    let s = self.below(self.seeds.len());
                    let mut flight = self.seeds[s][1..].to_vec();
                    for _ in 0..self.below(4) {
                        let at = self.below(flight.len());
                        flight[at] = self.next_u64() as u8;
                    }
                    input.extend(flight);
                }
                1 => input.extend([2, self.below(256) as u8]),
                // A whole ground-station (tag 4) or plant (tag 5) datagram.
                _ => {
                    let tag = [4u8, 5][self.below(2)];
                    let bytes = self.datagram();
                    input.push(tag);
                    input.extend((bytes.len() as u16).to_le_bytes());
                    input.extend(bytes);
                }
            }
        }
        input
    }
}

impl Iterator for Inputs {
    type Item = Vec<u8>;

    fn next(&mut self) -> Option<Vec<u8>> {
        Some(self.input())
    }
}

/// A key that is not [`KEY`].
const FORGER_KEY: [u8; 32] = [0x11; 32];

/// Valid frames of both links, unsigned, signed with another key than the bridge's ground-station
/// key, and signed with the plant key, and frames with incompatibility flags a
/// standard station does not use (0x02, the 32-bit system id; 0x04).
fn frames() -> Vec<Vec<u8>> {
    let sample = StateSample {
        stamp: Stamp(1_020_000),
        eta: [0.1, 0.0, 0.5, 0.0, 0.0, 0.2].into(),
        nu: [0.0; 6].into(),
    };
    let messages = [
        command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0]),
        command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0]),
        local_target(MavFrame::MAV_FRAME_LOCAL_NED, 0x09F8, [1.0, 2.0, 0.5], 0.3),
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            ..Default::default()
        }),
        MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        }),
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            target_system: 1,
            target_component: 1,
            param_index: -1,
            param_id: "FS_GCS_ENABLE".into(),
        }),
        MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: 7,
            ..Default::default()
        }),
        rovbridge::contract::state_message(&sample),
    ];
    let mut gcs = Encoder::new(255, 190);
    // Signed with another key than the bridge's: a forgery (frames signed with the key are the
    // rig's tag-3 records, which it knows to be authenticated).
    let mut signed = Encoder::new(255, 190);
    signed.set_signing(Some(Arc::new(
        SigningKey::from_bytes(FORGER_KEY).signing_data(1),
    )));
    let mut plant_signed = Encoder::new(1, 1);
    plant_signed.set_signing(Some(Arc::new(
        SigningKey::from_bytes(PLANT_KEY).signing_data(2),
    )));
    let mut out = Vec::new();
    for m in &messages {
        let plain = gcs.encode(m);
        for flag in [0x02u8, 0x04] {
            let mut odd = plain.clone();
            odd[2] |= flag;
            if flag == 0x02 {
                odd.splice(6..6, [0, 0, 0]);
            }
            out.push(odd);
        }
        out.push(plain);
        out.push(signed.encode(m));
        out.push(plant_signed.encode(m));
    }
    out
}
