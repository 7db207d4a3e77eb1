//! The byte-level vehicle rig of the property tests (`tests/proptest_vehicle.rs`) and the fuzz
//! target (`fuzz/src/bin/vehicle.rs`): a [`Vehicle`] fed through the link's own [`FrameDecoder`] and
//! [`Security`] layer, exactly as the runner feeds it, with an invariant check after every
//! message and every clock tick.
//!
//! Invariants (a violation panics, which the fuzzer reports as a crash):
//! 1. the active target is `None` or all finite;
//! 2. the parameters change only on an admitted PARAM_SET;
//! 3. the vehicle arms only on an admitted COMPONENT_ARM_DISARM command with param1 = 1;
//! 4. the mode changes only on an admitted SET_MODE / COMMAND_LONG / COMMAND_INT, or on a tick
//!    (failsafe actions); plant messages change neither mode, arming nor parameters;
//! 5. every thrust command to the plant is finite, within [-1, 1], and zero unless armed;
//! 6. one message makes at most [`MAX_REPLIES`] outgoing messages, and each of them encodes
//!    (and signs, with signing on) to exactly one frame;
//! 7. with signing on, bytes not signed with the key change nothing: whatever they contain,
//!    the security layer admits only read-only messages from them, and after the vehicle
//!    handled those, target, mode, arming and parameters are as before.
//!
//! Bytes come in records, so that one input can interleave both links and the clock:
//! `[flags]` then `[tag][len][len bytes]...`; flags bit 0 turns signing on; tag % 4 is
//! 0 = ground-station bytes, 1 = plant bytes, 2 = clock tick (len * 20 ms, no bytes),
//! 3 = ground-station bytes whose frames the harness signs with the key (a ground station
//! that holds it).

#![allow(deprecated)]

use mavlink::dialects::common::*;
use mavlink::{MavHeader, Message as _};
use rovbridge::control::{Stamp, StateSample, Target};
use rovbridge::link::security::{classify, Class, Verdict};
use rovbridge::link::{Encoder, FrameDecoder, Inbound, Security, SecurityConfig, SigningKey};
use rovbridge::params::Params;
use rovbridge::vehicle::{Dest, GateDecision, GateQuery, Mode, TargetGate, Vehicle};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

/// The key the bridge side holds when signing is on.
pub const KEY: [u8; 32] = [
    0x3a, 0x91, 0x5c, 0x07, 0xe2, 0x44, 0x18, 0xbd, 0x6f, 0x20, 0x8e, 0xd3, 0x71, 0x0c, 0xa5, 0x39,
    0xf6, 0x12, 0x87, 0x4b, 0xc0, 0x5e, 0x23, 0x9a, 0x0d, 0x68, 0xb1, 0x2f, 0xe9, 0x56, 0x74, 0xc8,
];

/// At most this many outgoing messages per input message (a PARAM_REQUEST_LIST answers with
/// every parameter; nothing should answer with more).
pub const MAX_REPLIES: usize = 2000;

/// Loads the repository's default parameters (`root` is the repository root).
pub fn default_params(root: &Path) -> Params {
    Params::load(root.join("params/bluerov2.toml")).expect("params/bluerov2.toml loads")
}

/// A gate that accepts targets within 20 m and 1 rad of the state, deterministically (the
/// real certificate is not what is under test here, and it is too slow for a fuzzer).
pub struct NearGate;

impl TargetGate for NearGate {
    fn decide(&self, q: &GateQuery) -> GateDecision {
        let e = q.error;
        if e.iter().all(|x| x.is_finite())
            && e[..3].iter().all(|x| x.abs() < 20.0)
            && e[3].abs() < 1.0
        {
            Ok("near".into())
        } else {
            Err("too far".into())
        }
    }
}

/// What a state change may be blamed on.
#[derive(Debug)]
enum Cause<'a> {
    Gcs(&'a MavMessage),
    Plant,
    /// A control step: the failsafes run first, like a tick's.
    Step,
    Tick,
}

#[derive(Debug, Clone, PartialEq)]
struct Snapshot {
    armed: bool,
    mode: Mode,
    target: Option<Target>,
    params: Params,
}

/// A vehicle, the bridge's security layer in front of it, and a ground station's signer.
pub struct Rig {
    /// The vehicle under test.
    pub vehicle: Vehicle,
    /// The bridge's security layer on the ground-station link.
    pub security: Security,
    /// A ground station holding [`KEY`] (signs frames for tag-3 records).
    gcs_signer: Security,
    /// Encoder of the structured ground station (system 255, component 190).
    gcs_enc: Encoder,
    gcs_signed_enc: Encoder,
    plant_enc: Encoder,
    dec_gcs: FrameDecoder,
    dec_plant: FrameDecoder,
    out_enc: Encoder,
    now: Duration,
    plant_stamp: u64,
    /// Messages the security layer admitted.
    pub admitted: u64,
    /// Messages the vehicle handled in all.
    pub handled: u64,
}

