//! Serial transport (tokio-serial): a byte stream decoded by rust-mavlink's incremental reader.

use super::codec::{decode_raw, is_standard, raw_frame};
use super::{Inbound, Link, LinkError, LinkRx, LinkStats, LinkTx, RxKind, TxKind};
use mavlink::dialects::common::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::AsyncMavlinkReader;
use std::sync::Arc;
use tokio::io::{AsyncWriteExt, ReadHalf, WriteHalf};
use tokio::sync::mpsc;
use tokio_serial::{SerialPortBuilderExt, SerialStream};

/// Frames waiting to be written; a full queue drops (and counts) rather than blocking the loop.
const WRITE_QUEUE: usize = 256;

/// Sending side: frames go through a bounded queue to a writer task.
#[derive(Clone)]
pub(crate) struct SerialTx {
    queue: mpsc::Sender<Vec<u8>>,
}

impl SerialTx {
    pub(crate) fn send(&self, bytes: &[u8]) -> std::io::Result<()> {
        self.queue
            .try_send(bytes.to_vec())
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::WouldBlock, e.to_string()))
    }
}

/// Receiving side: rust-mavlink's incremental reader (keeps partial frames, cancel-safe).
pub(crate) struct SerialRx {
    reader: AsyncMavlinkReader<ReadHalf<SerialStream>>,
    stats: Arc<LinkStats>,
    name: String,
}

impl SerialRx {
    pub(crate) async fn recv(&mut self) -> Result<Inbound, LinkError> {
        loop {
            match self.reader.read_any_raw_message::<MavMessage>().await {
                Ok(raw) if !is_standard(&raw) => LinkStats::add(&self.stats.unknown_flags, 1),
                Ok(raw) => {
                    let frame = raw_frame(&raw).to_vec();
                    match decode_raw(&raw, frame) {
                        Some(d) => {
                            LinkStats::add(&self.stats.received, 1);
                            return Ok(d.inbound);
                        }
                        None => LinkStats::add(&self.stats.parse_errors, 1),
                    }
                }
                Err(MessageReadError::Parse(_)) => LinkStats::add(&self.stats.parse_errors, 1),
                Err(MessageReadError::Io(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                    return Err(LinkError::Closed(self.name.clone()))
                }
                Err(MessageReadError::Io(source)) => {
                    return Err(LinkError::Device {
                        addr: self.name.clone(),
                        source,
                    })
                }
            }
        }
    }
}

pub(super) fn open(port: &str, baud: u32) -> Result<Link, LinkError> {
    let name = format!("serial:{port}:{baud}");
    let stream = tokio_serial::new(port, baud)
        .open_native_async()
        .map_err(|e| LinkError::Device {
            addr: name.clone(),
            source: std::io::Error::other(e.to_string()),
        })?;
    Ok(from_stream(stream, name))
}

/// Wraps an open serial stream (a real device or one end of a pseudo-terminal pair).
pub(crate) fn from_stream(stream: SerialStream, name: String) -> Link {
    let (reader, writer) = tokio::io::split(stream);
    let (queue, rx_queue) = mpsc::channel(WRITE_QUEUE);
    let stats = Arc::new(LinkStats::default());
    tokio::spawn(write_task(writer, rx_queue, stats.clone()));
    Link {
        tx: LinkTx::new(TxKind::Serial(SerialTx { queue }), stats.clone()),
        rx: LinkRx::new(RxKind::Serial(SerialRx {
            reader: AsyncMavlinkReader::new(reader),
            stats: stats.clone(),
            name: name.clone(),
        })),
        stats,
        local: name,
    }
}

async fn write_task(
    mut writer: WriteHalf<SerialStream>,
    mut queue: mpsc::Receiver<Vec<u8>>,
    stats: Arc<LinkStats>,
) {
    while let Some(frame) = queue.recv().await {
        if writer.write_all(&frame).await.is_err() {
            LinkStats::add(&stats.send_errors, 1);
        }
    }
}
