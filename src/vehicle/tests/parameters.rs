//! The parameter protocol: list, read, set (with re-certification and the allow-list that
//! SYSID_MYGCS / SYSID_ENFORCE publish) and saving through the runner.

use super::*;

#[test]
fn param_list_has_count_indices_types_and_names() {
    let mut r = Rig::new();
    let out = r.gcs(MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    }));
    let v = values(&out);
    let n = registry::table().len();
    assert_eq!(v.len(), n);
    for (i, p) in v.iter().enumerate() {
        assert_eq!(usize::from(p.param_index), i);
        assert_eq!(usize::from(p.param_count), n);
    }
    let kp = v
        .iter()
        .find(|p| p.param_id.to_str() == Ok("PD_KP_X"))
        .unwrap();
    assert_eq!(kp.param_value, 60.0);
    assert_eq!(kp.param_type, MavParamType::MAV_PARAM_TYPE_REAL32);
    let fs = v
        .iter()
        .find(|p| p.param_id.to_str() == Ok("FS_GCS_ENABLE"))
        .unwrap();
    assert_eq!(
        (fs.param_value, fs.param_type),
        (2.0, MavParamType::MAV_PARAM_TYPE_INT8)
    );
    // For another system: nothing.
    let out = r.gcs(MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 9,
        target_component: 1,
    }));
    assert!(values(&out).is_empty());
}

#[test]
fn param_read_by_name_and_index_and_unknown() {
    let mut r = Rig::new();
    let read = |r: &mut Rig, index: i16, name: &str| {
        r.gcs(MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
        }))
    };
    let v = values(&read(&mut r, -1, "DLY_D2"));
    assert_eq!(v.len(), 1);
    assert_eq!(
        (v[0].param_value, v[0].param_id.to_str()),
        (0.2, Ok("DLY_D2"))
    );
    let v = values(&read(&mut r, 0, ""));
    assert_eq!(v[0].param_id.to_str(), Ok("PD_KP_X"));
    let out = read(&mut r, -1, "NOPE");
    assert!(values(&out).is_empty());
    assert!(texts(&out).contains("no such parameter"));
    let out = read(&mut r, 500, "");
    assert!(texts(&out).contains("index 500"));
}

#[test]
fn param_set_uncertified_applies_at_once_and_bad_values_echo_the_old() {
    let mut r = Rig::new();
    let out = r.param_set("FS_GCS_TIMEOUT", 7.5);
    assert_eq!(values(&out)[0].param_value, 7.5);
    assert_eq!(r.v.params().failsafe.gcs_timeout, 7.5);
    assert!(r.v.take_requests().is_empty());

    let out = r.param_set("FS_GCS_TIMEOUT", -1.0);
    assert_eq!(values(&out)[0].param_value, 7.5);
    assert!(
        texts(&out).contains("failsafe.gcs_timeout"),
        "{}",
        texts(&out)
    );
    let out = r.param_set("FS_GCS_ENABLE", 9.0);
    assert_eq!(values(&out)[0].param_value, 2.0);
    assert!(texts(&out).contains("refused"));
    let out = r.param_set("PD_KP_X", -1.0);
    assert_eq!(values(&out)[0].param_value, 60.0);
    assert!(texts(&out).contains("control.kp[0]"));
    let out = r.param_set("PD_KP_X", f32::NAN);
    assert_eq!(values(&out)[0].param_value, 60.0);
    let out = r.param_set("NO_SUCH_PARAM", 1.0);
    assert!(values(&out).is_empty());
    assert!(texts(&out).contains("no such parameter"));
    // Stream rates take effect.
    r.param_set("SR0_EXTRA1", 2.0);
    assert_eq!(
        r.v.scheduler.interval(ids::ATTITUDE),
        Some(Duration::from_millis(500))
    );
    // Another system's PARAM_SET is ignored.
    let out = r.gcs(MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 9.0,
        target_system: 3,
        target_component: 1,
        param_id: "FS_GCS_TIMEOUT".into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    }));
    assert!(out.is_empty());
    assert_eq!(r.v.params().failsafe.gcs_timeout, 7.5);
}

#[test]
fn sysid_params_change_the_published_allow_list_and_bad_values_echo_the_old() {
    let mut r = Rig::new();
    assert_eq!(
        r.published_allow_list(),
        None,
        "SYSID_ENFORCE 0: any system"
    );
    let out = r.param_set("SYSID_MYGCS", 42.0);
    assert_eq!(values(&out)[0].param_value, 42.0);
    assert_eq!(
        values(&out)[0].param_type,
        MavParamType::MAV_PARAM_TYPE_INT16
    );
    assert_eq!(r.published_allow_list(), None, "not enforced yet");
    let out = r.param_set("SYSID_ENFORCE", 1.0);
    assert_eq!(values(&out)[0].param_value, 1.0);
    assert_eq!(r.published_allow_list(), Some([42].into_iter().collect()));
    assert!(texts(&out).contains("only systems {42}"), "{}", texts(&out));
    assert!(r.v.take_requests().is_empty(), "no certificate needed");
    // Out of range: refused, the value in force echoed, the list unchanged.
    for (name, bad, old) in [
        ("SYSID_MYGCS", 0.0, 42.0),
        ("SYSID_MYGCS", 256.0, 42.0),
        ("SYSID_MYGCS", 7.5, 42.0),
        ("SYSID_ENFORCE", 2.0, 1.0),
        ("SYSID_ENFORCE", -1.0, 1.0),
    ] {
        let out = r.param_set(name, bad);
        assert_eq!(values(&out)[0].param_value, old, "{name} = {bad}");
        assert!(texts(&out).contains("refused"), "{}", texts(&out));
    }
    assert_eq!(r.published_allow_list(), Some([42].into_iter().collect()));
    let out = r.param_set("SYSID_ENFORCE", 0.0);
    assert_eq!(values(&out)[0].param_value, 0.0);
    assert_eq!(r.published_allow_list(), None);
    assert!(texts(&out).contains("allow-list off"), "{}", texts(&out));
}

