//! Flood on the ground-station link, loopback only, bounded in count and time: 10,000 mixed
//! valid and invalid messages per second (one per datagram) while the vehicle flies.
//!
//! - `flood_during_a_flight_keeps_target_and_heartbeat`: `rovbridge sim --lockstep` as a
//!   process; the vehicle must reach its target during the flood and the 1 Hz heartbeat must
//!   not stall. Duration `ROVBRIDGE_FLOOD_SECS` (default 30 s, the figure).
//! - `control_step_p99_under_flood_stays_within_twice_quiet`: the bridge in-process with a
//!   scripted plant on loopback; the control step's latency (state sample sent -> its thrust
//!   command back, through both links, the runner and the vehicle) is measured quiet and under
//!   the flood, and the p99s are printed and compared.
//!
//! The two tests take turns (a lock), so that one's flood does not load the other's figures.

mod common;

use common::*;
use mavlink::dialects::common::*;
use rovbridge::control::{Stamp, StateSample};
use rovbridge::link::{Encoder, Link};
use rovbridge::vehicle::{GateQuery, TargetGate, Vehicle};
use std::net::{SocketAddr, UdpSocket as StdUdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Messages per second on the ground-station link.
const RATE: u64 = 10_000;

static TURNS: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

fn flood_secs() -> u64 {
    std::env::var("ROVBRIDGE_FLOOD_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(30)
}

/// The flood's repertoire: valid messages the vehicle answers or ignores, and invalid ones
/// (garbage, bad CRCs, truncated frames, unknown ids, bad signatures, MAVLink 1).
fn repertoire() -> Vec<Vec<u8>> {
    let mut enc = Encoder::new(200, 191);
    let mut valid = vec![
        enc.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            ..Default::default()
        })),
        enc.encode(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 1,
            param_id: "FS_GCS_TIMEOUT".into(),
        })),
        enc.encode(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 0.0,
            target_system: 9,
            target_component: 1,
            ..Default::default()
        })),
        enc.encode(&MavMessage::MISSION_REQUEST_LIST(
            MISSION_REQUEST_LIST_DATA {
                target_system: 9,
                target_component: 1,
                ..Default::default()
            },
        )),
        enc.encode(&MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default())),
        enc.encode(&MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: 1,
            ..Default::default()
        })),
    ];
    let hb = valid[0].clone();
    let mut invalid = Vec::new();
    let mut rng = 0x9E37_79B9u32;
    let mut noise = move || {
        rng ^= rng << 13;
        rng ^= rng >> 17;
        rng ^= rng << 5;
        rng
    };
    for i in 0..6 {
        let mut junk: Vec<u8> = (0..(8 + noise() % 200) as usize)
            .map(|_| noise() as u8)
            .collect();
        if i % 2 == 0 {
            junk[0] = 0xFD;
        }
        invalid.push(junk);
    }
    let mut bad_crc = hb.clone();
    let n = bad_crc.len();
    bad_crc[n - 1] ^= 0x5A;
    invalid.push(bad_crc);
    invalid.push(hb[..hb.len() / 2].to_vec());
    invalid.push(vec![
        0xFD, 4, 0, 0, 0, 200, 191, 0xFF, 0xFF, 0xFF, 1, 2, 3, 4, 0, 0,
    ]);
    let mut fake_signed = hb.clone();
    fake_signed[2] |= 1;
    fake_signed.extend_from_slice(&[0u8; 13]);
    invalid.push(fake_signed);
    invalid.push(vec![
        0xFE, 9, 0, 200, 191, 0, 0, 0, 0, 0, 6, 8, 0, 0, 3, 0xAA, 0xBB,
    ]);
    valid.truncate(6);
    let mut out = Vec::new();
    for i in 0..12 {
        out.push(valid[i % valid.len()].clone());
        out.push(invalid[i % invalid.len()].clone());
    }
    out
}

/// Sends `RATE` messages a second to `to` for `secs`, from its own thread. Returns the count.
fn flood(to: SocketAddr, secs: u64, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let sock = StdUdpSocket::bind("127.0.0.1:0").unwrap();
        let msgs = repertoire();
        let total = RATE * secs;
        let start = Instant::now();
        let mut sent = 0u64;
        while sent < total && !stop.load(Ordering::Relaxed) {
            // Catch up to where the schedule says we should be, in bursts of at most 20.
            let due = (start.elapsed().as_secs_f64() * RATE as f64) as u64;
            let burst = due.saturating_sub(sent).min(20).min(total - sent);
            for _ in 0..burst {
                let _ = sock.send_to(&msgs[(sent % msgs.len() as u64) as usize], to);
                sent += 1;
            }
            if burst == 0 {
                std::thread::sleep(Duration::from_micros(500));
            }
        }
        sent
    })
}

