//! Several ground-station endpoints of one `rovbridge sim` (issue 14, item 4), over real
//! sockets on 127.0.0.1, a real pseudo-terminal pair and real pymavlink: stations on udpout,
//! tcpin and serial command in turn, messages for other systems are routed between the links
//! as ArduPilot routes them, the GCS failsafe watches a station on the second link, TCP
//! clients come and go, and pymavlink connects to `tcp:127.0.0.1:5760` as to ArduPilot SITL.

use rovbridge_testkit as common;

use common::*;
use mavlink::dialects::common::*;
use rovbridge::link::{Encoder, FrameDecoder, Link, LinkAddr};
use std::time::Duration;
use tokio::io::AsyncReadExt;
use tokio_serial::SerialPort;

/// A TCP port on 127.0.0.1 for the bridge to listen on: picked here and released.
fn tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A station, system `sysid`, as a TCP client of the bridge's `tcpin` at `port`.
async fn tcp_station(port: u16, sysid: u8) -> Gcs {
    let addr: LinkAddr = format!("tcpout:127.0.0.1:{port}").parse().unwrap();
    let link = Link::open(&addr).await.unwrap();
    // Connected before the first send (a frame sent while connecting is dropped).
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while link.tx.tcp_clients() != Some(1) {
        assert!(tokio::time::Instant::now() < deadline, "never connected");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let mut gcs = Gcs::over(link);
    gcs.enc = Encoder::new(sysid, 190);
    gcs
}

fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    })
}

/// The next message from system `sysid` that `pick` takes, within `within` (`None` after).
async fn from_system<T>(
    gcs: &mut Gcs,
    sysid: u32,
    within: Duration,
    mut pick: impl FnMut(&MavMessage) -> Option<T>,
) -> Option<T> {
    let deadline = tokio::time::Instant::now() + within;
    loop {
        let left = deadline.saturating_duration_since(tokio::time::Instant::now());
        let m = gcs.recv(left).await?;
        if m.header.system_id == sysid {
            if let Some(t) = pick(&m.message) {
                return Some(t);
            }
        }
    }
}

/// Each station sends a heartbeat (the GCS failsafe watches them).
fn beat(stations: &mut [&mut Gcs]) {
    for s in stations {
        s.send(&gcs_heartbeat());
    }
}

/// Reads and discards what arrives for `d`.
async fn skim(gcs: &mut Gcs, d: Duration) {
    let end = tokio::time::Instant::now() + d;
    while let Some(left) = end.checked_duration_since(tokio::time::Instant::now()) {
        if gcs.recv(left).await.is_none() {
            break;
        }
    }
}

/// Whether the vehicle's next heartbeat says it is armed.
async fn armed(gcs: &mut Gcs) -> bool {
    gcs.wait_heartbeat()
        .await
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
}

