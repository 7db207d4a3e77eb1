//! Process level over real UDP on 127.0.0.1 (issue 13, case 3): the plant link takes traffic
//! only from its vehicle, and rov-sitl takes commands only from its bridge. A foreign socket
//! forges an ODOMETRY an hour ahead to the bridge's plant port and full-thrust
//! HIL_ACTUATOR_CONTROLS to rov-sitl's port: neither changes anything.

use rovbridge_testkit as common;

use common::*;
use mavlink::dialects::common::*;
use rovbridge::contract::{command_message, state_message, WireCommand};
use rovbridge::control::{Stamp, StateSample};
use rovbridge::link::Encoder;
use rovbridge::params::Params;
use std::time::Duration;

/// The next `n` LOCAL_POSITION_NED reports.
async fn positions(gcs: &mut Gcs, n: usize) -> Vec<LOCAL_POSITION_NED_DATA> {
    let mut out = Vec::new();
    while out.len() < n {
        out.push(
            gcs.wait_for(Duration::from_secs(5), "LOCAL_POSITION_NED", |m| match m {
                MavMessage::LOCAL_POSITION_NED(p) => Some(p.clone()),
                _ => None,
            })
            .await,
        );
    }
    out
}

#[tokio::test]
async fn forged_plant_traffic_from_a_foreign_socket_changes_nothing() {
    let params = default_params();
    let mut gcs = Gcs::bind().await;
    let plant_port = released_port();
    let plant = format!("127.0.0.1:{plant_port}");
    let _bridge = start_bridge(&params, &gcs, plant_port).await;
    let sitl = start_vehicle(&params, plant_port).await;
    let sitl_addr = ready_field(&sitl.ready, "local");
    gcs.wait_heartbeat().await;
    let start = positions(&mut gcs, 1).await.remove(0);

    // From a foreign socket: one ODOMETRY an hour ahead at x = 100 m to the bridge, and armed
    // 40 N surge commands stamped an hour ahead to the simulator, for two seconds.
    let vandal = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut enc = Encoder::new(1, 1);
    let hour = 3_600_000_000u64;
    let forged_state = state_message(&StateSample {
        stamp: Stamp(hour * 2),
        eta: nalgebra::Vector6::new(100.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        nu: nalgebra::Vector6::zeros(),
    });
    vandal.send_to(&enc.encode(&forged_state), &plant).unwrap();
    let mut bridge_enc = Encoder::new(1, 191);
    let model = Params::load(&params).unwrap().model().unwrap();
    let surge = model.allocate(&nalgebra::Vector6::new(40.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    for i in 0..40u64 {
        let command = WireCommand {
            origin: Stamp(hour * 2 + i),
            thrusts: surge.clone(),
            armed: true,
            max_age_us: None,
        };
        let thrust = command_message(&command, &model);
        vandal
            .send_to(&bridge_enc.encode(&thrust), &sitl_addr)
            .unwrap();
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    // The bridge still reports the real vehicle, which has not moved, and arms on its state.
    for p in positions(&mut gcs, 10).await {
        let moved = ((p.x - start.x).powi(2) + (p.y - start.y).powi(2)).sqrt();
        assert!(moved < 0.2, "moved {moved} m: {p:?} from {start:?}");
    }
    gcs.arm_guided().await;
    gcs.target_until_accepted([0.5, 0.0, 0.3], 0.0).await;
    gcs.wait_position([0.5, 0.0, 0.3], 0.1, Duration::from_secs(60))
        .await;
}
