//! In-process lockstep through the ArduSub adapter: the real `VehicleSim` emulating ArduSub,
//! the real ArduSub adapter and the real `Vehicle` endpoint, joined by real MAVLink frames on a
//! simulated clock (no sockets) by the bridge's own harness ([`rovbridge::lockstep::Lockstep`]).
//!
//! [`ArduSubLoop`] is a [`Loop`] with the adapter between the two ends: it dereferences to it
//! (`l.sim`, `l.bridge`, `l.bridge_to_vehicle`, `l.vehicle_to_bridge`, `l.texts`, `l.log`,
//! `l.run_until`, ...) and adds what is the adapter's.

use crate::lockstep::Loop;
use rov_sitl::ardusub::ArduSubSetup;
use rov_sitl::sim::{LogEvent, VehicleSim};
use rovbridge::ardusub::{AdapterSetup, ArduSubPlant};
use rovbridge::lockstep::Lockstep;
use rovbridge::params::Params;
use rovbridge::vehicle::{CertificateGate, Vehicle};
use rovbridge_core::ardusub::JoystickGains;

/// The loop: emulated ArduSub, adapter and bridge in the harness, and what each logged.
pub struct ArduSubLoop {
    inner: Loop,
}

impl std::ops::Deref for ArduSubLoop {
    type Target = Loop;
    fn deref(&self) -> &Loop {
        &self.inner
    }
}

impl std::ops::DerefMut for ArduSubLoop {
    fn deref_mut(&mut self) -> &mut Loop {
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
        let harness = Lockstep::new(sim, bridge, Some(Box::new(adapter))).expect("lockstep");
        Self {
            inner: Loop::with_harness(harness),
        }
    }

    /// Runs until `t` seconds of simulated time, or until `stop` says so after a sample
    /// ([`Loop::run_until`]).
    pub fn run_until(&mut self, t: f64, stop: impl FnMut(&Loop) -> bool) {
        self.inner.run_until(t, stop);
    }

    /// Arms and enters GUIDED after 2 s of samples (the adapter's handshake comes first).
    pub fn arm_guided(&mut self) {
        self.inner.arm_guided_after(2.0);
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
