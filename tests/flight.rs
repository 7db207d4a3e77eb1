//! Process level over real UDP on 127.0.0.1: `rovbridge sim` (the bridge and rov-sitl as
//! processes) flown by a test ground station written with the mavlink crate.

use rovbridge_testkit as common;

use common::*;
use mavlink::dialects::common::*;
use std::time::Duration;

const POS_ONLY_WITH_YAW: u16 = 0x09F8;

#[tokio::test]
async fn guided_target_converges_echoes_and_refusals_change_nothing() {
    let mut gcs = Gcs::bind().await;
    let sim = start_sim(&gcs, &["--lockstep"]).await;
    let hb = gcs.wait_heartbeat().await;
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_SUBMARINE);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
    gcs.wait_delay_measured().await;
    gcs.arm_guided().await;

    gcs.target(
        MavFrame::MAV_FRAME_LOCAL_NED,
        POS_ONLY_WITH_YAW,
        [2.0, 1.0, 0.5],
        0.5,
    );
    gcs.wait_accepted([2.0, 1.0, 0.5]).await;
    let echo = gcs.echoed_target().await;
    assert_eq!((echo.x, echo.y, echo.z, echo.yaw), (2.0, 1.0, 0.5, 0.5));
    gcs.wait_position([2.0, 1.0, 0.5], 0.05, Duration::from_secs(60))
        .await;

    // An unsupported frame and a NaN target are refused, and the active target stays.
    gcs.target(
        MavFrame::MAV_FRAME_GLOBAL,
        POS_ONLY_WITH_YAW,
        [5.0, 5.0, 5.0],
        0.0,
    );
    let t = gcs
        .wait_text("Target refused", Duration::from_secs(5))
        .await;
    assert!(t.contains("unsupported"), "{t}");
    gcs.target(
        MavFrame::MAV_FRAME_LOCAL_NED,
        POS_ONLY_WITH_YAW,
        [f32::NAN, 0.0, 0.0],
        0.0,
    );
    let t = gcs
        .wait_text("Target refused", Duration::from_secs(5))
        .await;
    assert!(t.contains("NaN"), "{t}");
    let echo = gcs.echoed_target().await;
    assert_eq!((echo.x, echo.y, echo.z, echo.yaw), (2.0, 1.0, 0.5, 0.5));
    drop(sim);
}

#[tokio::test]
async fn targets_need_guided_and_arming_and_our_system_id() {
    let mut gcs = Gcs::bind().await;
    let _sim = start_sim(&gcs, &["--lockstep"]).await;
    gcs.wait_heartbeat().await;
    gcs.target(
        MavFrame::MAV_FRAME_LOCAL_NED,
        POS_ONLY_WITH_YAW,
        [1.0, 0.0, 0.0],
        0.0,
    );
    let t = gcs
        .wait_text("Target refused", Duration::from_secs(5))
        .await;
    assert!(t.contains("GUIDED"), "{t}");
    gcs.wait_delay_measured().await;
    gcs.arm_guided().await;
    gcs.send(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: 1.0,
            type_mask: PositionTargetTypemask::from_bits_truncate(POS_ONLY_WITH_YAW),
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            target_system: 7,
            target_component: 1,
            ..Default::default()
        },
    ));
    // Addressed to another system, it is routed there (ArduPilot's MAVLink_routing), not taken
    // or answered here: our own next target is the one flown.
    gcs.target(
        MavFrame::MAV_FRAME_LOCAL_NED,
        POS_ONLY_WITH_YAW,
        [0.5, 0.0, 0.0],
        0.0,
    );
    gcs.wait_accepted([0.5, 0.0, 0.0]).await;
    let echo = gcs.echoed_target().await;
    assert_eq!((echo.x, echo.y, echo.z), (0.5, 0.0, 0.0));
    // An unknown command is UNSUPPORTED at once.
    let r = gcs
        .command(
            MavCmd::MAV_CMD_DO_FLIGHTTERMINATION,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
        .await;
    assert_eq!(r, MavResult::MAV_RESULT_UNSUPPORTED);
}

#[tokio::test]
async fn garbage_on_both_links_keeps_heartbeat_and_target() {
    let mut gcs = Gcs::bind().await;
    let sim = start_sim(&gcs, &["--lockstep"]).await;
    let plant_port = ready_field(&sim.ready, "plant");
    gcs.wait_heartbeat().await;
    gcs.wait_delay_measured().await;
    gcs.arm_guided().await;
    gcs.target(
        MavFrame::MAV_FRAME_LOCAL_NED,
        POS_ONLY_WITH_YAW,
        [1.0, -1.0, 0.3],
        0.2,
    );
    gcs.wait_accepted([1.0, -1.0, 0.3]).await;

    // Garbage, truncated frames, bad CRCs and unknown message ids on both links.
    let vandal = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut frame = rovbridge::link::Encoder::new(255, 190)
        .encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    let n = frame.len();
    let mut rng = 0x1234_5678u32;
    let mut noise = || {
        rng ^= rng << 13;
        rng ^= rng >> 17;
        rng ^= rng << 5;
        rng
    };
    for i in 0..500 {
        let mut junk: Vec<u8> = (0..(noise() % 300) as usize)
            .map(|_| noise() as u8)
            .collect();
        match i % 4 {
            0 => junk.extend_from_slice(&frame[..n / 2]),
            1 => {
                frame[n - 1] ^= 0x5A;
                junk.extend_from_slice(&frame);
            }
            2 => junk.extend_from_slice(&[0xFD, 9, 0, 0, 0, 1, 1, 0xFF, 0xFF, 0xFF]),
            _ => {}
        }
        vandal.send_to(&junk, &plant_port).unwrap();
        gcs.send_raw(&junk);
    }
    // Still alive, still flying the same target.
    gcs.wait_heartbeat().await;
    gcs.wait_heartbeat().await;
    let echo = gcs.echoed_target().await;
    assert_eq!((echo.x, echo.y, echo.z, echo.yaw), (1.0, -1.0, 0.3, 0.2));
    gcs.wait_position([1.0, -1.0, 0.3], 0.05, Duration::from_secs(60))
        .await;
    drop(sim);
}