#[tokio::test]
async fn flood_during_a_flight_keeps_target_and_heartbeat() {
    let _turn = TURNS.lock().await;
    let secs = flood_secs();
    let mut gcs = Gcs::bind().await;
    let sim = start_sim(&gcs, &["--lockstep"]).await;
    let bridge: SocketAddr = ready_field(&sim.ready, "gcs").parse().unwrap();
    gcs.wait_heartbeat().await;
    gcs.arm_guided().await;
    let goal = [2.0f32, 1.0, 0.5];
    target_until_accepted(&mut gcs, goal, 0.5).await;

    let stop = Arc::new(AtomicBool::new(false));
    let flooder = flood(bridge, secs, stop.clone());
    let start = Instant::now();
    let mut beats = Vec::new();
    let mut reached = None;
    let mut echo_ok = 0u32;
    while !flooder.is_finished() {
        assert!(
            start.elapsed() < Duration::from_secs(secs + 30),
            "flood did not end"
        );
        let Some(m) = gcs.recv(Duration::from_millis(200)).await else {
            continue;
        };
        if m.header.system_id != 1 {
            continue;
        }
        match &m.message {
            MavMessage::HEARTBEAT(_) => beats.push(start.elapsed()),
            MavMessage::LOCAL_POSITION_NED(p) => {
                let d =
                    ((p.x - goal[0]).powi(2) + (p.y - goal[1]).powi(2) + (p.z - goal[2]).powi(2))
                        .sqrt();
                if d < 0.05 && reached.is_none() {
                    reached = Some(start.elapsed());
                }
            }
            MavMessage::POSITION_TARGET_LOCAL_NED(t) => {
                assert_eq!((t.x, t.y, t.z, t.yaw), (2.0, 1.0, 0.5, 0.5), "target kept");
                echo_ok += 1;
            }
            _ => {}
        }
    }
    let flood_time = start.elapsed();
    let sent = flooder.join().unwrap();
    assert_eq!(sent, RATE * secs, "the whole flood was sent");
    let rate = sent as f64 / flood_time.as_secs_f64();
    let gaps: Vec<f64> = beats
        .windows(2)
        .map(|w| (w[1] - w[0]).as_secs_f64())
        .collect();
    let max_gap = gaps.iter().cloned().fold(0.0, f64::max);
    println!(
        "flood: {sent} messages in {flood_time:.1?} ({rate:.0}/s); {} heartbeats, max gap \
         {max_gap:.3} s; target reached after {reached:?}; {echo_ok} target echoes",
        beats.len()
    );
    assert!(
        rate > 0.9 * RATE as f64,
        "flood rate {rate:.0}/s too low to count"
    );
    assert!(reached.is_some(), "target not reached during the flood");
    assert!(
        beats.len() as f64 >= flood_time.as_secs_f64() - 1.5,
        "{} heartbeats in {flood_time:?}",
        beats.len()
    );
    assert!(max_gap < 1.5, "heartbeat stalled for {max_gap:.3} s");
    assert!(echo_ok > 0, "no target echo during the flood");
    // Still alive afterwards, and still flying the same target.
    gcs.wait_heartbeat().await;
    let echo = gcs.echoed_target().await;
    assert_eq!((echo.x, echo.y, echo.z), (2.0, 1.0, 0.5));
    drop(sim);
}

/// Sends a target until it is accepted (the gate refuses while the delay is not yet
/// measured); panics on any other refusal or after 20 s.
async fn target_until_accepted(gcs: &mut Gcs, xyz: [f32; 3], yaw: f32) {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        assert!(Instant::now() < deadline, "target never accepted");
        gcs.target(MavFrame::MAV_FRAME_LOCAL_NED, 0x09F8, xyz, yaw);
        let text = gcs
            .wait_for(Duration::from_secs(5), "target verdict", |m| match m {
                MavMessage::STATUSTEXT(s) => {
                    let t = String::from_utf8_lossy(&s.text[..]).to_string();
                    (t.contains("Target accepted") || t.contains("Target refused")).then_some(t)
                }
                _ => None,
            })
            .await;
        if text.contains("accepted") {
            return;
        }
        assert!(text.contains("not measured yet"), "{text}");
        tokio::time::sleep(Duration::from_millis(300)).await;
    }
}

/// Accepts every finite target (the certificate is not what is measured here).
struct AcceptGate;