impl Rig {
    /// A fresh vehicle (disarmed, MANUAL) with signing on or off.
    pub fn new(params: &Params, signing: bool) -> Self {
        let vehicle = Vehicle::new(params.clone(), Box::new(NearGate)).expect("vehicle");
        let key = signing.then(|| SigningKey::from_bytes(KEY));
        let security = Security::new(SecurityConfig {
            key,
            ..SecurityConfig::default()
        });
        let gcs_signer = Security::new(SecurityConfig {
            key: Some(SigningKey::from_bytes(KEY)),
            link_id: 3,
            ..SecurityConfig::default()
        });
        let mut gcs_signed_enc = Encoder::new(255, 190);
        gcs_signed_enc.set_signing(Some(Arc::new(SigningKey::from_bytes(KEY).signing_data(1))));
        Self {
            vehicle,
            security,
            gcs_signer,
            gcs_enc: Encoder::new(255, 190),
            gcs_signed_enc,
            plant_enc: Encoder::new(1, 1),
            dec_gcs: FrameDecoder::default(),
            dec_plant: FrameDecoder::default(),
            out_enc: Encoder::new(1, 1),
            now: Duration::ZERO,
            plant_stamp: 1_000_000,
            admitted: 0,
            handled: 0,
        }
    }

    fn snapshot(&self) -> Snapshot {
        Snapshot {
            armed: self.vehicle.is_armed(),
            mode: self.vehicle.mode(),
            target: self.vehicle.target(),
            params: self.vehicle.params().clone(),
        }
    }

    /// Feeds one fuzz input (see the module docs for the format).
    pub fn feed(params: &Params, input: &[u8]) -> Self {
        let (flags, mut rest) = match input.split_first() {
            Some((f, r)) => (*f, r),
            None => (0, input),
        };
        let mut rig = Self::new(params, flags & 1 != 0);
        while let [tag, len, tail @ ..] = rest {
            let n = usize::from(*len).min(tail.len());
            let (bytes, tail) = tail.split_at(n);
            match tag % 4 {
                0 => rig.gcs_bytes(bytes),
                1 => rig.plant_bytes(bytes),
                2 => rig.tick(Duration::from_millis(20 * u64::from(*len))),
                _ => rig.gcs_bytes_signed_by_holder(bytes),
            }
            rest = if tag % 4 == 2 { &rest[2..] } else { tail };
        }
        rig
    }

    /// Ground-station bytes as they arrive on the link (unsigned unless they carry a
    /// signature of their own).
    pub fn gcs_bytes(&mut self, bytes: &[u8]) {
        self.gcs_frames(bytes, false);
    }

    fn gcs_frames(&mut self, bytes: &[u8], authenticated: bool) {
        for d in self.dec_gcs.decode_all(bytes) {
            self.gcs_inbound(d.inbound, !authenticated);
        }
    }

    /// Ground-station bytes whose frames are signed with [`KEY`] first.
    pub fn gcs_bytes_signed_by_holder(&mut self, bytes: &[u8]) {
        for d in self.dec_gcs.decode_all(bytes) {
            if let Some(signed) = self.gcs_signer.outgoing(&d.inbound.frame) {
                let signed = signed.into_owned();
                self.gcs_frames(&signed, true);
            }
        }
    }

    /// Plant bytes as they arrive on the plant link (no security there).
    pub fn plant_bytes(&mut self, bytes: &[u8]) {
        for d in self.dec_plant.decode_all(bytes) {
            let before = self.snapshot();
            self.vehicle
                .handle_plant(self.now, &d.inbound.header, &d.inbound.message);
            self.handled += 1;
            self.check(&before, &Cause::Plant, false);
        }
        // The control step after everything that arrived together, as the runner does.
        let before = self.snapshot();
        self.vehicle.step(self.now);
        self.check(&before, &Cause::Step, false);
    }

    /// Advances the clock by `dt` and ticks the vehicle.
    pub fn tick(&mut self, dt: Duration) {
        self.now += dt;
        let before = self.snapshot();
        self.vehicle.tick(self.now);
        self.check(&before, &Cause::Tick, false);
    }

    fn gcs_inbound(&mut self, inbound: Inbound, unauthenticated: bool) {
        let unauthenticated = unauthenticated && self.security.is_signing();
        let verdict = self.security.admit(&inbound);
        if verdict != Verdict::Admit {
            return;
        }
        self.admitted += 1;
        if unauthenticated {
            assert_eq!(
                classify(&inbound.message),
                Class::ReadOnly,
                "signing on: an unauthenticated {} was admitted",
                inbound.message.message_name()
            );
        }
        let before = self.snapshot();
        self.vehicle
            .handle_gcs(self.now, &inbound.header, &inbound.message);
        self.handled += 1;
        self.check(&before, &Cause::Gcs(&inbound.message), unauthenticated);
    }

    // ------------------------------------------------------------ structured messages

    /// Sends `m` from the ground station, unsigned.
    pub fn gcs_send(&mut self, m: &MavMessage) {
        let frame = self.gcs_enc.encode(m);
        self.gcs_bytes(&frame);
    }

    /// Sends `m` from the ground station, signed with [`KEY`].
    pub fn gcs_send_signed(&mut self, m: &MavMessage) {
        let frame = self.gcs_signed_enc.encode(m);
        self.gcs_frames(&frame, true);
    }

