//! `rovbridge sim` as a user runs it: SIGTERM stops both processes cleanly, and a crash of the
//! simulator is reported with a non-zero exit.

mod common;

use common::*;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::Command;

/// Starts `rovbridge sim` and returns it with the simulator's pid (from its ready line).
async fn start() -> (tokio::process::Child, i32) {
    let mut child = Command::new(rovbridge_bin())
        .args([
            "sim",
            "--lockstep",
            "--gcs",
            "udpout:127.0.0.1:9",
            "--params",
        ])
        .arg(default_params())
        .arg("--sitl")
        .arg(sitl_bin())
        .stdout(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let pid = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            let line = lines
                .next_line()
                .await
                .unwrap()
                .expect("sim printed its ready lines");
            if line.starts_with("rov-sitl ready") {
                return ready_field(&line, "pid").parse::<i32>().unwrap();
            }
        }
    })
    .await
    .expect("rov-sitl ready within 10 s");
    tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
    (child, pid)
}

fn alive(pid: i32) -> bool {
    // SAFETY: signal 0 only checks that the process exists.
    unsafe { libc::kill(pid, 0) == 0 }
}

#[tokio::test]
async fn sigterm_stops_bridge_and_simulator() {
    let (mut child, sitl) = start().await;
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id().unwrap() as i32, libc::SIGTERM) };
    let status = tokio::time::timeout(Duration::from_secs(10), child.wait())
        .await
        .expect("rovbridge exits after SIGTERM")
        .unwrap();
    assert!(status.success(), "clean stop: {status}");
    let gone = tokio::time::timeout(Duration::from_secs(5), async {
        while alive(sitl) {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    assert!(
        gone.is_ok(),
        "rov-sitl still running after the bridge stopped"
    );
}

#[tokio::test]
async fn a_simulator_crash_is_reported() {
    let (mut child, sitl) = start().await;
    // SAFETY: kill(2) on the simulator we started.
    unsafe { libc::kill(sitl, libc::SIGKILL) };
    let status = tokio::time::timeout(Duration::from_secs(10), child.wait())
        .await
        .expect("rovbridge exits when the simulator dies")
        .unwrap();
    assert!(
        !status.success(),
        "a crashed simulator must be an error: {status}"
    );
}
