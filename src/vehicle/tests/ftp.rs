//! MAVLink FTP: what the endpoint answers at once.

use super::*;
use crate::vehicle::ftp;

#[test]
fn ftp_param_pck_is_nakked_at_once() {
    let mut r = Rig::new();
    let mut payload = [0u8; 251];
    payload[3] = ftp::op::OPEN_FILE_RO;
    let path = b"@PARAM/param.pck?withdefaults=1";
    payload[4] = path.len() as u8;
    payload[12..12 + path.len()].copy_from_slice(path);
    let out = r.gcs(MavMessage::FILE_TRANSFER_PROTOCOL(
        FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: 1,
            target_component: 1,
            payload,
        },
    ));
    let reply = out
        .iter()
        .find_map(|m| match m {
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => Some(f.clone()),
            _ => None,
        })
        .expect("FTP reply");
    assert_eq!((reply.target_system, reply.target_component), (255, 190));
    assert_eq!(reply.payload[3], ftp::op::NAK);
    assert_eq!(reply.payload[12], ftp::err::FILE_NOT_FOUND);
}