    /// Sends `m` signed when signing is on, unsigned otherwise.
    pub fn gcs_send_auth(&mut self, m: &MavMessage) {
        if self.security.is_signing() {
            self.gcs_send_signed(m)
        } else {
            self.gcs_send(m)
        }
    }

    /// Sends one state sample at `eta` (at rest) from the plant, 20 ms after the last one.
    pub fn plant_state(&mut self, eta: [f64; 6]) {
        self.now += Duration::from_millis(20);
        self.plant_stamp += 20_000;
        let sample = StateSample {
            stamp: Stamp(self.plant_stamp),
            eta: eta.into(),
            nu: [0.0; 6].into(),
        };
        let frame = self
            .plant_enc
            .encode(&rovbridge::contract::state_message(&sample));
        self.plant_bytes(&frame);
    }

    /// Fresh state, GUIDED and armed (authenticated when signing is on).
    pub fn armed_in_guided(&mut self) {
        self.plant_state([0.0; 6]);
        self.gcs_send_auth(&command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0]));
        self.gcs_send_auth(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0]));
        assert!(self.vehicle.is_armed(), "armed");
        assert_eq!(self.vehicle.mode(), Mode::Guided);
    }

    // ------------------------------------------------------------ invariants

    fn check(&mut self, before: &Snapshot, cause: &Cause<'_>, unauthenticated: bool) {
        let after = self.snapshot();
        if let Some(t) = after.target {
            assert!(
                t.position.iter().all(|x| x.is_finite()) && t.yaw.is_finite(),
                "non-finite target {t:?} after {cause:?}"
            );
        }
        let gcs = match cause {
            Cause::Gcs(m) => Some(*m),
            _ => None,
        };
        if after.params != before.params {
            assert!(
                matches!(gcs, Some(MavMessage::PARAM_SET(_))),
                "parameters changed by {cause:?}"
            );
        }
        if after.armed && !before.armed {
            assert!(gcs.is_some_and(is_arm_command), "armed by {cause:?}");
        }
        if after.mode != before.mode {
            assert!(
                matches!(cause, Cause::Tick | Cause::Step)
                    || matches!(
                        gcs,
                        Some(
                            MavMessage::SET_MODE(_)
                                | MavMessage::COMMAND_LONG(_)
                                | MavMessage::COMMAND_INT(_)
                        )
                    ),
                "mode {:?} -> {:?} by {cause:?}",
                before.mode,
                after.mode
            );
        }
        if matches!(cause, Cause::Plant | Cause::Step) {
            // A restarted vehicle (or a failsafe) may disarm; nothing on the plant side arms.
            assert!(
                !after.armed || before.armed,
                "armed by a plant message or a control step"
            );
        }
        if unauthenticated {
            assert_eq!(
                (&after.target, after.mode, after.armed),
                (&before.target, before.mode, before.armed),
                "signing on: state changed by an unauthenticated {cause:?}"
            );
            assert_eq!(after.params, before.params);
            assert!(
                self.security.is_signing(),
                "signing turned off unauthenticated"
            );
        }
        let mut replies = 0usize;
        let out: Vec<(Dest, MavMessage)> = self.vehicle.drain().collect();
        for (dest, m) in out {
            replies += 1;
            if let (Dest::Plant, MavMessage::HIL_ACTUATOR_CONTROLS(c)) = (dest, &m) {
                for u in c.controls {
                    assert!(u.is_finite() && (-1.0..=1.0).contains(&u), "thrust {u}");
                    assert!(after.armed || u == 0.0, "thrust {u} while disarmed");
                }
            }
            let frame = self.out_enc.encode(&m);
            let sent = self
                .security
                .outgoing(&frame)
                .expect("an encoded message is one frame and can be signed");
            assert_eq!(
                FrameDecoder::default().decode_all(&sent).len(),
                1,
                "outgoing {} does not decode",
                m.message_name()
            );
        }
        assert!(replies <= MAX_REPLIES, "{replies} replies to {cause:?}");
    }
}

/// Whether `m` is an arm command (COMPONENT_ARM_DISARM with param1 = 1).
pub fn is_arm_command(m: &MavMessage) -> bool {
    match m {
        MavMessage::COMMAND_LONG(c) => {
            c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.param1 == 1.0
        }
        MavMessage::COMMAND_INT(c) => {
            c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.param1 == 1.0
        }
        _ => false,
    }
}

/// A COMMAND_LONG to system 1 component 1 with param1 and param2.
pub fn command(command: MavCmd, p: [f32; 2]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command,
        param1: p[0],
        param2: p[1],
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

/// SET_POSITION_TARGET_LOCAL_NED to system 1.
pub fn local_target(frame: MavFrame, mask: u16, xyz: [f32; 3], yaw: f32) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: xyz[0],
        y: xyz[1],
        z: xyz[2],
        yaw,
        type_mask: PositionTargetTypemask::from_bits_truncate(mask),
        coordinate_frame: frame,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

/// A header from system 255 component 190.
pub fn gcs_header() -> MavHeader {
    MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    }
}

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
