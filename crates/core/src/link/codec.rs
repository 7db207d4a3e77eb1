//! Framing with rust-mavlink: encode messages into MAVLink 2 frames (signed when a key is set),
//! and decode every valid frame out of a byte buffer, counting what was not a frame.

use super::Inbound;
use mavlink::dialects::common::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::SigningData;
use mavlink::{MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, MavlinkReader, Message as _};
use std::sync::Arc;

/// Builds outgoing MAVLink 2 frames for one sender (system and component id) on one link.
pub struct Encoder {
    system_id: u8,
    component_id: u8,
    sequence: u8,
    signing: Option<Arc<SigningData>>,
}

impl Encoder {
    /// An encoder that sends as `system_id`/`component_id`, unsigned.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
            sequence: 0,
            signing: None,
        }
    }

    /// Signs every frame from now on with `signing` (or stops signing with `None`).
    pub fn set_signing(&mut self, signing: Option<Arc<SigningData>>) {
        self.signing = signing;
    }

    /// Whether frames are signed.
    pub fn is_signing(&self) -> bool {
        self.signing.is_some()
    }

    /// Encodes one message as a MAVLink 2 frame.
    pub fn encode(&mut self, message: &MavMessage) -> Vec<u8> {
        let header = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut raw = MAVLinkV2MessageRaw::new();
        match &self.signing {
            Some(signing) => {
                raw.serialize_message_for_signing(header, message);
                signing.sign_message(&mut raw);
            }
            None => raw.serialize_message(header, message),
        }
        raw.raw_bytes().to_vec()
    }
}

/// A frame decoded from a buffer, with the facts the endpoint needs about it.
#[derive(Debug, Clone)]
pub struct Decoded {
    /// Header, message and the frame's bytes.
    pub inbound: Inbound,
    /// Whether the frame carried a MAVLink 2 signature (not yet verified).
    pub signed: bool,
}

/// Decodes the frames in a buffer (one UDP datagram, or a chunk of a serial stream).
#[derive(Debug, Default)]
pub struct FrameDecoder {
    /// Bytes that were not part of a valid frame.
    pub bytes_dropped: u64,
    /// Frames with a valid CRC whose payload did not parse.
    pub parse_errors: u64,
    /// MAVLink 2 frames with an incompatibility flag other than "signed" (0x01): only
    /// standard frames are taken, so rust-mavlink's 32-bit system id extension (0x02), which
    /// a standard station would read as another, truncated system id, is dropped here.
    pub unknown_flags: u64,
}

impl FrameDecoder {
    /// Every valid frame in `bytes`, in order. Garbage, bad CRCs and unknown message ids are
    /// skipped by rust-mavlink's frame decoder and counted here.
    pub fn decode_all(&mut self, bytes: &[u8]) -> Vec<Decoded> {
        let mut reader = MavlinkReader::new(bytes);
        let mut out = Vec::new();
        let mut consumed = 0usize;
        loop {
            match reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) => {
                    let frame = raw_frame(&raw).to_vec();
                    if !is_standard(&raw) {
                        self.unknown_flags += 1;
                        continue;
                    }
                    consumed += frame.len();
                    match decode_raw(&raw, frame) {
                        Some(d) => out.push(d),
                        None => self.parse_errors += 1,
                    }
                }
                Err(MessageReadError::Io(_)) => break,
                Err(MessageReadError::Parse(_)) => self.parse_errors += 1,
            }
        }
        self.bytes_dropped += (bytes.len().saturating_sub(consumed)) as u64;
        out
    }
}

