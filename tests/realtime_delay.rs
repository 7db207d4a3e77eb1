//! Real time, over real UDP: the bridge's DELAY_MS matches the round trip rov-sitl injects
//! (2 x 25 ms) within 5 ms, and pymavlink's TIMESYNC requests get correct replies with
//! GCS_RTT_MS streamed.

use rovbridge_testkit as common;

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
    let script = vec![root()
        .join("tests/python/timesync_check.py")
        .display()
        .to_string()];
    let out = run_script_against_sim(&script, &[], Duration::from_secs(60)).await;
    assert!(
        out.status.success(),
        "timesync_check.py failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
