//! Process level over real UDP on 127.0.0.1 (issue 13, case 2): 64 KiB datagrams of 0xFE at
//! 30 a second (about 2 MB/s) on the ground-station link, before any authentication, while a
//! station arms, flies a target and disarms. The bridge must go on answering every command and
//! sending its heartbeat: a datagram costs it one bounded pass, an oversized one none at all.

use rovbridge_testkit as common;

use common::*;
use mavlink::dialects::common::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

#[tokio::test]
async fn commands_and_heartbeats_go_on_under_a_flood_of_64_kib_garbage_datagrams() {
    let mut gcs = Gcs::bind().await;
    let sim = start_sim(&gcs, &[]).await;
    let bridge = ready_field(&sim.ready, "gcs");
    gcs.wait_heartbeat().await;

    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let flood = {
        let (stop, sent) = (stop.clone(), sent.clone());
        std::thread::spawn(move || {
            let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            let garbage = vec![0xFEu8; 65_507]; // the largest UDP payload over IPv4
            while !stop.load(Ordering::Relaxed) {
                if sock.send_to(&garbage, &bridge).is_ok() {
                    sent.fetch_add(1, Ordering::Relaxed);
                }
                std::thread::sleep(Duration::from_millis(33));
            }
        })
    };
    while sent.load(Ordering::Relaxed) < 30 {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let before = sent.load(Ordering::Relaxed);
    gcs.arm_guided().await;
    gcs.target_until_accepted([0.5, 0.0, 0.3], 0.0).await;
    for _ in 0..5 {
        gcs.wait_heartbeat().await;
    }
    let r = gcs
        .command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "disarm under flood");
    let during = sent.load(Ordering::Relaxed) - before;
    stop.store(true, Ordering::Relaxed);
    flood.join().unwrap();
    assert!(
        during >= 30,
        "the flood went on meanwhile ({during} datagrams)"
    );
    drop(sim);
}