impl FrameDecoder {
    /// Every valid frame of one datagram, which must hold whole frames back to back (as every
    /// MAVLink sender writes them). Unlike [`FrameDecoder::decode_all`], which resynchronises
    /// at every start byte (right for a byte stream, and a tlog), it stops at the first byte
    /// that does not start a frame, the first truncated frame and the first bad CRC, and drops
    /// (and counts) the rest: a datagram costs at most one pass over its bytes, however it was
    /// made. Frames with unknown incompatibility flags are dropped and counted
    /// ([`FrameDecoder::unknown_flags`]); one with the 32-bit system id flag (0x02) is skipped
    /// by its length, any other ends the datagram (its length is not known).
    pub fn decode_datagram(&mut self, bytes: &[u8]) -> Vec<Decoded> {
        let mut out = Vec::new();
        let mut at = 0;
        while at < bytes.len() {
            let (raw, len) = match frame_at(&bytes[at..]) {
                FrameAt::Frame(raw, len) => (Some(raw), len),
                FrameAt::Sysid32(len) => (None, len),
                FrameAt::UnknownFlags => {
                    self.unknown_flags += 1;
                    break;
                }
                FrameAt::NotAFrame => break,
            };
            let frame = bytes[at..at + len].to_vec();
            at += len;
            match raw {
                Some(raw) if !is_standard(&raw) => self.unknown_flags += 1,
                Some(raw) => match decode_raw(&raw, frame) {
                    Some(d) => out.push(d),
                    None => self.parse_errors += 1,
                },
                None => self.unknown_flags += 1,
            }
        }
        // What was not a frame, and frames with unknown flags.
        let taken: usize = out.iter().map(|d| d.inbound.frame.len()).sum();
        self.bytes_dropped += (bytes.len() - taken) as u64;
        out
    }
}

/// What starts a datagram's remaining bytes ([`frame_at`]). Returned and taken apart at once,
/// never stored: the large variant costs a copy, not memory.
#[allow(clippy::large_enum_variant)]
enum FrameAt {
    /// A whole frame with a valid CRC, and its length.
    Frame(MAVLinkMessageRaw, usize),
    /// A whole frame with the 32-bit system id flag (not checked further), and its length.
    Sysid32(usize),
    /// A MAVLink 2 start with an incompatibility flag no standard station sets (not 0x01 or
    /// 0x02): the frame's layout is unknown.
    UnknownFlags,
    /// Anything else: no start byte, a truncated frame, a bad CRC.
    NotAFrame,
}

/// What the start of `bytes` is.
fn frame_at(bytes: &[u8]) -> FrameAt {
    use mavlink::consts::{self, v1, v2};
    use mavlink::{MAVLinkV1MessageRaw, MAV_STX, MAV_STX_V2};
    let (Some(&stx), Some(&payload)) = (bytes.first(), bytes.get(1)) else {
        return FrameAt::NotAFrame;
    };
    let payload = usize::from(payload);
    match stx {
        MAV_STX => {
            let len = 1 + v1::HEADER_SIZE + payload + consts::CHECKSUM_SIZE;
            let Some(frame) = bytes.get(..len) else {
                return FrameAt::NotAFrame;
            };
            let mut buf = [0u8; v1::FRAME_SIZE];
            buf[..len].copy_from_slice(frame);
            let raw = MAVLinkV1MessageRaw::from_bytes_unparsed(buf);
            if raw.has_valid_crc::<MavMessage>() {
                FrameAt::Frame(MAVLinkMessageRaw::V1(raw), len)
            } else {
                FrameAt::NotAFrame
            }
        }
        MAV_STX_V2 => {
            let Some(&incompat) = bytes.get(2) else {
                return FrameAt::NotAFrame;
            };
            let signature = if incompat & v2::IFLAG_SIGNED != 0 {
                v2::SIGNATURE_SIZE
            } else {
                0
            };
            let len = 1 + v2::MIN_HEADER_SIZE + payload + consts::CHECKSUM_SIZE + signature;
            match incompat & !v2::IFLAG_SIGNED {
                0 => {}
                v2::IFLAG_SYSID32 => {
                    let len = len + v2::SYSID32_EXTRA_HEADER_SIZE;
                    return if len <= bytes.len() {
                        FrameAt::Sysid32(len)
                    } else {
                        FrameAt::NotAFrame
                    };
                }
                _ => return FrameAt::UnknownFlags,
            }
            let Some(frame) = bytes.get(..len) else {
                return FrameAt::NotAFrame;
            };
            let mut buf = [0u8; consts::MAX_FRAME_SIZE];
            buf[..len].copy_from_slice(frame);
            let raw = MAVLinkV2MessageRaw::from_bytes_unparsed(buf);
            if raw.has_valid_crc::<MavMessage>() {
                FrameAt::Frame(MAVLinkMessageRaw::V2(raw), len)
            } else {
                FrameAt::NotAFrame
            }
        }
        _ => FrameAt::NotAFrame,
    }
}

/// Whether a frame uses only standard MAVLink flags (MAVLink 1, or MAVLink 2 with no
/// incompatibility flag but "signed").
pub(crate) fn is_standard(raw: &MAVLinkMessageRaw) -> bool {
    match raw {
        MAVLinkMessageRaw::V1(_) => true,
        MAVLinkMessageRaw::V2(m) => {
            m.incompatibility_flags() & !mavlink::consts::v2::IFLAG_SIGNED == 0
        }
    }
}

