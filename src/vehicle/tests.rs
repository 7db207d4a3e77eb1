//! Unit tests of the ground-station protocols on the bare state machine: every command's ACK,
//! every refusal, the parameter protocol with re-certification, missions, FTP and streams. A
//! deterministic gate stands in for the certificate (it accepts targets within 5 m).

use super::*;
use crate::control::Stamp;
use crate::registry;

struct NearGate;

impl TargetGate for NearGate {
    fn decide(&self, q: &GateQuery) -> Result<String, String> {
        if q.error[..3].iter().all(|e| e.abs() < 5.0) {
            Ok("near".into())
        } else {
            Err("outside the test region".into())
        }
    }
}

struct Rig {
    v: Vehicle,
    now: Duration,
    stamp: u64,
}

const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

fn params() -> Params {
    Params::load(concat!(env!("CARGO_MANIFEST_DIR"), "/params/bluerov2.toml")).unwrap()
}

fn text(m: &MavMessage) -> Option<String> {
    match m {
        MavMessage::STATUSTEXT(s) => Some(
            String::from_utf8_lossy(&s.text[..])
                .trim_end_matches('\0')
                .to_string(),
        ),
        _ => None,
    }
}

impl Rig {
    fn new() -> Self {
        let mut r = Self {
            v: Vehicle::new(params(), Box::new(NearGate)).unwrap(),
            now: Duration::from_secs(1),
            stamp: 1_000_000,
        };
        r.state([0.0, 0.0, 0.0]);
        r
    }

    /// One state sample at `p` (yaw 0, at rest), 20 ms after the previous one.
    fn state(&mut self, p: [f64; 3]) -> Vec<MavMessage> {
        self.now += Duration::from_millis(20);
        self.stamp += 20_000;
        let mut eta = nalgebra::Vector6::zeros();
        eta[0] = p[0];
        eta[1] = p[1];
        eta[2] = p[2];
        let s = StateSample {
            stamp: Stamp(self.stamp),
            eta,
            nu: nalgebra::Vector6::zeros(),
        };
        let m = contract::state_message(&s);
        self.v.handle_plant(self.now, &MavHeader::default(), &m);
        self.out()
    }

    fn out(&mut self) -> Vec<MavMessage> {
        self.v
            .drain()
            .filter(|(d, _)| *d == Dest::Gcs)
            .map(|(_, m)| m)
            .collect()
    }

    fn gcs(&mut self, m: MavMessage) -> Vec<MavMessage> {
        self.v.handle_gcs(self.now, &GCS, &m);
        self.out()
    }

    fn long(&mut self, command: MavCmd, p: [f32; 7]) -> (Option<MavResult>, Vec<MavMessage>) {
        self.long_to(1, command, p)
    }

    fn long_to(
        &mut self,
        system: u8,
        command: MavCmd,
        p: [f32; 7],
    ) -> (Option<MavResult>, Vec<MavMessage>) {
        let out = self.gcs(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: system,
            target_component: 1,
            confirmation: 0,
        }));
        (ack_of(&out, command), out)
    }

    fn int(
        &mut self,
        command: MavCmd,
        frame: MavFrame,
        p: [f32; 4],
        xyz: (i32, i32, f32),
    ) -> MavResult {
        let out = self.gcs(MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            x: xyz.0,
            y: xyz.1,
            z: xyz.2,
            command,
            target_system: 1,
            target_component: 1,
            frame,
            ..Default::default()
        }));
        ack_of(&out, command).expect("COMMAND_ACK")
    }

    fn guided_armed(&mut self) {
        let (r, _) = self.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0., 0., 0., 0., 0.]);
        assert_eq!(r, Some(MavResult::MAV_RESULT_ACCEPTED));
        let (r, _) = self.long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0., 0., 0., 0., 0., 0.],
        );
        assert_eq!(r, Some(MavResult::MAV_RESULT_ACCEPTED));
    }

    fn origin(&mut self) {
        let out = self.gcs(MavMessage::SET_GPS_GLOBAL_ORIGIN(
            SET_GPS_GLOBAL_ORIGIN_DATA {
                latitude: ORIGIN.0,
                longitude: ORIGIN.1,
                altitude: 0,
                target_system: 1,
                time_usec: 0,
            },
        ));
        assert!(out
            .iter()
            .any(|m| matches!(m, MavMessage::GPS_GLOBAL_ORIGIN(o) if o.latitude == ORIGIN.0)));
    }

    fn param_set(&mut self, name: &str, value: f32) -> Vec<MavMessage> {
        self.gcs(MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }))
    }
}

