//! Issue 13's fuzz extension in the suite: a bounded number of the random inputs of
//! `rovbridge_testkit::fuzz_inputs::Inputs` (whole datagrams of up to 64 KB on both links,
//! mutated flights, ticks; signing on and off on each link) through the vehicle rig, whose
//! invariants panic on a violation. The million-input run, with the step times, is
//! `cargo bench --bench fuzz_steps`.

use rovbridge_testkit::harness::{default_params, Inputs, Rig};

#[test]
fn random_datagrams_up_to_64_kb_on_both_links_break_no_invariant() {
    let params = default_params(env!("CARGO_MANIFEST_DIR").as_ref());
    let (mut handled, mut plant_signed) = (0, 0);
    for input in Inputs::new(1).take(3000) {
        let rig = Rig::feed(&params, &input);
        handled += rig.handled;
        plant_signed += u64::from(rig.plant_security.is_some());
    }
    // The inputs reach the vehicle, with the plant link signed in some of them.
    assert!(handled > 1000, "{handled} messages handled");
    assert!(
        plant_signed > 100,
        "{plant_signed} inputs with a signed plant link"
    );
}
