//! In-process lockstep through the ArduSub adapter: the real `VehicleSim` emulating ArduSub,
//! the real ArduSub adapter and the real `Vehicle` endpoint, joined by real MAVLink frames on a
//! simulated clock (no sockets) by the bridge's own harness ([`rovbridge::lockstep::Lockstep`]).
//!
//! [`ArduSubLoop`] dereferences to the harness (`l.sim`, `l.bridge`, `l.bridge_to_vehicle`,
//! `l.vehicle_to_bridge`) and keeps what each side logged.

use mavlink::dialects::common::MavMessage;
use rov_sitl::ardusub::ArduSubSetup;
use rov_sitl::sim::{LogEvent, VehicleSim};
use rovbridge::ardusub::{AdapterSetup, ArduSubPlant};
use rovbridge::lockstep::Lockstep;
use rovbridge::params::Params;
use rovbridge::vehicle::{CertificateGate, Vehicle};
use rovbridge_core::ardusub::JoystickGains;

/// The loop: emulated ArduSub, adapter and bridge in the harness, and what each logged.
pub struct ArduSubLoop {
    inner: Lockstep,
    /// Everything the vehicle side logged.
    pub log: Vec<LogEvent>,
    /// (sample stamp µs, bridge's delay of the command in force, ms) after each sample.
    pub measured: Vec<(u64, f64)>,
    /// STATUSTEXTs the bridge sent to the ground station, and what the adapter said.
    pub texts: Vec<String>,
}

impl std::ops::Deref for ArduSubLoop {
    type Target = Lockstep;
    fn deref(&self) -> &Lockstep {
        &self.inner
    }
}

impl std::ops::DerefMut for ArduSubLoop {
    fn deref_mut(&mut self) -> &mut Lockstep {
        &mut self.inner
    }
}

impl ArduSubLoop {
    /// Both ends from `params`, the vehicle with or without a DVL.
    pub fn new(params: &Params, dvl: bool) -> Self {
        let gate = CertificateGate::for_params(params, &super::default_params());
        let setup = AdapterSetup {
            gcs_sysid: 255,
            control_hz: 50.0,
            gains: JoystickGains::default(),
            mu: (params.delay.mu1, params.delay.mu2),
        };
        let mut bridge = Vehicle::new(params.clone(), Box::new(gate)).expect("vehicle");
        // The vehicle's clock stands still while the bridge computes, as in lockstep.
        bridge.set_lockstep(true);
        let sim = VehicleSim::with_ardusub(params, ArduSubSetup { my_gcs: 255, dvl }).expect("sim");
        let adapter = ArduSubPlant::new(setup, params.model().expect("model"));
        Self {
            inner: Lockstep::new(sim, bridge, Some(Box::new(adapter))).expect("lockstep"),
            log: Vec::new(),
            measured: Vec::new(),
            texts: Vec::new(),
        }
    }

    /// Simulated time (s).
    pub fn now(&self) -> f64 {
        self.inner.sim.now() as f64 * 1e-9
    }

    /// Runs until `t` seconds of simulated time, or until `stop` says so.
    pub fn run_until(&mut self, t: f64, mut stop: impl FnMut(&ArduSubLoop) -> bool) {
        let end = (t * 1e9) as u64;
        while self.inner.sim.now() < end {
            let measured = &mut self.measured;
            self.inner.advance(end, |_, bridge, stamp| {
                if let Some(delay) = bridge.measured_delay() {
                    measured.push((stamp.0, delay * 1e3));
                }
            });
            self.texts.extend(self.inner.take_plant_texts());
            for m in self.inner.take_gcs() {
                if let MavMessage::STATUSTEXT(s) = &m {
                    self.texts.push(super::text_of(&s.text[..]));
                }
            }
            self.log.extend(self.inner.sim.drain_log());
            if stop(self) {
                break;
            }
        }
        self.log.extend(self.inner.sim.drain_log());
    }

    /// Arms and enters GUIDED after enough samples for the delay to be measured.
    pub fn arm_guided(&mut self) {
        let t = self.now() + 2.0;
        self.run_until(t, |_| false);
        self.inner.bridge.set_mode_number(4).expect("GUIDED");
        self.inner.bridge.set_armed(true).expect("arm");
    }

    /// Distance of the vehicle from `xyz`.
    pub fn distance(&self, xyz: [f64; 3]) -> f64 {
        super::distance_of(&self.inner.sim, xyz)
    }

    /// The pilot inputs ArduSub applied: (origin µs, applied µs, injected ms, input).
    pub fn pilot(&self) -> Vec<(u64, u64, f64, [i16; 4])> {
        self.log
            .iter()
            .filter_map(|e| match e {
                LogEvent::Pilot {
                    origin_us,
                    applied_us,
                    injected_ms,
                    input,
                } => Some((*origin_us, *applied_us, *injected_ms, *input)),
                _ => None,
            })
            .collect()
    }
}
