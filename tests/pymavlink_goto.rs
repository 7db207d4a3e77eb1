//! examples/goto.py, unchanged, flies `rovbridge sim` with real pymavlink.
//! Needs a Python with pymavlink: `$ROVBRIDGE_PYTHON` (set by .ci/run) or `python3`.

mod common;

use common::*;
use std::time::Duration;

fn python() -> String {
    std::env::var("ROVBRIDGE_PYTHON").unwrap_or_else(|_| "python3".into())
}

#[tokio::test]
async fn goto_py_flies_the_sim() {
    // pymavlink listens (udpin); the bridge sends to it (udpout), as with QGroundControl.
    let port = {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        s.local_addr().unwrap().port()
        // Dropped here so pymavlink can bind it: a race with other binds is possible but the
        // kernel does not hand out a just-released ephemeral port again at once.
    };
    let script = tokio::process::Command::new(python())
        .arg(root().join("examples/goto.py"))
        .args([
            "--connect",
            &format!("udpin:127.0.0.1:{port}"),
            "--timeout",
            "60",
        ])
        .kill_on_drop(true)
        .output();
    let args = vec![
        "sim".to_string(),
        "--params".into(),
        default_params().display().to_string(),
        "--gcs".into(),
        format!("udpout:127.0.0.1:{port}"),
        "--sitl".into(),
        sitl_bin().display().to_string(),
        "--speedup".into(),
        "4".into(),
    ];
    let script = tokio::spawn(script);
    let _sim = spawn_ready(&rovbridge_bin(), &args).await;
    let out = tokio::time::timeout(Duration::from_secs(90), script)
        .await
        .expect("goto.py finishes")
        .unwrap()
        .expect("python runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "goto.py failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("arrived"), "{stdout}");
}
