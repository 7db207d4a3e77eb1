//! The bridge's clock: what the runner hands the vehicle as `now` (time_boot_ms, TIMESYNC,
//! stream schedules, failsafe timers, mission timers, the delay monitor's windows).
//!
//! `rovbridge run` uses the monotonic wall clock from the start of the run. `rovbridge sim` in
//! real time or sped up uses the simulated vehicle's clock, as ArduPilot's SITL does (every clock
//! it shows is simulated time): the state stamps the simulator puts in each ODOMETRY are its
//! clock, and between two samples the clock runs on at the simulator's pace, `speedup` times the
//! wall clock. The clock only moves forward: a sample that arrives late (link delay, reordering)
//! leaves it where it is, a newer one moves it up to its stamp.
//!
//! `rovbridge sim --lockstep` is on the simulated clock too, and only on it ([`BridgeClock::Lockstep`]):
//! the newest state stamp, standing still between samples as the simulator does while it waits
//! for the bridge's command, so that every timer of the bridge falls on the same sample in every
//! run. A ground station on the wall clock follows it because the simulator is paced: `rov-sitl
//! --lockstep --speedup N` never runs ahead of N times the wall clock (`rovbridge sim` passes its
//! `--speedup`, default 1), as ArduPilot's SITL runs lockstep with its physics waiting on the
//! autopilot and `--speedup` capping it. The in-process mission runner (`rovbridge sim --lockstep
//! --mission`) puts its ground station on the simulated clock as well and runs unpaced.
//!
//! [`SimClock`] is pure (the wall instant is passed in), so it is tested without sleeping.

use mavlink::dialects::common::MavMessage;
use std::time::Duration;
use tokio::time::Instant;

/// The simulated vehicle's clock as the bridge follows it.
#[derive(Debug, Clone)]
pub struct SimClock {
    /// Simulated seconds per wall second (> 0), as `rov-sitl --speedup`.
    speedup: f64,
    /// Simulated time at a wall instant (zero at the start until the first sample).
    anchor: (Duration, Instant),
}

impl SimClock {
    /// A clock at zero at `start`, running at `speedup` until the first stamp.
    pub fn new(speedup: f64, start: Instant) -> Self {
        Self {
            speedup,
            anchor: (Duration::ZERO, start),
        }
    }

    /// Simulated time at the wall instant `wall`.
    pub fn now_at(&self, wall: Instant) -> Duration {
        let (sim, at) = self.anchor;
        sim + Duration::from_secs_f64(
            wall.saturating_duration_since(at).as_secs_f64() * self.speedup,
        )
    }

    /// A state sample stamped `stamp` (the vehicle's clock) arrived at `wall`: the clock moves up
    /// to the stamp if it is behind it.
    pub fn observe_stamp(&mut self, stamp: Duration, wall: Instant) {
        if stamp > self.now_at(wall) {
            self.anchor = (stamp, wall);
        }
    }
}

/// Which clock a run's vehicle is on ([`BridgeClock::start`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ClockSource {
    /// The monotonic wall clock (`rovbridge run`).
    Wall,
    /// The simulator's, running at this speed-up between its state stamps (`rovbridge sim`).
    Simulated(f64),
    /// The simulator's in lockstep: the newest state stamp (`rovbridge sim --lockstep`).
    Lockstep,
}

/// The clock a run's vehicle is given.
#[derive(Debug, Clone)]
pub enum BridgeClock {
    /// Monotonic wall time since this instant (`rovbridge run`).
    Wall(Instant),
    /// The simulated vehicle's clock (`rovbridge sim`).
    Simulated(SimClock),
    /// The simulated vehicle's clock in lockstep: the newest stamp seen, standing still between
    /// samples (`rovbridge sim --lockstep`). No wall time enters it.
    Lockstep(Duration),
}

impl BridgeClock {
    /// The clock of `source`, at zero now.
    pub fn start(source: ClockSource) -> Self {
        match source {
            ClockSource::Wall => Self::Wall(Instant::now()),
            ClockSource::Simulated(speedup) => {
                Self::Simulated(SimClock::new(speedup, Instant::now()))
            }
            ClockSource::Lockstep => Self::Lockstep(Duration::ZERO),
        }
    }

    /// The time to hand the vehicle now.
    pub fn now(&self) -> Duration {
        match self {
            Self::Wall(start) => start.elapsed(),
            Self::Simulated(c) => c.now_at(Instant::now()),
            Self::Lockstep(t) => *t,
        }
    }

    /// A message from the plant: a state sample's stamp moves a simulated clock (the contract's
    /// ODOMETRY, or ArduSub's ATTITUDE, whose time_boot_ms is the vehicle's clock).
    pub fn observe_plant(&mut self, msg: &MavMessage) {
        let stamp = match msg {
            MavMessage::ODOMETRY(o) => Duration::from_micros(o.time_usec),
            MavMessage::ATTITUDE(a) => Duration::from_millis(u64::from(a.time_boot_ms)),
            _ => return,
        };
        match self {
            Self::Wall(_) => {}
            Self::Simulated(c) => c.observe_stamp(stamp, Instant::now()),
            Self::Lockstep(t) => *t = (*t).max(stamp),
        }
    }

    /// Whether the vehicle's clock is the simulator's: the runner then also ticks the vehicle
    /// after each control step, so that streams and timers follow the samples (at a large
    /// speed-up several samples pass between two wall-clock ticks).
    pub fn is_simulated(&self) -> bool {
        !matches!(self, Self::Wall(_))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: fn(f64) -> Duration = Duration::from_secs_f64;

    #[test]
    fn real_time_runs_at_the_speedup_and_follows_stamps_forward_only() {
        let t0 = Instant::now();
        let mut c = SimClock::new(4.0, t0);
        assert_eq!(c.now_at(t0 + S(0.5)), S(2.0));
        // A stamp ahead of the clock moves it there.
        c.observe_stamp(S(3.0), t0 + S(0.5));
        assert_eq!(c.now_at(t0 + S(0.5)), S(3.0));
        assert_eq!(c.now_at(t0 + S(1.0)), S(5.0));
        // A late (older) stamp leaves it alone.
        c.observe_stamp(S(4.0), t0 + S(1.0));
        assert_eq!(c.now_at(t0 + S(1.0)), S(5.0));
    }

    fn odometry(stamp_us: u64) -> MavMessage {
        MavMessage::ODOMETRY(mavlink::dialects::common::ODOMETRY_DATA {
            time_usec: stamp_us,
            ..Default::default()
        })
    }

    #[test]
    fn lockstep_is_the_newest_stamp_and_stands_still_between_samples() {
        let mut c = BridgeClock::start(ClockSource::Lockstep);
        assert_eq!(c.now(), Duration::ZERO);
        c.observe_plant(&odometry(20_000));
        assert_eq!(c.now(), S(0.02));
        // No wall time enters it.
        std::thread::sleep(Duration::from_millis(5));
        assert_eq!(c.now(), S(0.02));
        // A late sample leaves it; ArduSub's ATTITUDE moves it.
        c.observe_plant(&odometry(10_000));
        assert_eq!(c.now(), S(0.02));
        c.observe_plant(&MavMessage::ATTITUDE(
            mavlink::dialects::common::ATTITUDE_DATA {
                time_boot_ms: 40,
                ..Default::default()
            },
        ));
        assert_eq!(c.now(), S(0.04));
        assert!(c.is_simulated());
    }
}
