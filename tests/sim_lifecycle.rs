//! `rovbridge sim` as a user runs it: SIGTERM, or a terminal's Ctrl-C (SIGINT to the whole
//! process group), stops both processes cleanly, and a crash of the simulator is reported with
//! a non-zero exit.

use rovbridge_testkit as common;

use common::*;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::Command;

/// Starts `rovbridge sim --lockstep` and returns it with the simulator's pid (from its ready
/// line).
async fn start() -> (tokio::process::Child, i32) {
    start_in(Command::new(rovbridge_bin()), &["--lockstep"]).await
}

/// [`start`] with a command set up beforehand (e.g. in a process group of its own) and the
/// given further flags (none: real time, as a user at a terminal runs it).
async fn start_in(mut command: Command, flags: &[&str]) -> (tokio::process::Child, i32) {
    let mut child = command
        .arg("sim")
        .args(flags)
        .args(["--gcs", "udpout:127.0.0.1:9", "--params"])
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

/// A terminal's Ctrl-C: SIGINT to every process of the foreground group at once, as the tty
/// driver sends it. Twenty times, because the failure it guards against was a race (the
/// simulator's own clean exit seen first, reported as "rov-sitl exited unexpectedly").
#[tokio::test]
async fn ctrl_c_to_the_process_group_stops_cleanly_every_time() {
    for run in 0..20 {
        let mut command = Command::new(rovbridge_bin());
        command.process_group(0);
        let (mut child, sitl) = start_in(command, &[]).await;
        let group = child.id().unwrap() as i32;
        // Real time, flying: vary the moment, so the signal lands at different points of the
        // bridge's and the simulator's loops.
        tokio::time::sleep(Duration::from_millis(100 + 50 * (run % 5))).await;
        // SAFETY: killpg(2) on the process group of our own child.
        assert_eq!(unsafe { libc::killpg(group, libc::SIGINT) }, 0);
        let status = tokio::time::timeout(Duration::from_secs(10), child.wait())
            .await
            .expect("rovbridge exits after Ctrl-C")
            .unwrap();
        assert!(
            status.success(),
            "run {run}: Ctrl-C must stop cleanly: {status}"
        );
        let gone = tokio::time::timeout(Duration::from_secs(5), async {
            while alive(sitl) {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
        .await;
        assert!(gone.is_ok(), "run {run}: rov-sitl still running");
    }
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

/// A log that goes to a pipe or a file (a CI job, `2> log`) is plain text: ANSI colour codes
/// only on a terminal.
#[tokio::test]
async fn a_piped_log_has_no_colour_codes() {
    let mut command = Command::new(rovbridge_bin());
    command.stderr(std::process::Stdio::piped());
    let (mut child, _sitl) = start_in(command, &["--lockstep"]).await;
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id().unwrap() as i32, libc::SIGTERM) };
    let mut log = String::new();
    let mut stderr = child.stderr.take().unwrap();
    tokio::time::timeout(Duration::from_secs(10), async {
        use tokio::io::AsyncReadExt;
        stderr.read_to_string(&mut log).await.unwrap();
    })
    .await
    .expect("the log ends when the bridge exits");
    let _ = child.wait().await;
    assert!(log.contains("INFO"), "the bridge logged: {log}");
    assert!(
        !log.contains('\u{1b}'),
        "escape codes in a piped log: {log:?}"
    );
}