fn sim(gcs: &[String], extra: &[&str]) -> Vec<String> {
    let mut args = vec![
        "sim".to_string(),
        "--params".into(),
        default_params().display().to_string(),
        "--sitl".into(),
        sitl_bin().display().to_string(),
    ];
    for g in gcs {
        args.extend(["--gcs".to_string(), g.clone()]);
    }
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// Three stations, on udpout (A, system 255), tcpin (B, 200) and serial (C, 201): each
/// commands the vehicle in turn; a target A addresses to B reaches B and not the vehicle's
/// logic; a broadcast from C reaches A, B and the vehicle; heartbeats cross between links.
#[tokio::test]
async fn stations_on_udpout_tcpin_and_serial_command_in_turn_and_are_routed_between() {
    let mut a = Gcs::bind_as(255).await;
    let tcp = tcp_port();
    let (master, slave) = tokio_serial::SerialStream::pair().expect("pseudo-terminal pair");
    let slave_path = slave.name().expect("pty slave has a name");
    let links = [
        a.addr(),
        format!("tcpin:127.0.0.1:{tcp}"),
        format!("serial:{slave_path}:115200"),
    ];
    let sim = spawn_ready(&rovbridge_bin(), &sim(&links, &["--lockstep"])).await;
    assert!(
        sim.ready.contains(&format!("127.0.0.1:{tcp}")),
        "{}",
        sim.ready
    );
    let mut b = tcp_station(tcp, 200).await;
    let mut c = Gcs::over(Link::from_serial_stream(master, "pty-master".into()));
    c.enc = Encoder::new(201, 190);
    for s in [&mut a, &mut b, &mut c] {
        s.send(&gcs_heartbeat());
        s.wait_heartbeat().await;
    }
    // Heartbeats cross between the links (ArduPilot's handle_heartbeat): each station learns
    // of the others.
    for s in [&mut a, &mut b, &mut c] {
        s.send(&gcs_heartbeat());
    }
    let hb = |m: &MavMessage| matches!(m, MavMessage::HEARTBEAT(_)).then_some(());
    let w = Duration::from_secs(5);
    assert!(
        from_system(&mut b, 255, w, hb).await.is_some(),
        "A's heartbeat on B"
    );
    // B's and C's heartbeats reach A in either order: look for both at once.
    let mut on_a = std::collections::BTreeSet::new();
    let deadline = tokio::time::Instant::now() + w;
    while on_a.len() < 2 {
        let left = deadline.saturating_duration_since(tokio::time::Instant::now());
        let Some(m) = a.recv(left).await else { break };
        if hb(&m.message).is_some() && [200, 201].contains(&m.header.system_id) {
            on_a.insert(m.header.system_id);
        }
    }
    assert_eq!(on_a, [200, 201].into(), "B's and C's heartbeats on A");

    // Commanding in turn: A arms in GUIDED, B and then C send targets.
    a.arm_guided().await;
    a.target_until_accepted([1.0, 0.0, 0.5], 0.0).await;
    b.target_until_accepted([-1.0, 0.5, 0.4], 0.2).await;
    c.target_until_accepted([0.5, -0.5, 0.6], -0.2).await;
    assert_eq!(
        c.command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        )
        .await,
        MavResult::MAV_RESULT_ACCEPTED,
        "C's command answered on C's link"
    );

    beat(&mut [&mut a, &mut b, &mut c]);
    // A target from A addressed to B (system 200): B gets it, as A sent it; the vehicle's
    // logic never sees it (it would say "target for system 200 ignored").
    let mut for_b =
        harness::local_target(MavFrame::MAV_FRAME_LOCAL_NED, 0x09F8, [3.0, 3.0, 1.0], 0.0);
    if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) = &mut for_b {
        t.target_system = 200;
        t.target_component = 190;
    }
    a.send(&for_b);
    let got = from_system(&mut b, 255, w, |m| match m {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) => Some((t.target_system, t.x)),
        _ => None,
    })
    .await;
    assert_eq!(got, Some((200, 3.0)), "A's message for B reached B");
    let ignored = from_system(&mut a, 1, Duration::from_secs(3), |m| match m {
        MavMessage::STATUSTEXT(s) => String::from_utf8_lossy(&s.text[..])
            .contains("system 200")
            .then_some(()),
        _ => None,
    })
    .await;
    assert!(
        ignored.is_none(),
        "the vehicle saw a message for system 200"
    );
    assert!(
        from_system(&mut c, 255, Duration::from_secs(2), |m| {
            matches!(m, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)).then_some(())
        })
        .await
        .is_none(),
        "a message for B went to C's link"
    );

    beat(&mut [&mut a, &mut b, &mut c]);
    // A broadcast read from C reaches A, B and the vehicle (which answers it).
    c.send(&MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 0,
        target_component: 0,
        param_id: "FS_GCS_TIMEOUT".into(),
    }));
    let read = |m: &MavMessage| matches!(m, MavMessage::PARAM_REQUEST_READ(_)).then_some(());
    assert!(
        from_system(&mut a, 201, w, read).await.is_some(),
        "broadcast on A"
    );
    assert!(
        from_system(&mut b, 201, w, read).await.is_some(),
        "broadcast on B"
    );
    let value = from_system(&mut c, 1, w, |m| match m {
        MavMessage::PARAM_VALUE(p) if p.param_id.to_str() == Ok("FS_GCS_TIMEOUT") => {
            Some(p.param_value)
        }
        _ => None,
    })
    .await;
    assert_eq!(value, Some(5.0), "the vehicle answered the broadcast");
    drop(slave);
}

/// The GCS failsafe watches the station on the second link: while the TCP station beats the
/// vehicle stays armed past FS_GCS_TIMEOUT (5 s), with a silent listener on the first link;
/// once it leaves, the vehicle disarms (FS_GCS_ENABLE's disarm).
#[tokio::test]
async fn the_gcs_failsafe_watches_the_station_on_the_second_link() {
    let mut listener = Gcs::bind_as(250).await;
    let tcp = tcp_port();
    let links = [listener.addr(), format!("tcpin:127.0.0.1:{tcp}")];
    let _sim = spawn_ready(&rovbridge_bin(), &sim(&links, &[])).await;
    let mut b = tcp_station(tcp, 255).await;
    b.send(&gcs_heartbeat());
    b.wait_heartbeat().await;
    b.arm_guided().await;
    let start = tokio::time::Instant::now();
    while start.elapsed() < Duration::from_secs(8) {
        b.send(&gcs_heartbeat());
        assert!(armed(&mut b).await, "disarmed while the station beats");
        skim(&mut b, Duration::from_millis(700)).await;
        skim(&mut listener, Duration::from_millis(10)).await;
    }
    drop(b);
    let deadline = tokio::time::Instant::now() + Duration::from_secs(20);
    while armed(&mut listener).await {
        assert!(tokio::time::Instant::now() < deadline, "never disarmed");
    }
}