const ORIGIN: (i32, i32) = (473_977_418, 85_455_938);
/// About one metre north of the origin, in degE7.
const ONE_M_NORTH: i32 = 90;

fn ack_of(out: &[MavMessage], command: MavCmd) -> Option<MavResult> {
    out.iter().find_map(|m| match m {
        MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
        _ => None,
    })
}

fn values(out: &[MavMessage]) -> Vec<PARAM_VALUE_DATA> {
    out.iter()
        .filter_map(|m| match m {
            MavMessage::PARAM_VALUE(p) => Some(p.clone()),
            _ => None,
        })
        .collect()
}

/// Every STATUSTEXT, chunks joined, messages separated by " | ".
fn texts(out: &[MavMessage]) -> String {
    let mut all = String::new();
    for m in out {
        if let (Some(t), MavMessage::STATUSTEXT(s)) = (text(m), m) {
            let continues = s.id != 0 && s.chunk_seq > 0;
            if !continues && !all.is_empty() {
                all.push_str(" | ");
            }
            all.push_str(&t);
        }
    }
    all
}

// ------------------------------------------------------------------ parameters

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
    let allowed = r.v.allowed_gcs();
    assert_eq!(*allowed.borrow(), None, "SYSID_ENFORCE 0: any system");
    let out = r.param_set("SYSID_MYGCS", 42.0);
    assert_eq!(values(&out)[0].param_value, 42.0);
    assert_eq!(
        values(&out)[0].param_type,
        MavParamType::MAV_PARAM_TYPE_INT16
    );
    assert_eq!(*allowed.borrow(), None, "not enforced yet");
    let out = r.param_set("SYSID_ENFORCE", 1.0);
    assert_eq!(values(&out)[0].param_value, 1.0);
    assert_eq!(*allowed.borrow(), Some([42].into_iter().collect()));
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
    assert_eq!(*allowed.borrow(), Some([42].into_iter().collect()));
    let out = r.param_set("SYSID_ENFORCE", 0.0);
    assert_eq!(values(&out)[0].param_value, 0.0);
    assert_eq!(*allowed.borrow(), None);
    assert!(texts(&out).contains("allow-list off"), "{}", texts(&out));
}

#[test]
fn allow_gcs_override_stays_in_force_while_sysid_params_change() {
    let mut r = Rig::new();
    let allowed = r.v.allowed_gcs();
    r.v.override_allowed_gcs(Some([255, 254].into_iter().collect()));
    assert_eq!(*allowed.borrow(), Some([255, 254].into_iter().collect()));
    r.param_set("SYSID_MYGCS", 9.0);
    let out = r.param_set("SYSID_ENFORCE", 1.0);
    assert_eq!(values(&out)[0].param_value, 1.0, "set, to be saved");
    assert!(texts(&out).contains("--allow-gcs stays"), "{}", texts(&out));
    assert_eq!(*allowed.borrow(), Some([255, 254].into_iter().collect()));
    r.v.override_allowed_gcs(None);
    assert_eq!(*allowed.borrow(), Some([9].into_iter().collect()));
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

// ------------------------------------------------------------------ FTP

#[test]
fn ftp_param_pck_is_nakked_at_once() {
    let mut r = Rig::new();
    let mut payload = [0u8; 251];
    payload[3] = ftp::op::OPEN_FILE_RO;
    let path = b"@PARAM/param.pck?withdefaults=1";
    payload[4] = path.len() as u8;
    payload[12..12 + path.len()].copy_from_slice(path);
    let out = r.gcs(MavMessage::FILE_TRANSFER_PROTOCOL(
        FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system: 1,
            target_component: 1,
            payload,
        },
    ));
    let reply = out
        .iter()
        .find_map(|m| match m {
            MavMessage::FILE_TRANSFER_PROTOCOL(f) => Some(f.clone()),
            _ => None,
        })
        .expect("FTP reply");
    assert_eq!((reply.target_system, reply.target_component), (255, 190));
    assert_eq!(reply.payload[3], ftp::op::NAK);
    assert_eq!(reply.payload[12], ftp::err::FILE_NOT_FOUND);
}

