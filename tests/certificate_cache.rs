//! A certificate cache that proves itself (issue 12): a cached file is used only if the
//! certificate rebuilt from the params with its decision variables equals it exactly. A file
//! edited on disk (a velocity bound, a plant bound, a delay bound) is a miss and a fresh solve,
//! and the decision never reads the edited value.

use rovbridge_testkit as common;

use common::*;
use rovbridge::certificate::{load_or_solve, CacheOutcome, Formulation};
use rovbridge::params::Params;

fn edit(path: &std::path::Path, change: impl Fn(&mut serde_json::Value)) {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    change(&mut v);
    std::fs::write(path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

#[test]
fn an_edited_cache_file_is_solved_again_and_never_used() {
    let dir = scratch_dir("cache-edit");
    let p = Params::load(default_params()).unwrap();
    let (fresh, outcome) = load_or_solve(&p, Formulation::Global, &dir).unwrap();
    let CacheOutcome::Solved(path) = outcome else {
        panic!("{outcome:?}: expected a solve in an empty directory")
    };
    let (again, outcome) = load_or_solve(&p, Formulation::Global, &dir).unwrap();
    assert_eq!(
        outcome,
        CacheOutcome::Hit(path.clone()),
        "an untouched file is a hit"
    );
    assert_eq!(again, fresh);

    type Edit = fn(&mut serde_json::Value);
    let edits: [(&str, Edit); 4] = [
        ("velocity_bound (top)", |v| {
            v["velocity_bound"] = 1000.0.into()
        }),
        ("velocity_bound (x)", |v| {
            v["axes"][0]["velocity_bound"] = 1000.0.into()
        }),
        ("plant mass (z)", |v| {
            v["axes"][2]["plant"]["mass"][0] = 1.0.into()
        }),
        ("d2", |v| v["delay"]["d2"] = 5.0.into()),
    ];
    for (what, change) in edits {
        edit(&path, change);
        let (cert, outcome) = load_or_solve(&p, Formulation::Global, &dir).unwrap();
        assert_eq!(
            outcome,
            CacheOutcome::Solved(path.clone()),
            "{what}: an edited file was used"
        );
        assert_eq!(cert.velocity_bound, fresh.velocity_bound, "{what}");
        assert_eq!(cert.delay, fresh.delay, "{what}");
        assert_eq!(cert.axes[0].velocity_bound, fresh.axes[0].velocity_bound);
    }
    let _ = std::fs::remove_dir_all(dir);
}
