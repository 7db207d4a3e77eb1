//! The shared test rig for the unit tests of the ground-station protocols on the bare state
//! machine: every command's ACK, every refusal, the parameter protocol with re-certification,
//! missions, FTP and streams (one file each). A deterministic gate stands in for the
//! certificate (it accepts targets within 5 m).

mod buttons;
mod commands;
mod ftp;
mod mission;
mod mission_items;
mod parameters;
mod pilot;
mod plant;
mod status;
mod status_text;
mod streams;
mod target;

use super::*;
use crate::contract;
use crate::control::Stamp;
use crate::registry;
use std::collections::BTreeSet;

struct NearGate;

impl TargetGate for NearGate {
    fn decide(&self, q: &GateQuery) -> GateDecision {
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
    /// The allow-list as the runner would have published it.
    allow_list: Option<BTreeSet<u8>>,
}

const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

/// The repository's BlueROV2 file without its default origin: most tests start with no global
/// frame and set one ([`Rig::origin`]); [`Rig::with_origin`] keeps the file's.
fn params() -> Params {
    let mut p = file_params();
    p.origin = None;
    p
}

fn file_params() -> Params {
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
        Self::with_params(params())
    }

    /// A rig on the file's parameters, its default origin included.
    fn with_origin() -> Self {
        Self::with_params(file_params())
    }

    fn with_params(p: Params) -> Self {
        Self::with_gate(p, Box::new(NearGate))
    }

    fn with_gate(p: Params, gate: Box<dyn TargetGate>) -> Self {
        let v = Vehicle::new(p, gate).unwrap();
        let mut r = Self {
            allow_list: v.allowed_gcs().cloned(),
            v,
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
        self.v.step(self.now);
        self.out()
    }

    /// The allow-list published by now: the latest [`Effect::AllowList`], as the runner does.
    fn published_allow_list(&mut self) -> Option<BTreeSet<u8>> {
        for effect in self.v.take_effects() {
            if let Effect::AllowList(ids) = effect {
                self.allow_list = ids;
            }
        }
        self.allow_list.clone()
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
/// The texts of `out` with the chunks' padding collapsed (one space between words).
fn flat_texts(out: &[MavMessage]) -> String {
    texts(out).split_whitespace().collect::<Vec<_>>().join(" ")
}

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