// ------------------------------------------------------------------ commands

#[test]
fn message_requests_and_intervals() {
    use MavResult::*;
    let mut r = Rig::new();
    let (ack, out) = r.long(
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        [30.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert!(out.iter().any(|m| matches!(m,
        MavMessage::MESSAGE_INTERVAL(i) if i.message_id == 30 && i.interval_us == 100_000)));
    let (_, out) = r.long(
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        [9999.0, 0., 0., 0., 0., 0., 0.],
    );
    assert!(out.iter().any(|m| matches!(m,
        MavMessage::MESSAGE_INTERVAL(i) if i.message_id == 9999 && i.interval_us == 0)));
    let (_, out) = r.long(
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        [148.0, 0., 0., 0., 0., 0., 0.],
    );
    assert!(out.iter().any(|m| matches!(m,
        MavMessage::MESSAGE_INTERVAL(i) if i.interval_us == -1)));
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
        [-1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_DENIED));

    let (ack, _) = r.long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [245.0, 500_000.0, 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert_eq!(
        r.v.scheduler.interval(245),
        Some(Duration::from_millis(500))
    );
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [9999.0, 1000.0, 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_DENIED));

    let (ack, out) = r.long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [148.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    let caps = out
        .iter()
        .find_map(|m| match m {
            MavMessage::AUTOPILOT_VERSION(a) => Some(a.capabilities),
            _ => None,
        })
        .unwrap();
    assert!(caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT));
    assert!(!caps.contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP));
    for (id, result) in [
        (242.0, MAV_RESULT_ACCEPTED), // home: set from the first state
        (300.0, MAV_RESULT_ACCEPTED),
        (2.0, MAV_RESULT_ACCEPTED),
        (49.0, MAV_RESULT_FAILED),       // no origin yet
        (33.0, MAV_RESULT_FAILED),       // GLOBAL_POSITION_INT needs the origin
        (435.0, MAV_RESULT_UNSUPPORTED), // AVAILABLE_MODES
        (397.0, MAV_RESULT_UNSUPPORTED), // COMPONENT_METADATA
        (-3.0, MAV_RESULT_DENIED),
    ] {
        let (ack, _) = r.long(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [id, 0., 0., 0., 0., 0., 0.],
        );
        assert_eq!(ack, Some(result), "REQUEST_MESSAGE {id}");
    }
    let (ack, out) = r.long(
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::AUTOPILOT_VERSION(_))));
    let (ack, out) = r.long(
        MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::PROTOCOL_VERSION(_))));
    let (ack, out) = r.long(MavCmd::MAV_CMD_GET_HOME_POSITION, [0.0; 7]);
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::HOME_POSITION(_))));
    r.origin();
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [49.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
}

#[test]
fn unknown_and_misaddressed_commands() {
    let mut r = Rig::new();
    let (ack, _) = r.long(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]);
    assert_eq!(ack, Some(MavResult::MAV_RESULT_UNSUPPORTED));
    let (ack, out) = r.long_to(
        5,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, None);
    assert!(out.is_empty());
    assert!(!r.v.is_armed());
    let (ack, _) = r.long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [0.5, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(ack, Some(MavResult::MAV_RESULT_DENIED));
    let (ack, _) = r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 2.0, 0., 0., 0., 0., 0.]);
    assert_eq!(
        ack,
        Some(MavResult::MAV_RESULT_DENIED),
        "ALT_HOLD is not offered"
    );
}

