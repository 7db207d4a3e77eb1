//! examples/goto.py, unchanged, flies `rovbridge sim` with real pymavlink.
//! Needs a Python with pymavlink: `$ROVBRIDGE_PYTHON` (set by .ci/run) or `python3`.

mod common;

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
