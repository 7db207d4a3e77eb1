//! Status texts: every one reaches the ground station, the log gets a bounded share.

use super::*;

#[test]
fn a_flood_of_status_texts_all_reach_the_gcs_but_the_log_gets_a_bounded_share() {
    let mut r = Rig::new();
    r.out();
    for i in 0..100 {
        r.v.say(MavSeverity::MAV_SEVERITY_WARNING, &format!("text {i}"));
    }
    let sent = r
        .out()
        .iter()
        .filter(|m| matches!(m, MavMessage::STATUSTEXT(_)))
        .count();
    assert_eq!(sent, 100, "every text goes to the ground station");
    assert_eq!(r.v.text_log.logged, LOGGED_TEXTS_PER_SEC);
    assert_eq!(r.v.text_log.skipped, 100 - u64::from(LOGGED_TEXTS_PER_SEC));
    // The next second starts a new share (the bridge running through it: a 1 s gap would be
    // a stall, with failsafe texts of its own).
    for _ in 0..50 {
        r.state([0.0, 0.0, 0.0]);
    }
    r.v.say(MavSeverity::MAV_SEVERITY_INFO, "later");
    assert_eq!((r.v.text_log.logged, r.v.text_log.skipped), (1, 0));
}