#[test]
fn set_home_and_origin() {
    use MavResult::*;
    let mut r = Rig::new();
    r.state([1.0, 2.0, 3.0]);
    let (ack, out) = r.long(MavCmd::MAV_CMD_DO_SET_HOME, [1.0, 0., 0., 0., 0., 0., 0.]);
    assert_eq!(ack, Some(MAV_RESULT_ACCEPTED));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::HOME_POSITION(h) if h.x == 1.0 && h.z == 3.0)));
    let ack = r.int(
        MavCmd::MAV_CMD_DO_SET_HOME,
        MavFrame::MAV_FRAME_GLOBAL_INT,
        [0.0; 4],
        (ORIGIN.0, ORIGIN.1, 0.0),
    );
    assert_eq!(ack, MAV_RESULT_DENIED, "no origin yet");
    r.origin();
    let ack = r.int(
        MavCmd::MAV_CMD_DO_SET_HOME,
        MavFrame::MAV_FRAME_GLOBAL_INT,
        [0.0; 4],
        (ORIGIN.0 + ONE_M_NORTH, ORIGIN.1, -2.0),
    );
    assert_eq!(ack, MAV_RESULT_ACCEPTED);
    let h = r.v.home.unwrap();
    assert!(
        (h.x - 1.0).abs() < 0.01 && h.y.abs() < 1e-6 && (h.z - 2.0).abs() < 1e-6,
        "{h}"
    );
    // A bad origin is refused with a reason and changes nothing.
    let out = r.gcs(MavMessage::SET_GPS_GLOBAL_ORIGIN(
        SET_GPS_GLOBAL_ORIGIN_DATA {
            latitude: 950_000_000,
            longitude: 0,
            altitude: 0,
            target_system: 1,
            time_usec: 0,
        },
    ));
    assert!(texts(&out).contains("Origin refused"));
    assert_eq!(r.v.origin().unwrap().lat, f64::from(ORIGIN.0) * 1e-7);
}

#[test]
fn do_reposition_acks() {
    use MavResult::*;
    let mut r = Rig::new();
    let go = |r: &mut Rig, flags: f32, north: i32, alt: f32| {
        r.int(
            MavCmd::MAV_CMD_DO_REPOSITION,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            [-1.0, flags, 0.0, f32::NAN],
            (ORIGIN.0 + north, ORIGIN.1, alt),
        )
    };
    assert_eq!(
        go(&mut r, 1.0, ONE_M_NORTH, -1.0),
        MAV_RESULT_DENIED,
        "no origin"
    );
    r.origin();
    assert_eq!(
        go(&mut r, 0.0, ONE_M_NORTH, -1.0),
        MAV_RESULT_DENIED,
        "MANUAL, no flag"
    );
    let (a, _) = r.long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0., 0., 0., 0., 0., 0.],
    );
    assert_eq!(a, Some(MAV_RESULT_ACCEPTED));
    assert_eq!(go(&mut r, 1.0, ONE_M_NORTH, -1.0), MAV_RESULT_ACCEPTED);
    assert_eq!(r.v.mode(), Mode::Guided);
    let t = r.v.target().unwrap();
    assert!(
        (t.position.x - 1.0).abs() < 0.01 && (t.position.z - 1.0).abs() < 1e-6,
        "{t:?}"
    );
    // Outside the gate's region: DENIED, the target stays.
    assert_eq!(go(&mut r, 0.0, 100 * ONE_M_NORTH, -1.0), MAV_RESULT_DENIED);
    assert_eq!(r.v.target(), Some(t));
    // NaN altitude keeps the depth.
    assert_eq!(
        go(&mut r, 0.0, 2 * ONE_M_NORTH, f32::NAN),
        MAV_RESULT_ACCEPTED
    );
    assert!((r.v.target().unwrap().position.z - 1.0).abs() < 1e-6);
    // Unsupported frame.
    let ack = r.int(
        MavCmd::MAV_CMD_DO_REPOSITION,
        MavFrame::MAV_FRAME_LOCAL_NED,
        [-1.0, 0.0, 0.0, 0.0],
        (0, 0, 0.0),
    );
    assert_eq!(ack, MAV_RESULT_DENIED);
}