#[test]
fn allow_gcs_override_stays_in_force_while_sysid_params_change() {
    let mut r = Rig::new();
    r.v.override_allowed_gcs(Some([255, 254].into_iter().collect()));
    assert_eq!(
        r.published_allow_list(),
        Some([255, 254].into_iter().collect())
    );
    r.param_set("SYSID_MYGCS", 9.0);
    let out = r.param_set("SYSID_ENFORCE", 1.0);
    assert_eq!(values(&out)[0].param_value, 1.0, "set, to be saved");
    assert!(texts(&out).contains("--allow-gcs stays"), "{}", texts(&out));
    assert_eq!(
        r.published_allow_list(),
        Some([255, 254].into_iter().collect())
    );
    r.v.override_allowed_gcs(None);
    assert_eq!(r.published_allow_list(), Some([9].into_iter().collect()));
}

#[test]
fn param_set_on_the_controller_waits_for_its_certificate() {
    let mut r = Rig::new();
    let out = r.param_set("PD_KP_X", 55.0);
    assert!(values(&out).is_empty(), "no echo before the certificate");
    assert!(r.v.certifying());
    assert_eq!(r.v.params().control.kp[0], 60.0, "old value in force");
    let reqs = r.v.take_requests();
    let [Request::Certify { id, params }] = reqs.as_slice() else {
        panic!("{reqs:?}");
    };
    assert_eq!(params.control.kp[0], 55.0);
    // A retry of the same set is ignored, another controller set is refused meanwhile.
    assert!(r.param_set("PD_KP_X", 55.0).is_empty());
    let out = r.param_set("PD_KD_X", 20.0);
    assert_eq!(values(&out)[0].param_value, 31.0);
    assert!(texts(&out).contains("certifying"));
    // Uncertified parameters still apply.
    assert_eq!(
        values(&r.param_set("FS_GCS_TIMEOUT", 6.0))[0].param_value,
        6.0
    );
    // A stale completion changes nothing.
    r.v.complete(Completion::Certified {
        id: id + 100,
        result: Ok(Box::new(NearGate)),
    });
    assert!(r.v.certifying());
    r.v.complete(Completion::Certified {
        id: *id,
        result: Ok(Box::new(NearGate)),
    });
    let out = r.out();
    assert_eq!(values(&out)[0].param_value, 55.0);
    assert_eq!(r.v.params().control.kp[0], 55.0);
    assert_eq!(r.v.params().failsafe.gcs_timeout, 6.0);
    assert!(texts(&out).contains("certified"));

    // An uncertifiable controller is refused and the old value echoed.
    r.param_set("PD_KP_YAW", 4.0);
    let Some(Request::Certify { id, .. }) = r.v.take_requests().pop() else {
        panic!("no certify request");
    };
    r.v.complete(Completion::Certified {
        id,
        result: Err("axis 3: infeasible".into()),
    });
    let out = r.out();
    assert_eq!(values(&out)[0].param_value, 1.0);
    assert_eq!(r.v.params().control.kp[3], 1.0);
    assert!(texts(&out).contains("uncertifiable"), "{}", texts(&out));
    assert!(!r.v.certifying());
}

#[test]
fn preflight_storage_saves_through_the_runner() {
    let mut r = Rig::new();
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_PREFLIGHT_STORAGE,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, None, "ACK follows the write");
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_PREFLIGHT_STORAGE,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED));
    let Some(Request::Save { id, .. }) = r.v.take_requests().pop() else {
        panic!("no save request");
    };
    r.v.complete(Completion::Saved {
        id,
        result: Ok(vec!["PD_KP_X".into()]),
    });
    let out = r.out();
    assert_eq!(
        ack_of(&out, MavCmd::MAV_CMD_PREFLIGHT_STORAGE),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert!(texts(&out).contains("PD_KP_X"));
    r.long(
        MavCmd::MAV_CMD_PREFLIGHT_STORAGE,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    let Some(Request::Save { id, .. }) = r.v.take_requests().pop() else {
        panic!("no save request");
    };
    r.v.complete(Completion::Saved {
        id,
        result: Err("read-only".into()),
    });
    assert_eq!(
        ack_of(&r.out(), MavCmd::MAV_CMD_PREFLIGHT_STORAGE),
        Some(MavResult::MAV_RESULT_FAILED)
    );
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_PREFLIGHT_STORAGE,
        [0.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MavResult::MAV_RESULT_DENIED));
}
