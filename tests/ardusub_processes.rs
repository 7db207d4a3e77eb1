//! Flying a stock ArduSub vehicle (issue 15) as real processes over loopback: `rovbridge sim
//! --vehicle ardusub --demo` arrives and exits 0, and a vehicle whose SYSID_MYGCS is not the
//! bridge's is refused at start with the reason.

use rovbridge_testkit::{root, rovbridge_bin};

/// The demo in real time (the README's command), then in lockstep: one after the other, since
/// lockstep runs flat out and would load the real-time run's cores.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_demo_arrives_and_exits_zero() {
    demo(&[], "0.134").await;
    demo(&["--lockstep"], "0.134").await;
    // The file certified for a 0.2 s ArduSub link (d2 = 0.285 s) flies the demo too.
    demo(
        &["--lockstep", "--params", "params/bluerov2-ardusub.toml"],
        "0.204",
    )
    .await;
}

/// Runs the demo with `extra` arguments; the bridge states the link round trip its
/// certificate covers through the delay estimate (`covers`, s).
async fn demo(extra: &[&str], covers: &str) {
    let out = tokio::process::Command::new(rovbridge_bin())
        .current_dir(root())
        .args(["sim", "--vehicle", "ardusub", "--demo", "2,1,0.5,30"])
        .args(extra)
        .kill_on_drop(true)
        .output();
    let out = tokio::time::timeout(std::time::Duration::from_secs(150), out)
        .await
        .expect("demo within 150 s")
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("demo: arrived"), "{stdout}");
    assert!(stdout.contains("SYSID_MYGCS"), "{stdout}");
    assert!(
        stdout.contains(&format!("covers a link round trip up to {covers} s")),
        "{stdout}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_vehicle_that_would_ignore_the_bridge_is_refused_at_start() {
    // ArduSub's SYSID_MYGCS is 254: the bridge (255) must refuse to fly it.
    let out = tokio::process::Command::new(rovbridge_bin())
        .current_dir(root())
        .args([
            "sim",
            "--vehicle",
            "ardusub",
            "--sitl-arg=--ardusub-mygcs",
            "--sitl-arg=254",
            "--demo",
            "0,0,0.5,0",
        ])
        .kill_on_drop(true)
        .output();
    let out = tokio::time::timeout(std::time::Duration::from_secs(60), out)
        .await
        .expect("within 60 s")
        .expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("SYSID_MYGCS is 254") && stderr.contains("--gcs-sysid 254"),
        "{stderr}"
    );
}

/// `rovbridge run --vehicle ardusub` against rov-sitl's ArduSub as two processes: the bridge
/// checks the vehicle (SYSID_MYGCS), starts, and its ground station sees a submarine. (Its
/// `--vehicle` once clashed with the vehicle-address option and `run` did not start at all.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn run_flies_an_ardusub_process() {
    use mavlink::dialects::common::*;
    use rovbridge_testkit::*;
    use tokio::io::AsyncBufReadExt;
    let params = default_params();
    let mut gcs = Gcs::bind().await;
    let plant_port = released_port();
    let mut bridge = tokio::process::Command::new(rovbridge_bin())
        .current_dir(root())
        .args(["run", "--vehicle", "ardusub", "--params"])
        .arg(&params)
        .args(["--gcs", &gcs.addr()])
        .args(["--plant", &format!("udpin:127.0.0.1:{plant_port}")])
        .stdout(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .expect("rovbridge");
    let vehicle = spawn_ready(
        &sitl_bin(),
        &sitl_args(&params, plant_port, &["--vehicle", "ardusub"]),
    )
    .await;
    let mut lines = tokio::io::BufReader::new(bridge.stdout.take().unwrap()).lines();
    let mut said = Vec::new();
    let ready = tokio::time::timeout(std::time::Duration::from_secs(30), async {
        while let Ok(Some(line)) = lines.next_line().await {
            let done = line.starts_with("rovbridge ready");
            said.push(line);
            if done {
                return true;
            }
        }
        false
    })
    .await;
    assert_eq!(ready, Ok(true), "{said:?}");
    assert!(said.iter().any(|l| l.contains("SYSID_MYGCS")), "{said:?}");
    let hb = gcs.wait_heartbeat().await;
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_SUBMARINE);
    vehicle.stop().await;
    let _ = bridge.start_kill();
    let _ = bridge.wait().await;
}