/// The bytes of a raw frame as received.
pub fn raw_frame(raw: &MAVLinkMessageRaw) -> &[u8] {
    match raw {
        MAVLinkMessageRaw::V1(m) => m.raw_bytes(),
        MAVLinkMessageRaw::V2(m) => m.raw_bytes(),
    }
}

/// Parses a CRC-valid raw frame into a message.
pub fn decode_raw(raw: &MAVLinkMessageRaw, frame: Vec<u8>) -> Option<Decoded> {
    let message = MavMessage::parse(raw.version(), raw.message_id(), raw.payload()).ok()?;
    let signed = match raw {
        MAVLinkMessageRaw::V1(_) => false,
        MAVLinkMessageRaw::V2(m) => m.incompatibility_flags() & 0x01 != 0,
    };
    Some(Decoded {
        inbound: Inbound {
            header: MavHeader {
                system_id: raw.system_id(),
                component_id: raw.component_id(),
                sequence: raw.sequence(),
            },
            message,
            frame,
        },
        signed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{HEARTBEAT_DATA, STATUSTEXT_DATA};

    #[test]
    fn encode_then_decode_round_trips_through_garbage() {
        let mut enc = Encoder::new(1, 1);
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        let st = MavMessage::STATUSTEXT(STATUSTEXT_DATA::default());
        let mut bytes = vec![0xFD, 0x00, 0x13, 0x37];
        bytes.extend(enc.encode(&hb));
        bytes.extend([0xFE, 0x05, 0x00]);
        bytes.extend(enc.encode(&st));
        let mut dec = FrameDecoder::default();
        let got = dec.decode_all(&bytes);
        assert_eq!(got.len(), 2);
        assert!(matches!(got[0].inbound.message, MavMessage::HEARTBEAT(_)));
        assert!(matches!(got[1].inbound.message, MavMessage::STATUSTEXT(_)));
        assert_eq!(got[1].inbound.header.sequence, 1);
        assert_eq!(dec.bytes_dropped, 7);
    }

    #[test]
    fn a_datagram_ends_at_its_first_garbage_and_costs_one_pass() {
        let mut enc = Encoder::new(1, 1);
        let hb = enc.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        let st = enc.encode(&MavMessage::STATUSTEXT(STATUSTEXT_DATA::default()));
        let mut dec = FrameDecoder::default();
        assert_eq!(
            dec.decode_datagram(&[hb.clone(), st.clone()].concat())
                .len(),
            2
        );
        assert_eq!(dec.bytes_dropped, 0);
        // Garbage between them: the first frame is kept, the rest of the datagram dropped.
        let got = dec.decode_datagram(&[hb.clone(), vec![0xFE, 5, 0], st.clone()].concat());
        assert_eq!(got.len(), 1);
        assert_eq!(dec.bytes_dropped, (3 + st.len()) as u64);
        // 64 KB of start bytes: nothing, all dropped.
        let mut dec = FrameDecoder::default();
        assert!(dec.decode_datagram(&[0xFE; 65536]).is_empty());
        assert_eq!(dec.bytes_dropped, 65536);
        // A 32-bit system id frame is skipped by its length and counted.
        let mut sysid32 = hb.clone();
        sysid32[2] = mavlink::consts::v2::IFLAG_SYSID32;
        sysid32.splice(6..6, [0, 0, 0]);
        let mut dec = FrameDecoder::default();
        let got = dec.decode_datagram(&[sysid32, st.clone()].concat());
        assert_eq!(got.len(), 1);
        assert_eq!(dec.unknown_flags, 1);
        // Any other unknown flag (0x04) ends the datagram, and is counted too.
        let mut odd = hb.clone();
        odd[2] = 0x04;
        let mut dec = FrameDecoder::default();
        assert!(dec.decode_datagram(&[odd, st].concat()).is_empty());
        assert_eq!(dec.unknown_flags, 1);
    }

    #[test]
    fn corrupted_crc_is_dropped() {
        let mut enc = Encoder::new(1, 1);
        let mut frame = enc.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        let n = frame.len();
        frame[n - 1] ^= 0xFF;
        let mut dec = FrameDecoder::default();
        assert!(dec.decode_all(&frame).is_empty());
        assert_eq!(dec.bytes_dropped, n as u64);
    }
}
