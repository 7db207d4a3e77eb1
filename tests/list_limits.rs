//! Process level over real UDP on 127.0.0.1 (issue 13, "per-peer rate limits on list and
//! download answers"): strangers spam PARAM_REQUEST_LIST from 16 source ports under 63 system
//! ids, 400 a second, while the real station (the configured `udpout` peer of `rovbridge sim`)
//! downloads the parameter list twice. The station must get its full list each time, exactly
//! once (every index, no more PARAM_VALUE than the list has): its list requests take a share of
//! their own, and the answers to the strangers' lists go to the strangers only.
//!
//! Before, one budget of 4 list requests a second served all stations together, so strangers
//! with many system ids used it up and the station's request went unanswered; and every answer
//! went to every peer, so the strangers' lists reached the station as duplicates.

use rovbridge_testkit as common;

use common::flood::flood_from;
use common::*;
use mavlink::dialects::common::*;
use rovbridge::link::Encoder;
use std::collections::BTreeSet;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// PARAM_REQUEST_LIST from each of 63 stranger system ids.
fn stranger_lists() -> Vec<Vec<u8>> {
    (100u8..163)
        .map(|sysid| {
            Encoder::new(sysid, 190).encode(&MavMessage::PARAM_REQUEST_LIST(
                PARAM_REQUEST_LIST_DATA {
                    target_system: 1,
                    target_component: 1,
                },
            ))
        })
        .collect()
}

/// Asks for the parameter list and collects it: the indices received and how many
/// PARAM_VALUE came, until every index came and then nothing more for 1.5 s.
async fn download(gcs: &mut Gcs) -> (BTreeSet<u16>, u16, usize) {
    gcs.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    }));
    let (mut seen, mut count, mut values) = (BTreeSet::new(), 0u16, 0usize);
    gcs.wait_for(Duration::from_secs(10), "the full parameter list", |m| {
        if let MavMessage::PARAM_VALUE(p) = m {
            values += 1;
            count = p.param_count;
            seen.insert(p.param_index);
        }
        (count > 0 && seen.len() == usize::from(count)).then_some(())
    })
    .await;
    // Whatever else comes within 1.5 s would be someone else's list.
    let until = tokio::time::Instant::now() + Duration::from_millis(1500);
    loop {
        let left = until.saturating_duration_since(tokio::time::Instant::now());
        let Some(m) = gcs.recv(left).await else { break };
        if let MavMessage::PARAM_VALUE(_) = m.message {
            values += 1;
        }
    }
    (seen, count, values)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn strangers_spamming_list_requests_leave_the_station_its_full_list() {
    let mut gcs = Gcs::bind().await;
    let sim = start_sim(&gcs, &[]).await;
    let bridge: SocketAddr = ready_field(&sim.ready, "gcs").parse().unwrap();
    gcs.wait_heartbeat().await;
    let stop = Arc::new(AtomicBool::new(false));
    let spam = flood_from(bridge, stranger_lists(), 400, 16, 30, stop.clone());
    // Let the spam take whatever budget it can first.
    tokio::time::sleep(Duration::from_millis(500)).await;
    for round in 1..=2 {
        let (seen, count, values) = download(&mut gcs).await;
        assert!(count > 10, "round {round}: param_count {count}");
        assert_eq!(seen.len(), usize::from(count), "round {round}: every index");
        assert_eq!(
            values,
            usize::from(count),
            "round {round}: {values} PARAM_VALUE for a list of {count}: answers to the \
             strangers' lists reached the station"
        );
    }
    stop.store(true, Ordering::Relaxed);
    let report = spam.join().unwrap();
    assert!(report.sent > 1000, "the spam ran: {} requests", report.sent);
    drop(sim);
}
