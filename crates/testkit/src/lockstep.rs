//! In-process lockstep: the real `rov_sitl::sim::VehicleSim` and the real `Vehicle` endpoint,
//! joined through real MAVLink frames on a simulated clock by the bridge's own harness
//! ([`rovbridge::lockstep::Lockstep`], which the mission runner steps too). No sockets: the
//! bridge's clock is the simulated one, so runs are exact and repeatable. What the vehicle
//! delivers at one instant is handed over together and answered by one control step.
//!
//! [`Loop`] dereferences to the harness (`l.sim`, `l.bridge`) and keeps what each side logged;
//! [`crate::ardusub_loop::ArduSubLoop`] is one with the ArduSub adapter between them.

use mavlink::dialects::common::MavMessage;
use rov_sitl::sim::{LogEvent, VehicleSim};
use rovbridge::lockstep::Lockstep;
use rovbridge::params::Params;
use rovbridge::vehicle::{CertificateGate, Vehicle};

/// The loop: the harness, and what each side logged.
pub struct Loop {
    inner: Lockstep,
    /// Everything the vehicle side logged.
    pub log: Vec<LogEvent>,
    /// (sample stamp µs, bridge's measured delay ms) after each sample.
    pub measured: Vec<(u64, f64)>,
    /// STATUSTEXTs the bridge sent to the ground station, and what a plant adapter said.
    pub texts: Vec<String>,
    /// NAMED_VALUE_FLOATs the bridge sent to the ground station: (name, value).
    pub named: Vec<(String, f32)>,
}

impl std::ops::Deref for Loop {
    type Target = Lockstep;
    fn deref(&self) -> &Lockstep {
        &self.inner
    }
}

impl std::ops::DerefMut for Loop {
    fn deref_mut(&mut self) -> &mut Lockstep {
        &mut self.inner
    }
}

impl Loop {
    /// Builds both ends from `params`; the certificate is solved (or loaded) like at start-up.
    pub fn new(params: &Params) -> Self {
        let gate = CertificateGate::for_params(params, &super::default_params());
        let sim = VehicleSim::new(params).expect("sim");
        let bridge = Vehicle::new(params.clone(), Box::new(gate)).expect("vehicle");
        Self::with_harness(Lockstep::new(sim, bridge, None).expect("lockstep"))
    }

    /// A loop on a harness built elsewhere (with a plant adapter, say).
    pub fn with_harness(inner: Lockstep) -> Self {
        Self {
            inner,
            log: Vec::new(),
            measured: Vec::new(),
            texts: Vec::new(),
            named: Vec::new(),
        }
    }

    /// Simulated time (s).
    pub fn now(&self) -> f64 {
        self.inner.sim.now() as f64 * 1e-9
    }

    /// Runs until `t` seconds of simulated time, or until `stop` says so after a sample.
    pub fn run_until(&mut self, t: f64, mut stop: impl FnMut(&Loop) -> bool) {
        let end = (t * 1e9) as u64;
        while self.inner.sim.now() < end {
            let measured = &mut self.measured;
            // The echo in each sample's datagram describes the command in force when the
            // sample was taken.
            self.inner.advance(end, |_, bridge, stamp| {
                if let Some(delay) = bridge.measured_delay() {
                    measured.push((stamp.0, delay * 1e3));
                }
            });
            self.collect();
            self.log.extend(self.inner.sim.drain_log());
            if stop(self) {
                break;
            }
        }
        self.log.extend(self.inner.sim.drain_log());
    }

    /// Keeps the STATUSTEXTs and NAMED_VALUE_FLOATs the bridge said, and the adapter's texts.
    fn collect(&mut self) {
        self.texts.extend(self.inner.take_plant_texts());
        for m in self.inner.take_gcs() {
            match &m {
                MavMessage::STATUSTEXT(s) => self.texts.push(super::text_of(&s.text[..])),
                MavMessage::NAMED_VALUE_FLOAT(n) => {
                    self.named.push((super::text_of(&n.name[..]), n.value));
                }
                _ => {}
            }
        }
    }

    /// Arms and enters GUIDED, after enough samples for the delay to be measured (1 s).
    pub fn arm_guided(&mut self) {
        self.arm_guided_after(1.0);
    }

    /// Arms and enters GUIDED after `secs` of samples.
    pub fn arm_guided_after(&mut self, secs: f64) {
        let t = self.now() + secs;
        self.run_until(t, |_| false);
        self.inner.bridge.set_mode_number(4).expect("GUIDED");
        self.inner.bridge.set_armed(true).expect("arm");
    }

    /// Distance of the vehicle from `xyz`.
    pub fn distance(&self, xyz: [f64; 3]) -> f64 {
        super::distance_of(&self.inner.sim, xyz)
    }

    /// The applied-command events of the vehicle log: (origin µs, applied µs, injected ms).
    pub fn applied(&self) -> Vec<(u64, u64, f64)> {
        self.log
            .iter()
            .filter_map(|e| match e {
                LogEvent::Apply {
                    origin_us,
                    applied_us,
                    injected_ms,
                    ..
                } => Some((*origin_us, *applied_us, *injected_ms)),
                _ => None,
            })
            .collect()
    }
}
