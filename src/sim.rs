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
    // SAFETY: prctl and setpgid in the forked child before exec only set kernel attributes;
    // they touch no memory of ours.
    // - PR_SET_PDEATHSIG: the simulator dies with the bridge, even if the bridge is killed.
    // - setpgid(0, 0): the simulator gets a process group of its own, so a terminal's Ctrl-C
    //   (SIGINT to the foreground group) reaches only the bridge, which then stops the
    //   simulator itself. Otherwise both get the signal and the simulator's clean exit can win
    //   the race against the bridge's own shutdown and be reported as a crash.
    unsafe {
        command.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 || libc::setpgid(0, 0) != 0 {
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
