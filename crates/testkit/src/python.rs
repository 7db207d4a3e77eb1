//! The project-local Python environment the tests drive real clients from (pymavlink, pyserial,
//! MAVProxy, MAVSDK-Python, cvxpy). `scripts/test` creates it in `.venv` at the repository
//! root from `scripts/requirements.txt`; the tests find it there by themselves. A missing
//! environment or package fails the test with a message that says how to make it, never a skip.

use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

/// The Python modules the test environment provides (import names), with their packages.
const MODULES: [(&str, &str); 5] = [
    ("pymavlink", "pymavlink"),
    ("serial", "pyserial"),
    ("MAVProxy", "MAVProxy"),
    ("mavsdk", "mavsdk"),
    ("cvxpy", "cvxpy"),
];

/// The interpreter of the project's environment: `$ROVBRIDGE_PYTHON` if set (an environment
/// made some other way), else `.venv/bin/python` at the repository root. Panics, saying how to
/// make it, when the interpreter or one of the environment's packages is missing.
pub fn python() -> String {
    python_with(&[])
}

/// [`python`], also checking the import names in `extra` (beyond the environment's own).
pub fn python_with(extra: &[&str]) -> String {
    static CHECKED: OnceLock<Result<String, String>> = OnceLock::new();
    let python = CHECKED.get_or_init(check_environment).clone();
    let python = python.unwrap_or_else(|e| panic!("{e}"));
    if !extra.is_empty() {
        if let Err(e) = missing_modules(&python, extra.iter().map(|m| (*m, *m))) {
            panic!("{e}");
        }
    }
    python
}

fn interpreter() -> PathBuf {
    match std::env::var_os("ROVBRIDGE_PYTHON") {
        Some(p) => PathBuf::from(p),
        None => crate::root().join(".venv/bin/python"),
    }
}

fn check_environment() -> Result<String, String> {
    let python = interpreter();
    if !python.exists() {
        return Err(format!(
            "the tests' Python environment is missing ({} not found): run `scripts/test` \
             (it installs it and runs the suite), or `scripts/test --setup-only`",
            python.display()
        ));
    }
    let python = python.display().to_string();
    missing_modules(&python, MODULES.iter().copied())?;
    Ok(python)
}

/// Checks that `python` can import each module, without importing it (fast even for cvxpy).
fn missing_modules<'a>(
    python: &str,
    modules: impl Iterator<Item = (&'a str, &'a str)>,
) -> Result<(), String> {
    let modules: Vec<(&str, &str)> = modules.collect();
    let names: Vec<String> = modules.iter().map(|(m, _)| format!("{m:?}")).collect();
    let code = format!(
        "import importlib.util, sys\n\
         missing = [m for m in [{}] if importlib.util.find_spec(m) is None]\n\
         print(' '.join(missing)); sys.exit(1 if missing else 0)",
        names.join(", ")
    );
    let out = Command::new(python)
        .args(["-c", &code])
        .output()
        .map_err(|e| format!("cannot run {python}: {e}"))?;
    if out.status.success() {
        return Ok(());
    }
    let missing = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let packages: Vec<&str> = modules
        .iter()
        .filter(|(m, _)| missing.split(' ').any(|x| x == *m))
        .map(|(_, p)| *p)
        .collect();
    Err(format!(
        "the tests' Python environment ({python}) lacks {}: run `scripts/test --setup-only` \
         (or `scripts/test`) to install scripts/requirements.txt{}",
        if packages.is_empty() {
            missing.clone()
        } else {
            packages.join(", ")
        },
        if out.stderr.is_empty() {
            String::new()
        } else {
            format!("\n{}", String::from_utf8_lossy(&out.stderr))
        }
    ))
}

/// Runs `scenario` of the ground-station script `tests/python/{script}` against the bridge at
/// `connect` (a pymavlink connection string), within `within`; panics with the script's output
/// unless it exits 0 and prints `PASS {scenario}`. Returns its standard output.
pub async fn run_scenario(
    script: &str,
    scenario: &str,
    connect: &str,
    within: std::time::Duration,
) -> String {
    let out = tokio::process::Command::new(python())
        .arg(crate::root().join("tests/python").join(script))
        .args([scenario, "--connect", connect])
        .kill_on_drop(true)
        .output();
    let out = tokio::time::timeout(within, out)
        .await
        .unwrap_or_else(|_| panic!("{script} {scenario} did not finish within {within:?}"))
        .expect("python runs");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && stdout.contains(&format!("PASS {scenario}")),
        "{script} {scenario} failed:\n{stdout}\n{stderr}"
    );
    stdout
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_package_is_named() {
        let python = "python3";
        assert!(missing_modules(python, [("json", "json")].into_iter()).is_ok());
        let e = missing_modules(
            python,
            [("json", "json"), ("no_such_module_xyz", "no-such-package")].into_iter(),
        )
        .unwrap_err();
        assert!(e.contains("no-such-package") && !e.contains("json,"), "{e}");
        assert!(e.contains("scripts/test"), "{e}");
    }
}
