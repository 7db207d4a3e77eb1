//! I/O: `rovbridge sim` — the bridge and a `rov-sitl` child process wired together on loopback,
//! so that a ground station sees a submarine it can fly.

use crate::link::{Link, LinkAddr};
use anyhow::Context;
use std::path::{Path, PathBuf};
use tokio::process::{Child, Command};

/// Where the `rov-sitl` binary is: beside this executable (cargo puts both in `target/<profile>`).
pub fn default_sitl_binary() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("rovbridge"));
    exe.with_file_name("rov-sitl")
}

/// Binds the bridge's plant link on loopback and starts `rov-sitl` against it.
///
/// `extra` are passed to rov-sitl unchanged (lockstep, speed-up, link model flags).
pub async fn start_sitl(
    sitl: &Path,
    params: &Path,
    extra: &[String],
) -> anyhow::Result<(Link, Child)> {
    let plant = Link::open(&"udpin:127.0.0.1:0".parse::<LinkAddr>()?).await?;
    if !sitl.exists() {
        anyhow::bail!(
            "{} not found: build the workspace first (cargo build --workspace)",
            sitl.display()
        );
    }
    let mut command = Command::new(sitl);
    // SAFETY: prctl in the forked child before exec only sets a kernel attribute; it touches no
    // memory of ours. It makes the simulator die with the bridge, even if the bridge is killed.
    unsafe {
        command.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let child = command
        .arg("--params")
        .arg(params)
        .arg("--link")
        .arg(format!("udpout:{}", plant.local))
        .args(extra)
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("starting {}", sitl.display()))?;
    Ok((plant, child))
}
