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
//! `[flags]` then `[tag][len][len bytes]...`; flags bit 0 turns signing on on the
//! ground-station link, bit 1 on the plant link (a plant key, [`PLANT_KEY`]); tag % 8 is
//! 0 = ground-station bytes, 1 = plant bytes (both as a byte stream, resynchronised at every
//! start byte), 2 and 6 = clock tick (len * 20 ms, no bytes), 3 and 7 = ground-station bytes
//! whose frames the harness signs with the key (a ground station that holds it);
//! 4 = one whole ground-station datagram, 5 = one whole plant datagram, each with a two-byte
//! little-endian length (up to 65,535 bytes) and decoded as the UDP links decode a datagram
//! ([`FrameDecoder::decode_datagram`]), then admitted by that link's security layer.
//!
//! The rig also times the bridge's work (thread CPU time, so that a shared machine's preemption
//! is not counted) in the units the runner does it in without a break ([`Rig::slowest`]): decoding and admitting one datagram (the ground-station side), the
//! vehicle's handling of one message, one control step, one tick (the control side); the
//! invariant checks are not counted. A datagram larger than the UDP link takes
//! ([`MAX_DATAGRAM`]) is dropped unread, as the link drops it. `benches/fuzz_steps.rs` runs
//! many inputs and reports the slowest.

#![allow(deprecated)]

use mavlink::dialects::common::*;
use mavlink::{MavHeader, Message as _};
use rovbridge::control::{Stamp, StateSample, Target};
use rovbridge::link::security::{classify, Class, Verdict};
use rovbridge::link::{
    Encoder, FrameDecoder, Inbound, Security, SecurityConfig, SigningKey, MAX_DATAGRAM,
};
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

/// The plant key when the input turns plant signing on (flags bit 1).
pub const PLANT_KEY: [u8; 32] = [0x5a; 32];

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
    /// The bridge's security layer on the plant link, when plant signing is on.
    pub plant_security: Option<Security>,
    /// The longest piece of the bridge's work so far (thread CPU time): decoding and admitting
    /// one datagram, the vehicle's handling of one message, one control step or one tick.
    pub slowest: Duration,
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
        Self::with_plant_signing(params, signing, false)
    }

    /// A fresh vehicle with ground-station and plant signing each on or off.
    pub fn with_plant_signing(params: &Params, signing: bool, plant_signing: bool) -> Self {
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
        let plant_security = plant_signing.then(|| {
            Security::new(SecurityConfig {
                key: Some(SigningKey::from_bytes(PLANT_KEY)),
                accept_setup_signing: false,
                link_id: rovbridge::link::security::PLANT_LINK_ID,
                ..SecurityConfig::default()
            })
        });
        Self {
            vehicle,
            security,
            plant_security,
            slowest: Duration::ZERO,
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
        let mut rig = Self::with_plant_signing(params, flags & 1 != 0, flags & 2 != 0);
        while let [tag, len, tail @ ..] = rest {
            if let (4 | 5, [len_hi, tail @ ..]) = (tag % 8, tail) {
                let n = usize::from(u16::from_le_bytes([*len, *len_hi])).min(tail.len());
                let (bytes, tail) = tail.split_at(n);
                if tag % 8 == 4 {
                    rig.gcs_datagram(bytes);
                } else {
                    rig.plant_datagram(bytes);
                }
                rest = tail;
            } else {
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
        }
        rig
    }

    /// One whole ground-station datagram, decoded as the UDP link decodes one (up to the first
    /// byte that is not a frame) and admitted by the security layer.
    pub fn gcs_datagram(&mut self, bytes: &[u8]) {
        if bytes.len() > MAX_DATAGRAM {
            return;
        }
        let t0 = cpu_now();
        let admitted: Vec<_> = self
            .dec_gcs
            .decode_datagram(bytes)
            .into_iter()
            .map(|d| {
                let verdict = self.security.admit(&d.inbound);
                (d.inbound, verdict)
            })
            .collect();
        self.time(t0);
        for (inbound, verdict) in admitted {
            self.gcs_admitted(inbound, verdict, true);
        }
    }

    fn time(&mut self, since: Duration) {
        self.slowest = self.slowest.max(cpu_now().saturating_sub(since));
    }

    /// One whole plant datagram, decoded as the UDP link decodes one and admitted by the plant
    /// link's security layer when plant signing is on; then one control step.
    pub fn plant_datagram(&mut self, bytes: &[u8]) {
        if bytes.len() > MAX_DATAGRAM {
            return;
        }
        let t0 = cpu_now();
        let frames = self.dec_plant.decode_datagram(bytes);
        self.time(t0);
        self.plant_frames(frames.into_iter().map(|d| d.inbound));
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

    /// Plant bytes as they arrive on a plant byte stream (admitted by the plant link's security
    /// layer when plant signing is on).
    pub fn plant_bytes(&mut self, bytes: &[u8]) {
        let frames = self.dec_plant.decode_all(bytes);
        self.plant_frames(frames.into_iter().map(|d| d.inbound));
    }

    fn plant_frames(&mut self, frames: impl Iterator<Item = Inbound>) {
        for inbound in frames {
            if let Some(sec) = &self.plant_security {
                let t0 = cpu_now();
                let verdict = sec.admit(&inbound);
                self.time(t0);
                if verdict != Verdict::Admit {
                    continue;
                }
            }
            let before = self.snapshot();
            let t0 = cpu_now();
            self.vehicle
                .handle_plant(self.now, &inbound.header, &inbound.message);
            self.time(t0);
            self.handled += 1;
            self.check(&before, &Cause::Plant, false);
        }
        // The control step after everything that arrived together, as the runner does.
        let before = self.snapshot();
        let t0 = cpu_now();
        self.vehicle.step(self.now);
        self.time(t0);
        self.check(&before, &Cause::Step, false);
    }

    /// Advances the clock by `dt` and ticks the vehicle.
    pub fn tick(&mut self, dt: Duration) {
        self.now += dt;
        let before = self.snapshot();
        let t0 = cpu_now();
        self.vehicle.tick(self.now);
        self.time(t0);
        self.check(&before, &Cause::Tick, false);
    }

    fn gcs_inbound(&mut self, inbound: Inbound, unauthenticated: bool) {
        let verdict = self.security.admit(&inbound);
        self.gcs_admitted(inbound, verdict, unauthenticated);
    }

    fn gcs_admitted(&mut self, inbound: Inbound, verdict: Verdict, unauthenticated: bool) {
        let unauthenticated = unauthenticated && self.security.is_signing();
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
        let t0 = cpu_now();
        self.vehicle
            .handle_gcs(self.now, &inbound.header, &inbound.message);
        self.time(t0);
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
        let frame = match &self.plant_security {
            // The vehicle's side holds the plant key too.
            Some(_) => Security::new(SecurityConfig {
                key: Some(SigningKey::from_bytes(PLANT_KEY)),
                link_id: 7,
                ..SecurityConfig::default()
            })
            .outgoing(&frame)
            .expect("one frame")
            .into_owned(),
            None => frame,
        };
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

/// This thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`): the work timed, without the time the
/// kernel gave the CPU to other work (a shared machine preempts at any point).
fn cpu_now() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into `ts`, which outlives the call.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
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

pub use crate::fuzz_inputs::{seeds, Inputs};
