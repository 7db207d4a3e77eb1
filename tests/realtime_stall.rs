//! A scheduler stall of the bridge, in real time over real UDP (issue 12): `rovbridge run` is
//! stopped with SIGSTOP for 2 s in flight and continued. Counted at the vehicle, from rov-sitl's
//! own log: no armed command older than the bound the bridge announces (d2) is applied, and the
//! command in force is zeroed once its state is that old. The bridge says it stalled.

use rovbridge_testkit as common;

use common::*;
use mavlink::dialects::common::*;
use std::time::Duration;

fn signal(pid: u32, sig: &str) {
    let ok = std::process::Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .expect("kill(1)")
        .success();
    assert!(ok, "kill {sig} {pid}");
}

#[tokio::test]
async fn a_two_second_bridge_stall_flies_no_command_older_than_the_announced_bound() {
    let params = scratch_params("stall");
    let log = params.with_file_name("sitl-log.jsonl");
    let plant_port = released_port();
    let mut gcs = Gcs::bind().await;
    let bridge = start_bridge(&params, &gcs, plant_port).await;
    let log_arg = log.display().to_string();
    let sitl = sitl_args(&params, plant_port, &["--log", &log_arg]);
    let vehicle = spawn_ready(&sitl_bin(), &sitl).await;
    gcs.wait_heartbeat().await;
    gcs.arm_guided().await;
    gcs.target_until_accepted([6.0, 0.0, 0.5], 0.0).await;
    gcs.wait_for(Duration::from_secs(30), "under way", |m| match m {
        MavMessage::LOCAL_POSITION_NED(p) if p.x > 0.5 => Some(()),
        _ => None,
    })
    .await;

    let pid = bridge.child.id().expect("bridge pid");
    signal(pid, "-STOP");
    tokio::time::sleep(Duration::from_secs(2)).await;
    // What the bridge sent before it stopped is read and dropped: from here on, after the stall.
    gcs.drain(Duration::from_millis(10)).await;
    signal(pid, "-CONT");
    tokio::time::sleep(Duration::from_millis(1500)).await;
    vehicle.stop().await;

    // The bound the bridge announces with every command: d2.
    let d2 = rovbridge::params::Params::load(&params).unwrap().delay.d2;
    let bound_us = (d2 * 1e6).round() as u64;
    let text = std::fs::read_to_string(&log).unwrap();
    let events: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let field = |e: &serde_json::Value, k: &str| e[k].as_u64().unwrap();
    let old: Vec<u64> = events
        .iter()
        .filter(|e| e["event"] == "apply" && e["armed"] == true)
        .map(|e| field(e, "applied_us") - field(e, "origin_us"))
        .filter(|&age| age > bound_us)
        .collect();
    let count = |kind: &str| events.iter().filter(|e| e["event"] == kind).count();
    println!(
        "after a 2 s stall: {} applied, {} too old, {} expired, {} timeouts",
        count("apply"),
        count("too_old"),
        count("expired"),
        count("timeout")
    );
    assert!(
        old.is_empty(),
        "{} armed commands older than {bound_us} µs applied after the stall: {old:?}",
        old.len()
    );
    assert!(
        events.iter().any(|e| e["event"] == "expired"),
        "the vehicle never zeroed the command in force for its age during the stall"
    );
    // What the bridge said meanwhile, read from the ground station's socket.
    let said = gcs
        .wait_text("bridge stalled", Duration::from_secs(5))
        .await;
    println!("{said}");
    drop(bridge);
    let _ = std::fs::remove_dir_all(params.parent().unwrap());
}
