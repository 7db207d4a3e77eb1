//! Fixtures of the signing tests: a key, key files, a ground station that signs, the commands
//! the tests send and a look at the vehicle's armed bit over its heartbeats.

use crate::{rovbridge_bin, scratch_dir, sim_args, spawn_ready_command, Gcs, Proc};
use mavlink::dialects::common::*;
use rovbridge::link::{Security, SecurityConfig, SigningKey};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tokio::process::Command;

/// The test key.
pub const KEY: [u8; 32] = [
    0xc4, 0x1f, 0x88, 0x2b, 0x6e, 0x93, 0x05, 0xda, 0x47, 0xb2, 0x19, 0x7c, 0xe0, 0x3d, 0x56, 0xa1,
    0x0b, 0xf8, 0x64, 0x9e, 0x23, 0xc7, 0x5a, 0x81, 0x3f, 0xd4, 0x16, 0x6b, 0xe9, 0x02, 0x75, 0xbc,
];

/// `key` as lower-case hex.
pub fn hex(key: &[u8]) -> String {
    key.iter().map(|b| format!("{b:02x}")).collect()
}

/// Writes KEY as hex into `path` with mode 0600.
pub fn write_key(path: &Path) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::write(path, hex(&KEY) + "\n").unwrap();
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).unwrap();
}

/// KEY as hex in a 0600 file of a fresh scratch directory.
pub fn key_file(name: &str) -> PathBuf {
    let path = scratch_dir(name).join("signing.key");
    write_key(&path);
    path
}

/// A ground station whose link signs everything it sends with `key` (link id 1) and refuses
/// whatever arrives unsigned or badly signed.
pub async fn signing_gcs(key: [u8; 32]) -> Gcs {
    let mut gcs = Gcs::bind().await;
    gcs.link.secure(Arc::new(Security::new(SecurityConfig {
        key: Some(SigningKey::from_bytes(key)),
        link_id: 1,
        ..SecurityConfig::default()
    })));
    gcs
}

/// A COMMAND_LONG that arms (or disarms) the vehicle.
pub fn arm_command(arm: bool) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        param1: if arm { 1.0 } else { 0.0 },
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

/// A COMMAND_LONG that switches to GUIDED.
pub fn guided_command() -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        param1: 1.0,
        param2: 4.0,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

/// A SETUP_SIGNING to the vehicle with `key`.
pub fn setup_signing(key: [u8; 32]) -> MavMessage {
    MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
        initial_timestamp: 0,
        target_system: 1,
        target_component: 1,
        secret_key: key,
    })
}

/// The armed bits of the next `n` heartbeats.
pub async fn armed_over(gcs: &mut Gcs, n: usize) -> Vec<bool> {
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

/// `rovbridge sim --lockstep` on `params` with `extra`, its stderr logged to `log` (with
/// RUST_LOG=debug, so the log is as talkative as it gets).
pub async fn start_logged(params: &Path, gcs_addr: &str, extra: &[&str], log: &Path) -> Proc {
    let mut args = sim_args(params, gcs_addr, &["--lockstep"]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let mut command = Command::new(rovbridge_bin());
    command
        .args(&args)
        .env("RUST_LOG", "debug")
        .stderr(std::fs::File::create(log).unwrap());
    spawn_ready_command(command).await
}

/// [`start_logged`] with SETUP_SIGNING obeyed on the loopback link the tests use
/// (`--setup-signing-on loopback`).
pub async fn start_trusting_loopback(params: &Path, gcs_addr: &str, log: &Path) -> Proc {
    start_logged(params, gcs_addr, &["--setup-signing-on", "loopback"], log).await
}