/// TCP clients come and go: several at once, one leaving harms neither the others nor the
/// bridge, and one reconnecting is served again; beside it, a `tcpout` link reconnects to a
/// ground station that listens again after it went.
#[tokio::test]
async fn tcp_clients_come_and_go_and_tcpout_reconnects() {
    let tcp = tcp_port();
    let station = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let out = station.local_addr().unwrap();
    let links = [format!("tcpin:127.0.0.1:{tcp}"), format!("tcpout:{out}")];
    let mut sim = spawn_ready(&rovbridge_bin(), &sim(&links, &["--lockstep"])).await;
    let mut one = tcp_station(tcp, 255).await;
    one.wait_heartbeat().await;
    let mut two = tcp_station(tcp, 254).await;
    let mut three = tcp_station(tcp, 253).await;
    two.wait_heartbeat().await;
    three.wait_heartbeat().await;
    drop(one);
    // The others go on being served, and a reconnecting client is served again.
    assert_eq!(two.param_read("FS_GCS_TIMEOUT").await, 5.0);
    let mut one = tcp_station(tcp, 255).await;
    assert_eq!(one.param_read("FS_GCS_TIMEOUT").await, 5.0);
    drop(three);
    assert_eq!(one.param_read("SYSID_MYGCS").await, 255.0);
    two.wait_heartbeat().await;

    // tcpout: the bridge connected to the listening station; the station goes and comes back.
    let (conn, _) = tokio::time::timeout(Duration::from_secs(10), station.accept())
        .await
        .expect("the bridge connects")
        .unwrap();
    drop(conn);
    let (conn, _) = tokio::time::timeout(Duration::from_secs(10), station.accept())
        .await
        .expect("the bridge connects again")
        .unwrap();
    let mut conn = conn;
    let mut decoder = FrameDecoder::default();
    let mut buf = vec![0u8; 4096];
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    'heard: loop {
        let n = tokio::time::timeout_at(deadline, conn.read(&mut buf))
            .await
            .expect("a heartbeat over tcpout")
            .unwrap();
        assert!(n > 0, "the bridge closed the connection");
        for d in decoder.decode_all(&buf[..n]) {
            if d.inbound.header.system_id == 1
                && matches!(d.inbound.message, MavMessage::HEARTBEAT(_))
            {
                break 'heard;
            }
        }
    }
    assert!(
        sim.child.try_wait().unwrap().is_none(),
        "the bridge runs on"
    );
}

/// pymavlink connects to `tcp:127.0.0.1:5760` (ArduPilot SITL's usual TCP set-up) beside a
/// UDP station, reads a parameter, and a second pymavlink client does at once.
#[tokio::test]
async fn pymavlink_on_tcp_5760() {
    let gcs = Gcs::bind().await;
    let links = [gcs.addr(), "tcpin:127.0.0.1:5760".to_string()];
    let _sim = spawn_ready(&rovbridge_bin(), &sim(&links, &["--lockstep"])).await;
    let script = r#"
import sys, time
from pymavlink import mavutil
conns = [mavutil.mavlink_connection("tcp:127.0.0.1:5760", source_system=s) for s in (255, 254)]
for c in conns:
    hb = c.wait_heartbeat(timeout=10)
    assert hb is not None, "no heartbeat"
    assert hb.type == mavutil.mavlink.MAV_TYPE_SUBMARINE, hb
for c in conns:
    c.mav.param_request_read_send(1, 1, b"FS_GCS_TIMEOUT", -1)
    deadline = time.time() + 10
    while True:
        assert time.time() < deadline, "no PARAM_VALUE"
        m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
        if m is not None and m.param_id == "FS_GCS_TIMEOUT":
            print("PARAM", m.param_value)
            break
"#;
    let out = tokio::time::timeout(
        Duration::from_secs(60),
        tokio::process::Command::new(python())
            .args(["-c", script])
            .output(),
    )
    .await
    .expect("pymavlink finished")
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(stdout.matches("PARAM 5.0").count(), 2, "{stdout}");
}

/// A params file's `[endpoints]` list is used when the command line names no `--gcs`, and a
/// bad address in it is refused at start with its name.
#[tokio::test]
async fn the_params_file_endpoints_list_is_used_and_checked() {
    let tcp = tcp_port();
    let params = scratch_params("endpoints-list");
    let text = std::fs::read_to_string(&params).unwrap();
    std::fs::write(
        &params,
        format!("{text}\n[endpoints]\ngcs = [\"tcpin:127.0.0.1:{tcp}\"]\n"),
    )
    .unwrap();
    let args = vec![
        "sim".to_string(),
        "--params".into(),
        params.display().to_string(),
        "--sitl".into(),
        sitl_bin().display().to_string(),
        "--lockstep".into(),
    ];
    let sim = spawn_ready(&rovbridge_bin(), &args).await;
    let mut b = tcp_station(tcp, 255).await;
    b.wait_heartbeat().await;
    drop(sim);

    std::fs::write(
        &params,
        format!("{text}\n[endpoints]\ngcs = [\"tcp:nowhere\"]\n"),
    )
    .unwrap();
    let out = std::process::Command::new(rovbridge_bin())
        .args(&args)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("endpoints.gcs") && err.contains("tcp:nowhere"),
        "{err}"
    );
}