impl TargetGate for AcceptGate {
    fn decide(&self, _q: &GateQuery) -> Result<String, String> {
        Ok("accepted".into())
    }
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Sends `n` state samples at 100 Hz from the scripted plant and measures, for each, the time
/// until its thrust command (HIL_ACTUATOR_CONTROLS with the sample's stamp) comes back.
async fn measure(plant: &mut Link, enc: &mut Encoder, stamp: &mut u64, n: usize) -> Vec<Duration> {
    let mut out = Vec::with_capacity(n);
    let mut tick = tokio::time::interval(Duration::from_millis(10));
    for _ in 0..n {
        tick.tick().await;
        *stamp += 10_000;
        let sample = StateSample {
            stamp: Stamp(*stamp),
            eta: [0.0; 6].into(),
            nu: [0.0; 6].into(),
        };
        let frame = enc.encode(&rovbridge::contract::state_message(&sample));
        let sent = Instant::now();
        plant.tx.send_frame(&frame);
        let want = *stamp;
        let got = tokio::time::timeout(Duration::from_secs(1), async {
            loop {
                let m = plant.rx.recv().await.expect("plant link");
                if let MavMessage::HIL_ACTUATOR_CONTROLS(c) = &m.message {
                    if c.time_usec == want {
                        return;
                    }
                }
            }
        })
        .await;
        assert!(got.is_ok(), "no command for sample {want}");
        out.push(sent.elapsed());
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn control_step_p99_under_flood_stays_within_twice_quiet() {
    let _turn = TURNS.lock().await;
    let params = rovbridge::params::Params::load(default_params()).unwrap();
    let vehicle = Vehicle::new(params, Box::new(AcceptGate)).unwrap();

    let mut gcs = Gcs::bind().await;
    let bridge_gcs_sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let bridge_gcs_addr = bridge_gcs_sock.local_addr().unwrap();
    let bridge_gcs = Link::from_udp_socket(
        bridge_gcs_sock,
        Some(format!("127.0.0.1:{}", gcs.port).parse().unwrap()),
    );
    let plant_sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let plant_addr = plant_sock.local_addr().unwrap();
    let bridge_plant_sock = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let bridge_plant_addr = bridge_plant_sock.local_addr().unwrap();
    let bridge_plant = Link::from_udp_socket(bridge_plant_sock, Some(plant_addr));
    let mut plant = Link::from_udp_socket(plant_sock, Some(bridge_plant_addr));
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let runner = tokio::spawn(rovbridge::runner::run(
        vehicle,
        bridge_gcs,
        bridge_plant,
        async move {
            let _ = stop_rx.await;
        },
    ));

    // Fresh state (samples from the plant), then GUIDED, armed, and a target, so that every
    // step runs the control law.
    let mut enc = Encoder::new(1, 1);
    let mut stamp = 1_000_000u64;
    let warm = measure(&mut plant, &mut enc, &mut stamp, 20).await;
    assert_eq!(warm.len(), 20);
    let samples = {
        let plant_task = async {
            let mut all = Vec::new();
            for _ in 0..10 {
                all.extend(measure(&mut plant, &mut enc, &mut stamp, 10).await);
            }
            all
        };
        let gcs_task = async {
            gcs.arm_guided().await;
            gcs.target(MavFrame::MAV_FRAME_LOCAL_NED, 0x09F8, [1.0, 0.5, 0.2], 0.0);
            gcs.wait_text("Target accepted", Duration::from_secs(5))
                .await;
        };
        let (all, ()) = tokio::join!(plant_task, gcs_task);
        all
    };
    assert_eq!(samples.len(), 100);
    // Keep draining the ground-station socket so its buffer never matters.
    let drain = tokio::spawn(async move {
        loop {
            let _ = gcs.link.rx.recv().await;
        }
    });

    // Quiet and flooded blocks alternate, so that load from elsewhere on the machine falls on
    // both figures alike.
    const BLOCKS: usize = 5;
    const N: usize = 120;
    let (mut quiet, mut flooded) = (Vec::new(), Vec::new());
    let mut sent = 0;
    for _ in 0..BLOCKS {
        quiet.extend(measure(&mut plant, &mut enc, &mut stamp, N).await);
        let stop = Arc::new(AtomicBool::new(false));
        let flooder = flood(bridge_gcs_addr, 30, stop.clone());
        tokio::time::sleep(Duration::from_millis(100)).await;
        flooded.extend(measure(&mut plant, &mut enc, &mut stamp, N).await);
        stop.store(true, Ordering::Relaxed);
        sent += tokio::task::spawn_blocking(move || flooder.join().unwrap())
            .await
            .unwrap();
    }
    drain.abort();
    let _ = stop_tx.send(());
    runner.await.unwrap().unwrap();

    quiet.sort();
    flooded.sort();
    let (q50, q99) = (percentile(&quiet, 0.5), percentile(&quiet, 0.99));
    let (f50, f99) = (percentile(&flooded, 0.5), percentile(&flooded, 0.99));
    println!(
        "control step latency (sample -> command, loopback): quiet p50 {q50:?} p99 {q99:?}; \
         flood ({sent} messages at {RATE}/s) p50 {f50:?} p99 {f99:?}"
    );
    assert!(sent > RATE * 4, "the flood ran ({sent} messages)");
    // Twice the quiet p99, with a floor of 1 ms for a quiet p99 that is only scheduler noise.
    let bound = (q99 * 2).max(Duration::from_millis(1));
    assert!(
        f99 <= bound,
        "p99 under flood {f99:?} > {bound:?} (quiet {q99:?})"
    );
}
