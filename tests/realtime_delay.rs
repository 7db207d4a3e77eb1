//! Real time, over real UDP: the bridge's DELAY_MS matches the round trip rov-sitl injects
//! (2 x 25 ms) within 5 ms, and pymavlink's TIMESYNC requests get correct replies with
//! GCS_RTT_MS streamed.

mod common;

use common::*;
use mavlink::dialects::common::*;
use std::time::Duration;

#[tokio::test]
async fn delay_ms_matches_the_injected_round_trip_in_real_time() {
    let mut gcs = Gcs::bind().await;
    let _sim = start_sim(&gcs, &["--link-delay", "const:25"]).await;
    gcs.wait_heartbeat().await;
    let mut reports = Vec::new();
    while reports.len() < 12 {
        let v = gcs
            .wait_for(Duration::from_secs(10), "DELAY_MS", |m| match m {
                MavMessage::NAMED_VALUE_FLOAT(n) if n.name.to_str().ok() == Some("DELAY_MS") => {
                    Some(n.value)
                }
                _ => None,
            })
            .await;
        reports.push(f64::from(v));
    }
    // Skip the first second: the loop is still starting.
    let mut steady: Vec<f64> = reports[4..].to_vec();
    steady.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let median = steady[steady.len() / 2];
    assert!(
        (median - 50.0).abs() <= 5.0,
        "median DELAY_MS {median:.2} ms, injected 50 ms; reports {reports:?}"
    );
}

#[tokio::test]
async fn pymavlink_timesync_gets_replies_and_gcs_rtt_is_streamed() {
    let python = std::env::var("ROVBRIDGE_PYTHON").unwrap_or_else(|_| "python3".into());
    // pymavlink listens; the bridge sends to it.
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let script = tokio::spawn(
        tokio::process::Command::new(python)
            .arg(root().join("tests/python/timesync_check.py"))
            .args(["--connect", &format!("udpin:127.0.0.1:{port}")])
            .kill_on_drop(true)
            .output(),
    );
    let args = vec![
        "sim".to_string(),
        "--params".into(),
        default_params().display().to_string(),
        "--gcs".into(),
        format!("udpout:127.0.0.1:{port}"),
        "--sitl".into(),
        sitl_bin().display().to_string(),
    ];
    let _sim = spawn_ready(&rovbridge_bin(), &args).await;
    let out = tokio::time::timeout(Duration::from_secs(60), script)
        .await
        .expect("script finishes")
        .unwrap()
        .expect("python runs");
    assert!(
        out.status.success(),
        "timesync_check.py failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