#[test]
fn global_int_targets_need_an_origin() {
    let mut r = Rig::new();
    r.guided_armed();
    let target = |r: &mut Rig, frame, alt| {
        r.gcs(MavMessage::SET_POSITION_TARGET_GLOBAL_INT(
            SET_POSITION_TARGET_GLOBAL_INT_DATA {
                lat_int: ORIGIN.0 + 2 * ONE_M_NORTH,
                lon_int: ORIGIN.1,
                alt,
                type_mask: PositionTargetTypemask::from_bits_truncate(0x0DF8),
                coordinate_frame: frame,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            },
        ))
    };
    let out = target(&mut r, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1.0);
    assert!(
        texts(&out).contains("SET_GPS_GLOBAL_ORIGIN"),
        "{}",
        texts(&out)
    );
    r.origin();
    let out = target(&mut r, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1.5);
    assert!(texts(&out).contains("Target accepted"), "{}", texts(&out));
    let t = r.v.target().unwrap();
    assert!((t.position.x - 2.0).abs() < 0.02 && (t.position.z - 1.5).abs() < 1e-6);
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::POSITION_TARGET_GLOBAL_INT(_))));
    target(&mut r, MavFrame::MAV_FRAME_GLOBAL_INT, -0.5);
    assert!((r.v.target().unwrap().position.z - 0.5).abs() < 1e-6);
}

#[test]
fn data_stream_groups_set_and_stop_rates() {
    let mut r = Rig::new();
    let req = |r: &mut Rig, stream, rate, on| {
        r.gcs(MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: rate,
            target_system: 1,
            target_component: 1,
            req_stream_id: stream,
            start_stop: on,
        }))
    };
    req(&mut r, MavDataStream::MAV_DATA_STREAM_POSITION, 2, 1);
    for id in [ids::LOCAL_POSITION_NED, ids::GLOBAL_POSITION_INT] {
        assert_eq!(r.v.scheduler.interval(id), Some(Duration::from_millis(500)));
    }
    req(&mut r, MavDataStream::MAV_DATA_STREAM_ALL, 0, 0);
    assert_eq!(r.v.scheduler.interval(ids::ATTITUDE), None);
    assert_eq!(r.v.scheduler.interval(ids::SYS_STATUS), None);
    assert!(r.v.scheduler.interval(ids::HEARTBEAT).is_some());
    req(&mut r, MavDataStream::MAV_DATA_STREAM_EXTRA1, 5, 1);
    assert_eq!(
        r.v.scheduler.interval(ids::ATTITUDE),
        Some(Duration::from_millis(200))
    );
}

#[test]
fn streams_carry_depth_and_the_global_position() {
    let mut r = Rig::new();
    r.state([1.0, 0.0, 2.0]);
    let p = r.v.build(ids::SCALED_PRESSURE).unwrap();
    let MavMessage::SCALED_PRESSURE(s) = &p[0] else {
        panic!()
    };
    assert!(
        (s.press_abs - (1013.25 + 2.0 * 100.52)).abs() < 0.1,
        "{}",
        s.press_abs
    );
    assert!(r.v.build(ids::GLOBAL_POSITION_INT).unwrap().is_empty());
    r.origin();
    let g = r.v.build(ids::GLOBAL_POSITION_INT).unwrap();
    let MavMessage::GLOBAL_POSITION_INT(g) = &g[0] else {
        panic!()
    };
    assert_eq!(g.relative_alt, -2000);
    assert!((g.lat - ORIGIN.0 - ONE_M_NORTH).abs() <= 1, "{}", g.lat);
    for id in [
        ids::SYSTEM_TIME,
        ids::SERVO_OUTPUT_RAW,
        ids::VFR_HUD,
        ids::EXTENDED_SYS_STATE,
        ids::MISSION_CURRENT,
    ] {
        assert_eq!(r.v.build(id).unwrap().len(), 1, "{id}");
    }
    let MavMessage::SERVO_OUTPUT_RAW(s) = &r.v.build(ids::SERVO_OUTPUT_RAW).unwrap()[0] else {
        panic!()
    };
    assert_eq!((s.servo1_raw, s.servo6_raw, s.servo7_raw), (1500, 1500, 0));
    assert!(
        r.v.build(ids::NAV_CONTROLLER_OUTPUT).unwrap().is_empty(),
        "no target yet"
    );
    r.guided_armed();
    assert_eq!(r.v.build(ids::NAV_CONTROLLER_OUTPUT).unwrap().len(), 1);
}

