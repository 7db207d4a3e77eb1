//! AFL++ target: one input is a run of ground-station bytes, plant bytes and clock ticks
//! (format in `rovbridge_testkit::harness`), fed through the link's decoder and security
//! layer into a fresh `Vehicle`; the harness panics on any invariant violation, which AFL++
//! records as a crash.

use rovbridge_testkit::harness;

fn main() {
    let params = harness::default_params(concat!(env!("CARGO_MANIFEST_DIR"), "/..").as_ref());
    afl::fuzz!(|data: &[u8]| {
        let _ = harness::Rig::feed(&params, data);
    });
}
