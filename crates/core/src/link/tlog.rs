//! Telemetry logs in the tlog format pymavlink's tools read (`mavlogdump.py`, MAVExplorer):
//! each record is an 8-byte big-endian Unix timestamp in microseconds followed by one raw
//! MAVLink frame, as it went over the wire.
//!
//! Records are written by a thread of their own, fed through a channel, so that logging never
//! blocks the control loop on the disk.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// A tlog being written. Dropping it (or [`Tlog::close`]) flushes and closes the file.
pub struct Tlog {
    tx: Option<mpsc::Sender<(u64, Vec<u8>)>>,
    writer: Option<std::thread::JoinHandle<std::io::Result<()>>>,
}

/// How often the writer flushes while records keep coming.
const FLUSH_EVERY: Duration = Duration::from_millis(500);

impl Tlog {
    /// Creates (truncates) `path` and starts the writer thread.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let file = File::create(path)?;
        let (tx, rx) = mpsc::channel::<(u64, Vec<u8>)>();
        let writer = std::thread::Builder::new()
            .name("tlog".into())
            .spawn(move || write_loop(BufWriter::new(file), rx))?;
        Ok(Self {
            tx: Some(tx),
            writer: Some(writer),
        })
    }

    /// Logs one frame, stamped now.
    pub fn record(&self, frame: &[u8]) {
        let us = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(0);
        self.record_at(us, frame);
    }

    /// Logs one frame with an explicit Unix timestamp (µs).
    pub fn record_at(&self, unix_us: u64, frame: &[u8]) {
        if let Some(tx) = &self.tx {
            let _ = tx.send((unix_us, frame.to_vec()));
        }
    }

    /// Flushes everything recorded so far and closes the file.
    pub fn close(mut self) -> std::io::Result<()> {
        self.finish()
    }

    fn finish(&mut self) -> std::io::Result<()> {
        self.tx = None;
        match self.writer.take() {
            Some(w) => w
                .join()
                .unwrap_or_else(|_| Err(std::io::Error::other("tlog writer panicked"))),
            None => Ok(()),
        }
    }
}

impl Drop for Tlog {
    fn drop(&mut self) {
        if let Err(e) = self.finish() {
            tracing::warn!(cause = %e, "tlog");
        }
    }
}

fn write_loop(mut out: BufWriter<File>, rx: mpsc::Receiver<(u64, Vec<u8>)>) -> std::io::Result<()> {
    let mut last_flush = std::time::Instant::now();
    loop {
        match rx.recv_timeout(FLUSH_EVERY) {
            Ok((us, frame)) => {
                out.write_all(&us.to_be_bytes())?;
                out.write_all(&frame)?;
                if last_flush.elapsed() >= FLUSH_EVERY {
                    out.flush()?;
                    last_flush = std::time::Instant::now();
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                out.flush()?;
                last_flush = std::time::Instant::now();
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    out.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_are_stamp_then_frame() {
        let dir = std::env::temp_dir().join(format!("rovbridge-tlog-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.tlog");
        let log = Tlog::create(&path).unwrap();
        log.record_at(0x0102_0304_0506_0708, &[0xFD, 1, 2]);
        log.record_at(9, &[0xFE, 3]);
        log.close().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(
            bytes,
            vec![1, 2, 3, 4, 5, 6, 7, 8, 0xFD, 1, 2, 0, 0, 0, 0, 0, 0, 0, 9, 0xFE, 3]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
