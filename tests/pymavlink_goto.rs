//! examples/goto.py, unchanged, flies `rovbridge sim` with real pymavlink.
//! Real pymavlink from the project's `.venv` (made by `scripts/test`).

use rovbridge_testkit as common;

use common::*;
use std::time::Duration;

#[tokio::test]
async fn goto_py_flies_the_sim() {
    let script = vec![
        root().join("examples/goto.py").display().to_string(),
        "--timeout".into(),
        "60".into(),
    ];
    let out = run_script_against_sim(&script, &["--speedup", "4"], Duration::from_secs(90)).await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "goto.py failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("arrived"), "{stdout}");
}
