//! Writes the fuzzer's seed inputs (a flight with and without signing, and unsigned commands
//! against a signing vehicle) into the directory given as the only argument.

use rovbridge_testkit::harness;

fn main() -> std::io::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "fuzz/seeds".to_string());
    std::fs::create_dir_all(&dir)?;
    for (i, seed) in harness::seeds().iter().enumerate() {
        std::fs::write(format!("{dir}/flight-{i}"), seed)?;
    }
    Ok(())
}