// ------------------------------------------------------------------ missions

fn wp(seq: u16, frame: MavFrame, x: i32, y: i32, z: f32, hold: f32) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        param1: hold,
        param2: 0.0,
        param4: f32::NAN,
        x,
        y,
        z,
        seq,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: 1,
        target_component: 1,
        frame,
        autocontinue: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        ..Default::default()
    })
}

fn count(n: u16, t: MavMissionType) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: n,
        target_system: 1,
        target_component: 1,
        mission_type: t,
        opaque_id: 0,
    })
}

fn mission_ack(out: &[MavMessage]) -> Option<MavMissionResult> {
    out.iter().find_map(|m| match m {
        MavMessage::MISSION_ACK(a) => Some(a.mavtype),
        _ => None,
    })
}

fn requested(out: &[MavMessage]) -> Option<u16> {
    out.iter().find_map(|m| match m {
        MavMessage::MISSION_REQUEST_INT(q) => Some(q.seq),
        _ => None,
    })
}

/// Home plus three local waypoints (x, y in m * 1e4).
fn square() -> Vec<MavMessage> {
    let l = MavFrame::MAV_FRAME_LOCAL_NED;
    vec![
        wp(0, l, 0, 0, 0.0, 0.0),
        wp(1, l, 10_000, 0, 0.5, 0.0),
        wp(2, l, 10_000, 10_000, 0.5, 1.0),
        wp(3, l, 0, 10_000, 0.5, 0.0),
    ]
}

fn upload(r: &mut Rig, items: &[MavMessage]) -> Option<MavMissionResult> {
    let mut out = r.gcs(count(
        items.len() as u16,
        MavMissionType::MAV_MISSION_TYPE_MISSION,
    ));
    for item in items {
        let seq = requested(&out)?;
        let MavMessage::MISSION_ITEM_INT(i) = item else {
            panic!()
        };
        assert_eq!(seq, i.seq);
        out = r.gcs(item.clone());
    }
    mission_ack(&out)
}

#[test]
fn mission_upload_download_and_clear() {
    use MavMissionResult::*;
    let mut r = Rig::new();
    assert_eq!(upload(&mut r, &square()), Some(MAV_MISSION_ACCEPTED));
    assert_eq!(r.v.mission().items().len(), 4);
    let out = r.gcs(MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    ));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::MISSION_COUNT(c) if c.count == 4)));
    for (seq, sent) in square().iter().enumerate() {
        let out = r.gcs(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq: seq as u16,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }));
        let (MavMessage::MISSION_ITEM_INT(got), MavMessage::MISSION_ITEM_INT(sent)) =
            (&out[0], sent)
        else {
            panic!("{out:?}")
        };
        assert_eq!(
            (got.seq, got.x, got.y, got.z, got.param1),
            (sent.seq, sent.x, sent.y, sent.z, sent.param1)
        );
    }
    // Float download of a local item: metres.
    let out = r.gcs(MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
        seq: 2,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    assert!(matches!(&out[0], MavMessage::MISSION_ITEM(i) if i.x == 1.0 && i.y == 1.0));
    let out = r.gcs(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq: 9,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_INVALID_SEQUENCE));
    // Fence and rally: none, and uploads of them are unsupported.
    let out = r.gcs(MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        },
    ));
    assert!(out
        .iter()
        .any(|m| matches!(m, MavMessage::MISSION_COUNT(c) if c.count == 0)));
    let out = r.gcs(count(3, MavMissionType::MAV_MISSION_TYPE_RALLY));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_UNSUPPORTED));
    let out = r.gcs(MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_ACCEPTED));
    assert!(r.v.mission().items().is_empty());
}

