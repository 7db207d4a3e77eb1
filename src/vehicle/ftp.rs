//! MAVLink FTP, answered but not served: every request gets its reply at once, so that
//! QGroundControl's and MAVProxy's `@PARAM/param.pck` download falls back to PARAM_REQUEST_LIST
//! immediately instead of timing out. Opening or listing anything is NAKed with FileNotFound,
//! session reset/terminate are ACKed, reads and writes without a session are NAKed with
//! InvalidSession, and unknown opcodes with UnknownCommand.

use super::{Dest, Vehicle};
use mavlink::dialects::common::{MavMessage, FILE_TRANSFER_PROTOCOL_DATA};
use mavlink::MavHeader;

/// FTP opcodes (MAVLink FTP specification).
pub mod op {
    /// Ends a session.
    pub const TERMINATE_SESSION: u8 = 1;
    /// Ends every session.
    pub const RESET_SESSIONS: u8 = 2;
    /// Lists a directory.
    pub const LIST_DIRECTORY: u8 = 3;
    /// Opens a file for reading.
    pub const OPEN_FILE_RO: u8 = 4;
    /// Reads from an open file.
    pub const READ_FILE: u8 = 5;
    /// Creates a file.
    pub const CREATE_FILE: u8 = 6;
    /// Writes to an open file.
    pub const WRITE_FILE: u8 = 7;
    /// Removes a file.
    pub const REMOVE_FILE: u8 = 8;
    /// Creates a directory.
    pub const CREATE_DIRECTORY: u8 = 9;
    /// Removes a directory.
    pub const REMOVE_DIRECTORY: u8 = 10;
    /// Opens a file for writing.
    pub const OPEN_FILE_WO: u8 = 11;
    /// Truncates a file.
    pub const TRUNCATE_FILE: u8 = 12;
    /// Renames a file.
    pub const RENAME: u8 = 13;
    /// CRC32 of a file.
    pub const CALC_FILE_CRC32: u8 = 14;
    /// Burst read of an open file.
    pub const BURST_READ_FILE: u8 = 15;
    /// Positive reply.
    pub const ACK: u8 = 128;
    /// Negative reply.
    pub const NAK: u8 = 129;
}

/// FTP NAK error codes.
pub mod err {
    /// Generic failure.
    pub const FAIL: u8 = 1;
    /// The session is not open.
    pub const INVALID_SESSION: u8 = 4;
    /// Unknown opcode.
    pub const UNKNOWN_COMMAND: u8 = 7;
    /// No such file or directory.
    pub const FILE_NOT_FOUND: u8 = 10;
}

/// The reply to one FTP request payload (251 bytes), or `None` for payloads that are replies
/// themselves or too short to carry a header.
pub fn reply(request: &[u8; 251]) -> Option<[u8; 251]> {
    let seq = u16::from_le_bytes([request[0], request[1]]);
    let session = request[2];
    let opcode = request[3];
    if opcode == op::ACK || opcode == op::NAK || opcode == 0 {
        return None;
    }
    let nak = |code: u8| (op::NAK, Some(code));
    let (answer, code) = match opcode {
        op::TERMINATE_SESSION | op::RESET_SESSIONS => (op::ACK, None),
        op::LIST_DIRECTORY
        | op::OPEN_FILE_RO
        | op::OPEN_FILE_WO
        | op::CALC_FILE_CRC32
        | op::REMOVE_FILE
        | op::REMOVE_DIRECTORY
        | op::TRUNCATE_FILE
        | op::RENAME => nak(err::FILE_NOT_FOUND),
        op::READ_FILE | op::BURST_READ_FILE | op::WRITE_FILE => nak(err::INVALID_SESSION),
        op::CREATE_FILE | op::CREATE_DIRECTORY => nak(err::FAIL),
        _ => nak(err::UNKNOWN_COMMAND),
    };
    let mut out = [0u8; 251];
    out[..2].copy_from_slice(&seq.wrapping_add(1).to_le_bytes());
    out[2] = session;
    out[3] = answer;
    out[5] = opcode; // req_opcode
    if let Some(code) = code {
        out[4] = 1; // size
        out[12] = code;
    }
    Some(out)
}

impl Vehicle {
    /// FILE_TRANSFER_PROTOCOL from the ground station: reply at once.
    pub(super) fn handle_ftp(&mut self, header: &MavHeader, m: &FILE_TRANSFER_PROTOCOL_DATA) {
        if !super::for_us(m.target_system, m.target_component) {
            return;
        }
        if let Some(payload) = reply(&m.payload) {
            self.send(
                Dest::Gcs,
                MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                    target_network: 0,
                    target_system: header.system_id as u8,
                    target_component: header.component_id,
                    payload,
                }),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(seq: u16, opcode: u8, path: &str) -> [u8; 251] {
        let mut p = [0u8; 251];
        p[..2].copy_from_slice(&seq.to_le_bytes());
        p[3] = opcode;
        p[4] = path.len() as u8;
        p[12..12 + path.len()].copy_from_slice(path.as_bytes());
        p
    }

    #[test]
    fn param_pck_is_file_not_found_at_once() {
        let r = reply(&request(
            7,
            op::OPEN_FILE_RO,
            "@PARAM/param.pck?withdefaults=1",
        ))
        .unwrap();
        assert_eq!(u16::from_le_bytes([r[0], r[1]]), 8);
        assert_eq!(
            (r[3], r[4], r[5], r[12]),
            (op::NAK, 1, op::OPEN_FILE_RO, err::FILE_NOT_FOUND)
        );
    }

    #[test]
    fn sessions_ack_reads_nak_unknown_nak() {
        let r = reply(&request(1, op::RESET_SESSIONS, "")).unwrap();
        assert_eq!((r[3], r[5]), (op::ACK, op::RESET_SESSIONS));
        let r = reply(&request(1, op::BURST_READ_FILE, "")).unwrap();
        assert_eq!((r[3], r[12]), (op::NAK, err::INVALID_SESSION));
        let r = reply(&request(1, 99, "")).unwrap();
        assert_eq!((r[3], r[12]), (op::NAK, err::UNKNOWN_COMMAND));
        let r = reply(&request(1, op::LIST_DIRECTORY, "/")).unwrap();
        assert_eq!(r[12], err::FILE_NOT_FOUND);
        assert!(reply(&request(1, op::NAK, "")).is_none());
    }
}
