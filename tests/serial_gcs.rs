//! The same flight with the ground-station link over a real pseudo-terminal pair: the bridge
//! opens the slave side as `serial:/dev/pts/N:115200`, the test ground station the master side.

use rovbridge_testkit as common;

use common::*;
use mavlink::dialects::common::*;
use rovbridge::link::Link;
use std::time::Duration;
use tokio_serial::SerialPort;

#[tokio::test]
async fn guided_flight_over_a_pty_gcs_link() {
    let (master, slave) = tokio_serial::SerialStream::pair().expect("pseudo-terminal pair");
    let slave_path = slave.name().expect("pty slave has a name");
    let mut gcs = Gcs::over(Link::from_serial_stream(master, "pty-master".into()));
    let args = vec![
        "sim".to_string(),
        "--params".into(),
        default_params().display().to_string(),
        "--gcs".into(),
        format!("serial:{slave_path}:115200"),
        "--sitl".into(),
        sitl_bin().display().to_string(),
        "--lockstep".into(),
    ];
    let _sim = spawn_ready(&rovbridge_bin(), &args).await;
    let hb = gcs.wait_heartbeat().await;
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_SUBMARINE);
    gcs.wait_delay_measured().await;
    gcs.arm_guided().await;
    gcs.target(
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x09F8,
        [-1.5, 0.5, 0.4],
        -0.3,
    );
    gcs.wait_text("Target accepted", Duration::from_secs(5))
        .await;
    gcs.wait_position([-1.5, 0.5, 0.4], 0.05, Duration::from_secs(60))
        .await;
    // Garbage on the serial line does not break framing of what follows.
    gcs.send_raw(&[0xFD, 0x20, 0x00, 0x13, 0xFE, 0x07, 0xAA, 0x55, 0x00]);
    gcs.wait_heartbeat().await;
    let echo = gcs.echoed_target().await;
    assert_eq!((echo.x, echo.y, echo.z), (-1.5, 0.5, 0.4));
    drop(slave);
}
