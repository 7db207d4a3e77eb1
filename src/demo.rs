//! I/O: the demo ground station behind `rovbridge sim --demo`. It speaks MAVLink to the bridge
//! over a real loopback UDP link exactly as pymavlink or QGroundControl would: waits for the
//! heartbeat, a healthy vehicle and a measured link delay, switches to GUIDED, arms, sends one position target and
//! reports the distance until the vehicle arrives.
//!
//! Its clock is the vehicle's, as ArduPilot's autotest times its waits by the vehicle's
//! `time_boot_ms` (`get_sim_time`): the timeout, the progress lines and the times it reports are
//! simulated seconds, so that a sped-up or lockstep run takes the same simulated time as a real
//! time one. Only a vehicle that falls silent for [`SILENCE`] of wall time ends it on the wall
//! clock.

use crate::link::{Encoder, Link};
use mavlink::dialects::common::*;
use std::time::Duration;

/// The demo target: NED position (m) and yaw (deg).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemoTarget {
    /// x, y, z (m, NED).
    pub xyz: [f32; 3],
    /// Heading (degrees).
    pub yaw_deg: f32,
}

impl std::str::FromStr for DemoTarget {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let v: Vec<f32> = s
            .split(',')
            .map(|x| x.trim().parse::<f32>().map_err(|e| format!("{x:?}: {e}")))
            .collect::<Result<_, _>>()?;
        match v[..] {
            [x, y, z, yaw] if v.iter().all(|a| a.is_finite()) => Ok(Self {
                xyz: [x, y, z],
                yaw_deg: yaw,
            }),
            _ => Err("expected X,Y,Z,YAW_DEG (m, m, m, degrees)".into()),
        }
    }
}

/// The longest the vehicle may say nothing (wall time) before the demo gives up on it.
pub const SILENCE: Duration = Duration::from_secs(10);

/// What the demo measured, in the vehicle's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arrival {
    /// When the target was sent (s of time_boot_ms).
    pub target_sent_s: f64,
    /// When the vehicle was within the tolerance (s of time_boot_ms).
    pub arrived_s: f64,
    /// Its distance then (m).
    pub distance: f32,
}

/// Flies `target` through `link` (the ground-station side of a loopback link to the bridge).
/// Returns when the vehicle is within `tolerance` m, or fails with the reason; `timeout` is in
/// the vehicle's (simulated) seconds.
pub async fn fly(
    mut link: Link,
    target: DemoTarget,
    tolerance: f32,
    timeout: Duration,
) -> anyhow::Result<Arrival> {
    let mut enc = Encoder::new(255, 190);
    let mut clock = VehicleTime::default();
    let deadline = timeout;
    let mut send = |link: &Link, m: MavMessage| {
        link.tx.send_frame(&enc.encode(&m));
    };
    // 1. A healthy vehicle with a position, whose link delay and its rate are measured (the
    //    certificate cannot decide a target before).
    let (mut healthy, mut positioned, mut measured) = (false, false, false);
    while !(healthy && positioned && measured) {
        match next(&mut link, &mut clock, deadline).await? {
            MavMessage::HEARTBEAT(h) => healthy = h.system_status != MavState::MAV_STATE_CRITICAL,
            MavMessage::LOCAL_POSITION_NED(_) => positioned = true,
            MavMessage::NAMED_VALUE_FLOAT(n) => {
                measured |= n.name.to_str().is_ok_and(|s| s == "DELAY_RATE")
            }
            _ => {}
        }
    }
    // 2. GUIDED, armed.
    for (command, p1, p2) in [
        (MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 4.0),
        (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
    ] {
        send(
            &link,
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: p1,
                param2: p2,
                command,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }),
        );
        loop {
            if let MavMessage::COMMAND_ACK(a) = next(&mut link, &mut clock, deadline).await? {
                if a.command == command {
                    anyhow::ensure!(
                        a.result == MavResult::MAV_RESULT_ACCEPTED,
                        "{command:?} refused: {:?}",
                        a.result
                    );
                    break;
                }
            }
        }
    }
    let target_sent_s = clock.secs();
    println!(
        "demo: GUIDED and armed at t={target_sent_s:.3} s; target {:?} yaw {} deg",
        target.xyz, target.yaw_deg
    );
    // 3. The target, then the distance until arrival.
    send(
        &link,
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: target.xyz[0],
            y: target.xyz[1],
            z: target.xyz[2],
            yaw: target.yaw_deg.to_radians(),
            type_mask: PositionTargetTypemask::from_bits_truncate(0x09F8),
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    );
    let mut last: Option<f64> = None;
    loop {
        match next(&mut link, &mut clock, deadline).await? {
            MavMessage::STATUSTEXT(s) => {
                let text = String::from_utf8_lossy(&s.text[..])
                    .trim_end_matches('\0')
                    .to_string();
                println!("vehicle: {text}");
                anyhow::ensure!(!text.contains("refused"), "target refused: {text}");
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                let d = ((p.x - target.xyz[0]).powi(2)
                    + (p.y - target.xyz[1]).powi(2)
                    + (p.z - target.xyz[2]).powi(2))
                .sqrt();
                let t = clock.secs();
                if last.is_none_or(|l| t - l >= 0.5) {
                    println!("demo: distance {d:.3} m at t={t:.3} s");
                    last = Some(t);
                }
                if d < tolerance {
                    println!(
                        "demo: arrived, distance {d:.3} m at t={t:.3} s simulated, {:.3} s after the target",
                        t - target_sent_s
                    );
                    return Ok(Arrival {
                        target_sent_s,
                        arrived_s: t,
                        distance: d,
                    });
                }
            }
            _ => {}
        }
    }
}

/// The vehicle's clock as its messages tell it: the newest time_boot_ms seen.
#[derive(Debug, Default)]
struct VehicleTime {
    boot_ms: u32,
}

impl VehicleTime {
    fn observe(&mut self, msg: &MavMessage) {
        let ms = match msg {
            MavMessage::LOCAL_POSITION_NED(m) => m.time_boot_ms,
            MavMessage::ATTITUDE(m) => m.time_boot_ms,
            MavMessage::SYSTEM_TIME(m) => m.time_boot_ms,
            MavMessage::NAMED_VALUE_FLOAT(m) => m.time_boot_ms,
            MavMessage::GLOBAL_POSITION_INT(m) => m.time_boot_ms,
            _ => return,
        };
        self.boot_ms = self.boot_ms.max(ms);
    }

    fn secs(&self) -> f64 {
        f64::from(self.boot_ms) * 1e-3
    }
}

/// The vehicle's next message; fails once the vehicle's clock passes `deadline` or the vehicle
/// is silent for [`SILENCE`].
async fn next(
    link: &mut Link,
    clock: &mut VehicleTime,
    deadline: Duration,
) -> anyhow::Result<MavMessage> {
    loop {
        anyhow::ensure!(
            clock.secs() <= deadline.as_secs_f64(),
            "demo timed out after {:.0} s of vehicle time",
            deadline.as_secs_f64()
        );
        let m = tokio::time::timeout(SILENCE, link.rx.recv())
            .await
            .map_err(|_| {
                anyhow::anyhow!("demo: the vehicle said nothing for {} s", SILENCE.as_secs())
            })??;
        if m.header.system_id == 1 {
            clock.observe(&m.message);
            return Ok(m.message);
        }
    }
}
