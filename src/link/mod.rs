//! I/O: MAVLink links over UDP or serial, with rust-mavlink's address grammar.
//!
//! `udpin:HOST:PORT` listens and answers whoever spoke last (every peer heard recently),
//! `udpout:HOST:PORT` sends to a fixed peer, `serial:PORT:BAUD` opens a serial device. Framing,
//! CRC checks and signing are rust-mavlink's; this module only moves bytes and keeps counters.

mod codec;
mod serial;
mod udp;

pub use codec::{Decoded, Encoder, FrameDecoder};

use mavlink::dialects::common::MavMessage;
use mavlink::MavHeader;
use std::fmt;
use std::net::SocketAddr;
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Where a link goes, parsed from rust-mavlink's address strings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkAddr {
    /// `udpin:HOST:PORT`: bind here and answer the peers that speak to us.
    UdpIn(SocketAddr),
    /// `udpout:HOST:PORT`: send to this peer from an ephemeral port.
    UdpOut(SocketAddr),
    /// `serial:PORT:BAUD`.
    Serial {
        /// Device path, e.g. `/dev/ttyUSB0`.
        port: String,
        /// Baud rate.
        baud: u32,
    },
}

/// A link address that could not be parsed, or a link that failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The address string is not in the grammar.
    #[error(
        "bad link address `{0}`: expected udpin:HOST:PORT, udpout:HOST:PORT or serial:PORT:BAUD"
    )]
    BadAddress(String),
    /// Opening or using the link failed.
    #[error("link {addr}: {source}")]
    Io {
        /// The link.
        addr: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The link was closed (serial device gone, task ended).
    #[error("link {0} closed")]
    Closed(String),
}

impl FromStr for LinkAddr {
    type Err = LinkError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || LinkError::BadAddress(s.to_string());
        let (scheme, rest) = s.split_once(':').ok_or_else(bad)?;
        match scheme {
            "udpin" | "udpout" => {
                let addr = resolve(rest).ok_or_else(bad)?;
                Ok(if scheme == "udpin" {
                    Self::UdpIn(addr)
                } else {
                    Self::UdpOut(addr)
                })
            }
            "serial" => {
                let (port, baud) = rest.rsplit_once(':').ok_or_else(bad)?;
                let baud = baud.parse().map_err(|_| bad())?;
                if port.is_empty() || baud == 0 {
                    return Err(bad());
                }
                Ok(Self::Serial {
                    port: port.to_string(),
                    baud,
                })
            }
            _ => Err(bad()),
        }
    }
}

fn resolve(host_port: &str) -> Option<SocketAddr> {
    use std::net::ToSocketAddrs;
    let host_port = host_port.replace("localhost:", "127.0.0.1:");
    host_port.to_socket_addrs().ok()?.next()
}

impl fmt::Display for LinkAddr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UdpIn(a) => write!(f, "udpin:{a}"),
            Self::UdpOut(a) => write!(f, "udpout:{a}"),
            Self::Serial { port, baud } => write!(f, "serial:{port}:{baud}"),
        }
    }
}

/// A message received on a link.
#[derive(Debug, Clone)]
pub struct Inbound {
    /// Sender and sequence.
    pub header: MavHeader,
    /// The decoded message.
    pub message: MavMessage,
    /// The frame as it arrived (for logs and signature checks).
    pub frame: Vec<u8>,
}

/// Counters a link keeps; shared with whoever reports them.
#[derive(Debug, Default)]
pub struct LinkStats {
    /// Frames decoded and delivered.
    pub received: AtomicU64,
    /// Frames sent.
    pub sent: AtomicU64,
    /// Bytes that were not part of any valid frame (garbage, bad CRC, unknown ids).
    pub bytes_dropped: AtomicU64,
    /// Frames whose CRC was valid but whose payload did not parse.
    pub parse_errors: AtomicU64,
    /// Sends that failed (peer unknown, buffer full, device error).
    pub send_errors: AtomicU64,
}

impl LinkStats {
    pub(crate) fn add(counter: &AtomicU64, n: u64) {
        counter.fetch_add(n, Ordering::Relaxed);
    }

    /// A snapshot of one counter.
    pub fn get(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }
}

/// Sending half of a link: cheap to clone, safe to share between tasks.
#[derive(Clone)]
pub struct LinkTx {
    inner: TxKind,
    stats: Arc<LinkStats>,
}

#[derive(Clone)]
enum TxKind {
    Udp(Arc<udp::UdpTx>),
    Serial(serial::SerialTx),
}

/// Receiving half of a link.
pub struct LinkRx {
    inner: RxKind,
}

enum RxKind {
    Udp(udp::UdpRx),
    Serial(serial::SerialRx),
}

/// The two halves of an open link, its counters and where it is bound.
pub struct Link {
    /// Sending half.
    pub tx: LinkTx,
    /// Receiving half.
    pub rx: LinkRx,
    /// Counters.
    pub stats: Arc<LinkStats>,
    /// The local address (UDP) or device (serial), for logs and tests.
    pub local: String,
}

impl LinkTx {
    /// Sends already-encoded frame bytes. Errors are counted, not returned: a link that cannot
    /// send right now (no peer yet, full buffer) must not stop the vehicle.
    pub fn send_frame(&self, bytes: &[u8]) {
        let result = match &self.inner {
            TxKind::Udp(u) => u.send(bytes),
            TxKind::Serial(s) => s.send(bytes),
        };
        match result {
            Ok(()) => LinkStats::add(&self.stats.sent, 1),
            Err(_) => LinkStats::add(&self.stats.send_errors, 1),
        }
    }
}

impl LinkRx {
    /// Waits for the next valid message. Garbage is skipped and counted inside.
    pub async fn recv(&mut self) -> Result<Inbound, LinkError> {
        match &mut self.inner {
            RxKind::Udp(u) => u.recv().await,
            RxKind::Serial(s) => s.recv().await,
        }
    }
}

impl Link {
    /// Opens a link from its address.
    pub async fn open(addr: &LinkAddr) -> Result<Self, LinkError> {
        match addr {
            LinkAddr::UdpIn(a) => udp::open_in(*a).await,
            LinkAddr::UdpOut(a) => udp::open_out(*a).await,
            LinkAddr::Serial { port, baud } => serial::open(port, *baud),
        }
    }

    /// Wraps an open serial stream (a device, or one end of a pseudo-terminal pair in tests).
    pub fn from_serial_stream(stream: tokio_serial::SerialStream, name: String) -> Self {
        serial::from_stream(stream, name)
    }

    /// Wraps an already-bound UDP socket: answers whoever speaks to it (`udpin` behaviour), and
    /// also sends to `peer` if given (`udpout` behaviour).
    pub fn from_udp_socket(socket: tokio::net::UdpSocket, peer: Option<SocketAddr>) -> Self {
        udp::from_socket(socket, peer)
    }
}
