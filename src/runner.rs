//! I/O: runs a [`Vehicle`] on its two links until shutdown. Every inbound message is handed to
//! the vehicle, and its outbox is flushed at once, so a state sample's command leaves in the
//! same wake-up as the sample arrived.

use crate::link::{Encoder, Link, LinkError};
use crate::vehicle::{Dest, Vehicle, COMPONENT_ID, PLANT_COMPONENT_ID, SYSTEM_ID};
use std::future::Future;
use std::time::Duration;
use tokio::time::{Instant, MissedTickBehavior};

/// Period of the vehicle's clock tick (streams, failsafes).
const TICK: Duration = Duration::from_millis(10);

/// Runs until `shutdown` completes or a link fails for good (a serial device that vanished).
pub async fn run(
    mut vehicle: Vehicle,
    mut gcs: Link,
    mut plant: Link,
    shutdown: impl Future<Output = ()>,
) -> Result<(), LinkError> {
    let start = Instant::now();
    let mut enc_gcs = Encoder::new(SYSTEM_ID, COMPONENT_ID);
    let mut enc_plant = Encoder::new(SYSTEM_ID, PLANT_COMPONENT_ID);
    let mut tick = tokio::time::interval(TICK);
    tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            biased;
            _ = &mut shutdown => break,
            m = plant.rx.recv() => match m {
                Ok(m) => vehicle.handle_plant(start.elapsed(), &m.header, &m.message),
                Err(e) => transient(e)?,
            },
            m = gcs.rx.recv() => match m {
                Ok(m) => vehicle.handle_gcs(start.elapsed(), &m.header, &m.message),
                Err(e) => transient(e)?,
            },
            _ = tick.tick() => vehicle.tick(start.elapsed()),
        }
        for (dest, msg) in vehicle.drain() {
            match dest {
                Dest::Gcs => gcs.tx.send_frame(&enc_gcs.encode(&msg)),
                Dest::Plant => plant.tx.send_frame(&enc_plant.encode(&msg)),
            }
        }
    }
    Ok(())
}

/// UDP errors are transient (the socket stays usable); a closed serial device is not.
fn transient(e: LinkError) -> Result<(), LinkError> {
    match e {
        LinkError::Closed(_) => Err(e),
        LinkError::Io { ref addr, .. } if addr.starts_with("serial") => Err(e),
        other => {
            tracing::warn!(cause = %other, "link error");
            Ok(())
        }
    }
}
