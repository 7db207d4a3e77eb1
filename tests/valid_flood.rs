//! Process level over real UDP on 127.0.0.1 (issue 13, case 2): 50,000 valid MAVLink messages a
//! second from 16 source ports (heartbeats, parameter reads, command no-ops, targets, timesync;
//! `rovbridge_testkit::flood::valid_repertoire`) on the ground-station link of `rovbridge sim`
//! in real time, while the real station flies a target. The control loop must keep flying (the
//! target is reached during the flood) and the telemetry must keep its rates: the vehicle's
//! 1 Hz heartbeat and its 10 Hz LOCAL_POSITION_NED reach the station all along. Before the
//! control side had its own thread, the flood shared the loop with the plant link and the
//! heartbeat stopped for seconds.
//!
//! The station also asks, once a second, for a parameter (PARAM_REQUEST_READ) and a mode
//! (DO_SET_MODE, GUIDED again): it must get at least half of its answers during the flood, and
//! none of the answers to the flood's own requests (its PARAM_VALUE FS_GCS_TIMEOUT, its
//! PROTOCOL_VERSION and their COMMAND_ACK, its TIMESYNC reply): an answer goes to the station
//! that asked only, as ArduPilot answers on the channel a request came in on. Before, every
//! answer went to every peer, and the flood's answers crowded out the station's.
//!
//! Behaviour with wide margins (a shared machine): heartbeat gaps under 3 s, at least half the
//! position reports and of the answers. How long a control step takes under this flood is
//! measured by `benches/flood.rs`.

use rovbridge_testkit as common;

use common::flood::{flood_from, valid_repertoire, VALID_PORTS, VALID_RATE};
use common::*;
use mavlink::dialects::common::*;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How long the flood lasts (s).
const SECS: u64 = 15;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_valid_flood_from_16_ports_neither_stops_control_nor_starves_telemetry() {
    let mut gcs = Gcs::bind().await;
    let sim = start_sim(&gcs, &[]).await;
    let bridge: SocketAddr = ready_field(&sim.ready, "gcs").parse().unwrap();
    gcs.wait_heartbeat().await;
    gcs.arm_guided().await;
    let goal = [1.0f32, 0.5, 0.3];
    gcs.target_until_accepted(goal, 0.0).await;

    let stop = Arc::new(AtomicBool::new(false));
    // The flood's targets are the one being flown: a flood that replaced it would not show.
    let flooder = flood_from(
        bridge,
        valid_repertoire(goal, 0.0),
        VALID_RATE,
        VALID_PORTS,
        SECS,
        stop.clone(),
    );
    let start = Instant::now();
    let (mut beats, mut positions) = (vec![], 0u32);
    let mut reached = None;
    let mut armed_at_end = false;
    let mut next_beat = start;
    let (mut asked, mut params_answered, mut modes_answered, mut flood_answers) = (0, 0, 0, 0);
    while start.elapsed() < Duration::from_secs(SECS) {
        // The station's own 1 Hz heartbeat (its GCS failsafe must stay quiet).
        if Instant::now() >= next_beat {
            gcs.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                mavtype: MavType::MAV_TYPE_GCS,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                ..Default::default()
            }));
            next_beat += Duration::from_secs(1);
            // The station's own requests (none of them is in the flood's repertoire).
            gcs.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: -1,
                target_system: 1,
                target_component: 1,
                param_id: "FS_GCS_ENABLE".into(),
            }));
            gcs.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_DO_SET_MODE,
                param1: 1.0,
                param2: 4.0, // GUIDED, as flown
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }));
            asked += 1;
        }
        let Some(m) = gcs.recv(Duration::from_millis(100)).await else {
            continue;
        };
        if m.header.system_id != 1 {
            continue;
        }
        match &m.message {
            MavMessage::HEARTBEAT(h) => {
                beats.push(start.elapsed().as_secs_f64());
                armed_at_end = h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
            }
            MavMessage::PARAM_VALUE(p) => match p.param_id.to_str() {
                Ok("FS_GCS_ENABLE") => params_answered += 1,
                _ => flood_answers += 1,
            },
            MavMessage::COMMAND_ACK(a) => match a.command {
                MavCmd::MAV_CMD_DO_SET_MODE => modes_answered += 1,
                _ => flood_answers += 1,
            },
            // Deprecated in the dialect, still what MAV_CMD_REQUEST_MESSAGE 300 brings.
            #[allow(deprecated)]
            MavMessage::PROTOCOL_VERSION(_) => flood_answers += 1,
            // The answer to the flood's TIMESYNC request (ts1 = 1; the bridge's own requests
            // carry tc1 = 0).
            MavMessage::TIMESYNC(t) if t.tc1 != 0 && t.ts1 == 1 => flood_answers += 1,
            MavMessage::LOCAL_POSITION_NED(p) => {
                positions += 1;
                let d =
                    ((p.x - goal[0]).powi(2) + (p.y - goal[1]).powi(2) + (p.z - goal[2]).powi(2))
                        .sqrt();
                if d < 0.1 && reached.is_none() {
                    reached = Some(start.elapsed());
                }
            }
            _ => {}
        }
    }
    stop.store(true, Ordering::Relaxed);
    let report = tokio::task::spawn_blocking(move || flooder.join().unwrap())
        .await
        .unwrap();
    let mut edges = vec![0.0];
    edges.extend(&beats);
    edges.push(SECS as f64);
    let longest_gap = edges.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    println!(
        "valid flood: {} datagrams ({:.0}/s); {} heartbeats, longest gap {longest_gap:.2} s; \
         {positions} LOCAL_POSITION_NED; target reached at {reached:?}; {asked} requests of \
         each kind, {params_answered} PARAM_VALUE and {modes_answered} COMMAND_ACK answers; \
         {flood_answers} answers to the flood heard",
        report.sent,
        report.rate(),
        beats.len()
    );
    assert!(
        report.rate() > 0.5 * VALID_RATE as f64,
        "the flood ran ({:.0}/s)",
        report.rate()
    );
    assert!(
        longest_gap < 3.0,
        "vehicle heartbeat stopped for {longest_gap:.2} s under the flood"
    );
    assert!(
        positions as u64 >= 5 * SECS,
        "{positions} position reports in {SECS} s (10 Hz configured)"
    );
    assert!(reached.is_some(), "target not reached during the flood");
    assert!(
        params_answered * 2 >= asked && modes_answered * 2 >= asked,
        "the station's answers during the flood: {params_answered} PARAM_VALUE and \
         {modes_answered} COMMAND_ACK for {asked} requests each"
    );
    assert_eq!(
        flood_answers, 0,
        "answers to the flood's requests reached the station"
    );
    assert!(
        armed_at_end,
        "still armed (no failsafe) at the end of the flood"
    );
    // And the station is obeyed once the flood's backlog (queued requests, their answers) is
    // gone: under the flood, answers to it crowd out answers to the station (ANSWER_QUEUE).
    tokio::time::sleep(Duration::from_secs(2)).await;
    let r = gcs
        .command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED, "disarm after the flood");
    drop(sim);
}