#[test]
fn mission_upload_refusals() {
    use MavMissionResult::*;
    let mut r = Rig::new();
    let out = r.gcs(count(5000, MavMissionType::MAV_MISSION_TYPE_MISSION));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_NO_SPACE));
    // Out of sequence: said, and the upload keeps waiting for the right item.
    let items = square();
    r.gcs(count(4, MavMissionType::MAV_MISSION_TYPE_MISSION));
    let out = r.gcs(items[2].clone());
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_INVALID_SEQUENCE));
    let out = r.gcs(items[0].clone());
    assert_eq!(requested(&out), Some(1));
    // An unsupported command ends the upload.
    let MavMessage::MISSION_ITEM_INT(mut bad) = items[1].clone() else {
        panic!()
    };
    bad.command = MavCmd::MAV_CMD_NAV_LAND;
    let out = r.gcs(MavMessage::MISSION_ITEM_INT(bad.clone()));
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_UNSUPPORTED));
    // An item with no upload in progress.
    let out = r.gcs(items[1].clone());
    assert_eq!(mission_ack(&out), Some(MAV_MISSION_ERROR));
    // Bad frame, bad hold time.
    for (edit, want) in [
        (
            (|i: &mut MISSION_ITEM_INT_DATA| i.frame = MavFrame::MAV_FRAME_BODY_FRD) as fn(&mut _),
            MAV_MISSION_UNSUPPORTED_FRAME,
        ),
        (
            |i: &mut MISSION_ITEM_INT_DATA| i.param1 = -1.0,
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            |i: &mut MISSION_ITEM_INT_DATA| i.z = f32::NAN,
            MAV_MISSION_INVALID_PARAM7,
        ),
    ] {
        r.gcs(count(2, MavMissionType::MAV_MISSION_TYPE_MISSION));
        r.gcs(items[0].clone());
        let MavMessage::MISSION_ITEM_INT(mut i) = items[1].clone() else {
            panic!()
        };
        edit(&mut i);
        assert_eq!(
            mission_ack(&r.gcs(MavMessage::MISSION_ITEM_INT(i))),
            Some(want)
        );
    }
    assert!(r.v.mission().items().is_empty(), "nothing stored");
    // A stalled upload re-requests, then gives up.
    r.gcs(count(2, MavMissionType::MAV_MISSION_TYPE_MISSION));
    let mut acks = Vec::new();
    let mut rerequests = 0;
    for _ in 0..8 {
        r.now += Duration::from_millis(1100);
        r.v.tick(r.now);
        let out = r.out();
        rerequests += usize::from(requested(&out).is_some());
        acks.extend(mission_ack(&out));
    }
    assert_eq!(rerequests, 5);
    assert_eq!(acks, vec![MAV_MISSION_OPERATION_CANCELLED]);
}

#[test]
fn float_items_are_accepted() {
    let mut r = Rig::new();
    r.origin();
    let mut out = r.gcs(count(2, MavMissionType::MAV_MISSION_TYPE_MISSION));
    for seq in 0..2u16 {
        assert_eq!(requested(&out), Some(seq));
        out = r.gcs(MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
            x: 47.397_75,
            y: 8.545_594,
            z: -1.0,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            autocontinue: 1,
            ..Default::default()
        }));
    }
    assert_eq!(
        mission_ack(&out),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    let p = r.v.mission().items()[1]
        .position(r.v.origin().as_ref())
        .unwrap();
    assert!((p.z - 1.0).abs() < 1e-6 && p.x.abs() < 2.0, "{p}");
}

