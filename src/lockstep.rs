//! In-process lockstep: the real simulated vehicle ([`VehicleSim`], with its link model) and the
//! real bridge ([`Vehicle`]), joined through real MAVLink frames (encode -> bytes -> decode) on
//! one simulated clock in one thread, no sockets, so that runs are exact and repeatable. The
//! vehicle speaks the plant-link contract, or ArduSub through a [`PlantProtocol`] translator.
//!
//! One step ([`Lockstep::advance`]) is what the runner does on the simulated clock: everything
//! the vehicle delivers at one instant is handed to the bridge together and answered by one
//! control step from the newest sample, then the bridge ticks (streams, failsafes) and the
//! translator ticks. What the bridge says to the ground station is kept, decoded, for the caller
//! ([`Lockstep::take_gcs`]); what a ground station says goes in through [`Lockstep::from_gcs`].
//! The mission runner (`mission_run::flight`) and the tests' loops (rovbridge-testkit) all step
//! through this one harness.

use crate::link::{Encoder, FrameDecoder};
use crate::model::VehicleModel;
use crate::plant_protocol::{PlantEvent, PlantProtocol};
use crate::vehicle::{Dest, Vehicle, COMPONENT_ID, PLANT_COMPONENT_ID, SYSTEM_ID};
use mavlink::dialects::common::MavMessage;
use rov_sitl::sim::VehicleSim;
use rovbridge_core::control::Stamp;
use std::time::Duration;

/// The simulated vehicle and the bridge on one clock.
pub struct Lockstep {
    /// The simulated vehicle.
    pub sim: VehicleSim,
    /// The bridge.
    pub bridge: Vehicle,
    /// The translator for a vehicle that does not speak the contract (ArduSub).
    pub protocol: Option<Box<dyn PlantProtocol>>,
    /// When false, nothing the bridge side sends reaches the vehicle (the bridge fell silent).
    pub bridge_to_vehicle: bool,
    /// When false, nothing the vehicle sends reaches the bridge.
    pub vehicle_to_bridge: bool,
    model: VehicleModel,
    plant_enc: Encoder,
    gcs_enc: Encoder,
    dec_up: FrameDecoder,
    dec_down: FrameDecoder,
    dec_gcs: FrameDecoder,
    gcs_out: Vec<MavMessage>,
    plant_texts: Vec<String>,
}

impl Lockstep {
    /// Joins `sim` and `bridge`, through `protocol` if the vehicle needs one.
    pub fn new(
        sim: VehicleSim,
        bridge: Vehicle,
        protocol: Option<Box<dyn PlantProtocol>>,
    ) -> anyhow::Result<Self> {
        let model = bridge.params().model()?;
        let (sys, comp) = protocol
            .as_ref()
            .map_or((SYSTEM_ID, PLANT_COMPONENT_ID), |p| p.ids());
        Ok(Self {
            sim,
            bridge,
            protocol,
            bridge_to_vehicle: true,
            vehicle_to_bridge: true,
            model,
            plant_enc: Encoder::new(sys, comp),
            gcs_enc: Encoder::new(SYSTEM_ID, COMPONENT_ID),
            dec_up: FrameDecoder::default(),
            dec_down: FrameDecoder::default(),
            dec_gcs: FrameDecoder::default(),
            gcs_out: Vec::new(),
            plant_texts: Vec::new(),
        })
    }

    /// Simulated time now.
    pub fn now(&self) -> Duration {
        Duration::from_nanos(self.sim.now())
    }

    /// Runs the vehicle to its next event (at most `end`, ns of simulated time), hands what it
    /// delivered to the bridge (`on_sample` is called after each state sample is handed over),
    /// then one control step and the ticks. Returns the simulated time reached.
    pub fn advance(
        &mut self,
        end: u64,
        mut on_sample: impl FnMut(&VehicleSim, &Vehicle, Stamp),
    ) -> Duration {
        let next = self.sim.next_event().min(end);
        let datagrams = self.sim.advance_to(next);
        let now = self.now();
        for d in datagrams {
            if !self.vehicle_to_bridge {
                continue;
            }
            for frame in self.dec_up.decode_all(&d.bytes) {
                let m = frame.inbound;
                match self.protocol.as_mut() {
                    None => self.bridge.handle_plant(now, &m.header, &m.message),
                    Some(p) => {
                        for c in p.on_vehicle(now, &m.header, &m.message) {
                            self.bridge.handle_plant(now, &m.header, &c);
                        }
                        self.events();
                    }
                }
            }
            if let Some(stamp) = d.sample {
                on_sample(&self.sim, &self.bridge, stamp);
            }
        }
        self.bridge.step(now);
        self.flush();
        self.bridge.tick(now);
        self.flush();
        if let Some(p) = self.protocol.as_mut() {
            let out = p.tick(now);
            self.send_down(out);
            self.events();
        }
        now
    }

    /// Routes what the bridge said: plant messages to the vehicle (through the translator),
    /// ground-station messages, through real frames, to [`Lockstep::take_gcs`].
    pub fn flush(&mut self) {
        let now = self.now();
        let out: Vec<_> = self.bridge.drain().collect();
        for (dest, m) in out {
            match dest {
                Dest::Plant => match self.protocol.as_mut() {
                    Some(p) => {
                        let down = p.on_bridge(now, &m);
                        self.send_down(down);
                    }
                    None => self.send_down(vec![m]),
                },
                Dest::Gcs => {
                    for f in self.dec_gcs.decode_all(&self.gcs_enc.encode(&m)) {
                        self.gcs_out.push(f.inbound.message);
                    }
                }
            }
        }
    }

    /// What the bridge said to the ground station since the last call.
    pub fn take_gcs(&mut self) -> Vec<MavMessage> {
        std::mem::take(&mut self.gcs_out)
    }

    /// What the translator said about the vehicle (`PlantEvent::Say`) since the last call.
    pub fn take_plant_texts(&mut self) -> Vec<String> {
        std::mem::take(&mut self.plant_texts)
    }

    /// A ground station's message, through real frames from `enc`, handed to the bridge now.
    pub fn from_gcs(&mut self, enc: &mut Encoder, dec: &mut FrameDecoder, msg: &MavMessage) {
        let now = self.now();
        for f in dec.decode_all(&enc.encode(msg)) {
            self.bridge
                .handle_gcs(now, &f.inbound.header, &f.inbound.message);
        }
    }

    /// Messages for the vehicle, through real frames.
    fn send_down(&mut self, out: Vec<MavMessage>) {
        for m in out {
            let bytes = self.plant_enc.encode(&m);
            for f in self.dec_down.decode_all(&bytes) {
                if !self.bridge_to_vehicle {
                    continue;
                }
                if self.protocol.is_some() {
                    self.sim
                        .on_message(f.inbound.header.system_id as u8, f.inbound.message);
                } else if let MavMessage::HIL_ACTUATOR_CONTROLS(c) = &f.inbound.message {
                    self.sim
                        .on_command(crate::contract::parse_command(c, &self.model));
                }
            }
        }
    }

    /// Carries out what the translator asked for; its words are kept for the caller.
    fn events(&mut self) {
        let Some(p) = self.protocol.as_mut() else {
            return;
        };
        for e in p.take_events() {
            match e {
                PlantEvent::Say(_, t) => self.plant_texts.push(t),
                PlantEvent::VehicleDisarmed => {
                    let _ = self.bridge.set_armed(false);
                }
                PlantEvent::HorizontalObserved(on) => self.bridge.set_horizontal_observed(on),
            }
        }
    }
}