#[test]
fn auto_flies_the_waypoints_in_order_with_hold_times() {
    let mut r = Rig::new();
    let (ack, out) = r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 3.0, 0., 0., 0., 0., 0.]);
    assert_eq!(ack, Some(MavResult::MAV_RESULT_DENIED), "no mission");
    assert!(texts(&out).contains("no mission"));
    assert_eq!(
        upload(&mut r, &square()),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    r.guided_armed();
    let (ack, _) = r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 3.0, 0., 0., 0., 0., 0.]);
    assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED));
    let reached = |out: &[MavMessage]| {
        out.iter()
            .filter_map(|m| match m {
                MavMessage::MISSION_ITEM_REACHED(x) => Some(x.seq),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    let mut seen = Vec::new();
    assert_eq!(r.v.target().unwrap().position, Vector3::new(1.0, 0.0, 0.5));
    seen.extend(reached(&r.state([0.5, 0.0, 0.2])));
    assert!(seen.is_empty());
    seen.extend(reached(&r.state([1.0, 0.05, 0.5])));
    assert_eq!(seen, vec![1]);
    assert_eq!(r.v.target().unwrap().position, Vector3::new(1.0, 1.0, 0.5));
    // Item 2 holds 1 s (vehicle clock: 50 samples of 20 ms).
    for _ in 0..49 {
        seen.extend(reached(&r.state([1.0, 1.0, 0.5])));
    }
    assert_eq!(seen, vec![1]);
    for _ in 0..3 {
        seen.extend(reached(&r.state([1.0, 1.0, 0.5])));
    }
    assert_eq!(seen, vec![1, 2]);
    let out = r.state([0.0, 1.0, 0.5]);
    seen.extend(reached(&out));
    assert_eq!(seen, vec![1, 2, 3]);
    assert!(texts(&out).contains("Mission complete"));
    assert_eq!(r.v.mission().progress(), Progress::Complete);
    assert_eq!(
        r.v.target().unwrap().position,
        Vector3::new(0.0, 1.0, 0.5),
        "holds at the last"
    );
    // Missions survive mode changes.
    r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0., 0., 0., 0., 0.]);
    assert_eq!(r.v.mission().items().len(), 4);
}

#[test]
fn a_refused_item_pauses_the_mission_in_place() {
    let mut r = Rig::new();
    let l = MavFrame::MAV_FRAME_LOCAL_NED;
    let items = vec![
        wp(0, l, 0, 0, 0.0, 0.0),
        wp(1, l, 10_000, 0, 0.0, 0.0),
        wp(2, l, 900_000, 0, 0.0, 0.0), // 90 m: outside the gate's region
    ];
    assert_eq!(
        upload(&mut r, &items),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    r.guided_armed();
    r.long(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 3.0, 0., 0., 0., 0., 0.]);
    let out = r.state([1.0, 0.0, 0.0]);
    assert!(
        texts(&out).contains("Mission paused at item 2"),
        "{}",
        texts(&out)
    );
    assert_eq!(r.v.mission().progress(), Progress::Paused);
    assert_eq!(r.v.target().unwrap().position, Vector3::new(1.0, 0.0, 0.0));
    assert_eq!(r.v.mode(), Mode::Auto);
    let MavMessage::MISSION_CURRENT(c) = r.v.mission_current() else {
        panic!()
    };
    assert_eq!(
        (c.seq, c.mission_state),
        (2, MissionState::MISSION_STATE_PAUSED)
    );
}

#[test]
fn qgc_legacy_goto_is_a_guided_target() {
    let mut r = Rig::new();
    r.origin();
    let goto = |r: &mut Rig| {
        r.gcs(MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
            x: (f64::from(ORIGIN.0 + ONE_M_NORTH) * 1e-7) as f32,
            y: (f64::from(ORIGIN.1) * 1e-7) as f32,
            z: -1.0,
            seq: 0,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            current: 2,
            autocontinue: 1,
            ..Default::default()
        }))
    };
    assert_eq!(
        mission_ack(&goto(&mut r)),
        Some(MavMissionResult::MAV_MISSION_ERROR)
    );
    r.guided_armed();
    assert_eq!(
        mission_ack(&goto(&mut r)),
        Some(MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    let t = r.v.target().unwrap();
    // f32 latitude: a few decimetres of rounding.
    assert!(
        (t.position.x - 1.0).abs() < 0.5 && (t.position.z - 1.0).abs() < 1e-6,
        "{t:?}"
    );
    assert!(r.v.mission().items().is_empty(), "not stored as a mission");
}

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
    // The next second starts a new share.
    r.now += Duration::from_secs(1);
    r.state([0.0, 0.0, 0.0]);
    r.v.say(MavSeverity::MAV_SEVERITY_INFO, "later");
    assert_eq!((r.v.text_log.logged, r.v.text_log.skipped), (1, 0));
}
