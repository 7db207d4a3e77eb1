//! I/O: MAVLink links over UDP, TCP or serial, with rust-mavlink's address grammar.
//!
//! `udpin:HOST:PORT` listens and answers the peers heard recently: a peer whose heartbeat
//! passed the security layer is kept, the others share a small pool ([`peers`]),
//! `udpout:HOST:PORT` sends to a fixed peer, `tcpin:HOST:PORT` serves several TCP clients,
//! `tcpout:HOST:PORT` connects (and connects again) to one ([`tcp`]), `serial:PORT:BAUD` opens
//! a serial device. Several ground-station links are routed between as ArduPilot does
//! ([`routing`]). Framing
//! and CRC checks are rust-mavlink's. A link may carry a [`Security`] layer ([`Link::secure`]):
//! MAVLink 2 signing and a ground-station allow-list, applied here so that the vehicle only
//! ever sees admitted messages and every frame sent is signed (see [`security`]).

mod codec;
pub mod peers;
pub mod routing;
pub mod security;
mod serial;
pub mod tcp;
pub mod tlog;
mod udp;

pub use codec::{Decoded, Encoder, FrameDecoder};
pub use security::{AllowList, Security, SecurityConfig, SecurityCounters, SigningKey};
pub use udp::{OnlyFrom, MAX_DATAGRAM};

use mavlink::dialects::common::MavMessage;
use mavlink::MavHeader;
use std::borrow::Cow;
use std::fmt;
use std::net::SocketAddr;
use std::str::FromStr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// A receiver that has delivered this many messages in a row without waiting lets the caller's
/// other work run once (a `select!` loop's clock tick), so a flood cannot starve it.
const FAIR_BUDGET: u32 = 32;

/// Where a link goes, parsed from rust-mavlink's address strings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkAddr {
    /// `udpin:HOST:PORT`: bind here and answer the peers that speak to us.
    UdpIn(SocketAddr),
    /// `udpout:HOST:PORT`: send to this peer from an ephemeral port.
    UdpOut(SocketAddr),
    /// `tcpin:HOST:PORT`: listen here and serve every client that connects.
    TcpIn(SocketAddr),
    /// `tcpout:HOST:PORT`: connect to this peer, and again whenever it goes.
    TcpOut(SocketAddr),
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
        "bad link address `{0}`: expected udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT, tcpout:HOST:PORT or serial:PORT:BAUD"
    )]
    BadAddress(String),
    /// Opening or using a UDP link failed; the socket stays usable (transient).
    #[error("link {addr}: {source}")]
    Io {
        /// The link.
        addr: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Opening or using a serial device failed; it does not come back by itself.
    #[error("link {addr}: {source}")]
    Device {
        /// The link.
        addr: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The link was closed (serial device gone, task ended).
    #[error("link {0} closed")]
    Closed(String),
}

impl LinkError {
    /// Whether the link is gone for good (a run on it must end), by kind: a bad address, a
    /// serial device that failed, a closed link. A UDP error is transient.
    pub fn is_fatal(&self) -> bool {
        match self {
            Self::BadAddress(_) | Self::Device { .. } | Self::Closed(_) => true,
            Self::Io { .. } => false,
        }
    }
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
            "tcpin" | "tcpout" => {
                let addr = resolve(rest).ok_or_else(bad)?;
                Ok(if scheme == "tcpin" {
                    Self::TcpIn(addr)
                } else {
                    Self::TcpOut(addr)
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
            Self::TcpIn(a) => write!(f, "tcpin:{a}"),
            Self::TcpOut(a) => write!(f, "tcpout:{a}"),
            Self::Serial { port, baud } => write!(f, "serial:{port}:{baud}"),
        }
    }
}

/// The heartbeat a ground station sends (MAV_TYPE_GCS, no autopilot, active): what the
/// bridge sends where it plays the ground station (to a stock ArduSub, in the mission runner).
pub fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(mavlink::dialects::common::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: mavlink::dialects::common::MavType::MAV_TYPE_GCS,
        autopilot: mavlink::dialects::common::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: mavlink::dialects::common::MavModeFlag::empty(),
        system_status: mavlink::dialects::common::MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Who sent a message on a link ([`LinkRx::last_sender`]): the peer an answer goes back to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Sender {
    /// The source address of its datagram (UDP) or of its connection (TCP); `None` on a serial
    /// link, which has one peer.
    pub addr: Option<SocketAddr>,
    /// A proven station (its heartbeat passed the security layer: an allowed system id, signed
    /// when signing is on), the link's configured peer (`udpout`, `tcpout`), or a serial
    /// link's one peer; else an unproven sender, whose address anyone can spoof.
    pub proven: bool,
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
    /// Frames dropped for an incompatibility flag other than "signed" ([`FrameDecoder`]).
    pub unknown_flags: AtomicU64,
    /// Datagrams dropped unread for being larger than [`MAX_DATAGRAM`].
    pub oversize_dropped: AtomicU64,
    /// Datagrams dropped unread because they came from an address the link does not take
    /// ([`Link::only_from`]).
    pub foreign_dropped: AtomicU64,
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
    security: Option<Arc<Security>>,
}

#[derive(Clone)]
enum TxKind {
    Udp(Arc<udp::UdpTx>),
    Tcp(tcp::TcpTx),
    Serial(serial::SerialTx),
}

/// Receiving half of a link.
pub struct LinkRx {
    inner: RxKind,
    security: Option<Arc<Security>>,
    since_yield: u32,
}

enum RxKind {
    Udp(udp::UdpRx),
    Tcp(tcp::TcpRx),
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
    /// Sends already-encoded frame bytes and returns the bytes handed to the socket or device
    /// (signed when signing is on), for a tlog of what went on the wire. Errors are counted,
    /// not returned: a link that cannot send right now (no peer yet, full buffer) must not stop
    /// the vehicle. With signing on, bytes that are not one MAVLink 2 frame are dropped (and
    /// counted, `None`) rather than sent unsigned.
    pub fn send_frame<'a>(&self, bytes: &'a [u8]) -> Option<Cow<'a, [u8]>> {
        let bytes = self.signed(bytes)?;
        self.send_raw(&bytes);
        Some(bytes)
    }

    /// `bytes` signed by the link's layer (unchanged without one); `None` (counted): they
    /// cannot be signed and must not go out unsigned.
    fn signed<'a>(&self, bytes: &'a [u8]) -> Option<Cow<'a, [u8]>> {
        let Some(sec) = &self.security else {
            return Some(Cow::Borrowed(bytes));
        };
        let signed = sec.outgoing(bytes);
        if signed.is_none() {
            LinkStats::add(&self.stats.send_errors, 1);
        }
        signed
    }

    /// Sends a frame another station sent, unchanged (its own signature, if any, kept; never
    /// re-signed as ours): routing between links ([`routing`]). Errors are counted.
    pub fn forward_frame(&self, frame: &[u8]) {
        self.send_raw(frame);
    }

    fn send_raw(&self, bytes: &[u8]) {
        let result = match &self.inner {
            TxKind::Udp(u) => u.send(bytes),
            TxKind::Tcp(t) => t.send(bytes),
            TxKind::Serial(s) => s.send(bytes),
        };
        self.count(result);
    }

    fn count(&self, result: std::io::Result<()>) {
        match result {
            Ok(()) => LinkStats::add(&self.stats.sent, 1),
            Err(_) => LinkStats::add(&self.stats.send_errors, 1),
        }
    }

    /// The clients connected to a TCP link (`None`: not a TCP link).
    pub fn tcp_clients(&self) -> Option<usize> {
        match &self.inner {
            TxKind::Tcp(t) => Some(t.clients()),
            _ => None,
        }
    }

    /// Like [`LinkTx::send_frame`], but to the peer `to` only (the station that asked, as
    /// ArduPilot answers on the channel a request came in on): one UDP peer, one TCP client
    /// (gone: counted as a send error). `None` (a serial link's one peer) sends as
    /// [`LinkTx::send_frame`] does.
    pub fn send_frame_to<'a>(
        &self,
        bytes: &'a [u8],
        to: Option<SocketAddr>,
    ) -> Option<Cow<'a, [u8]>> {
        let Some(to) = to else {
            return self.send_frame(bytes);
        };
        let bytes = self.signed(bytes)?;
        let result = match &self.inner {
            TxKind::Udp(u) => u.send_to_one(&bytes, to),
            TxKind::Tcp(t) => t.send_to_one(&bytes, to),
            TxKind::Serial(s) => s.send(&bytes),
        };
        self.count(result);
        Some(bytes)
    }
}

impl LinkRx {
    /// Waits for the next valid, admitted message. Garbage is skipped and counted inside;
    /// messages the security layer refuses are dropped and counted there. Cancel-safe: a
    /// message is either returned or still queued.
    pub async fn recv(&mut self) -> Result<Inbound, LinkError> {
        loop {
            if self.since_yield >= FAIR_BUDGET {
                self.since_yield = 0;
                tokio::task::yield_now().await;
            }
            let m = match &mut self.inner {
                RxKind::Udp(u) => u.recv().await?,
                RxKind::Tcp(t) => t.recv().await?,
                RxKind::Serial(s) => s.recv().await?,
            };
            self.since_yield += 1;
            match self.security.as_ref().map(|s| s.admit(&m)) {
                None | Some(security::Verdict::Admit) => {
                    if let MavMessage::HEARTBEAT(_) = &m.message {
                        match &self.inner {
                            RxKind::Udp(u) => u.prove_last(),
                            RxKind::Tcp(t) => t.prove_last(),
                            RxKind::Serial(_) => {}
                        }
                    }
                    return Ok(m);
                }
                Some(_) => continue,
            }
        }
    }
}

impl LinkRx {
    /// From now on, asks the kernel when each UDP datagram arrived (one more system call a
    /// datagram; serial links have no such stamp). See [`LinkRx::arrival`].
    pub fn stamp_arrivals(&mut self) {
        if let RxKind::Udp(u) = &mut self.inner {
            u.stamp_arrivals = true;
        }
    }

    /// Who sent the message [`LinkRx::recv`] returned last (read it before the next
    /// `recv`): its address, and whether it is proven ([`Sender::proven`]). A serial link's
    /// one peer has no address and counts as proven (nobody else is on the wire).
    pub fn last_sender(&self) -> Sender {
        match &self.inner {
            RxKind::Udp(u) => u.last_sender(),
            RxKind::Tcp(t) => t.last_sender(),
            RxKind::Serial(_) => Sender {
                addr: None,
                proven: true,
            },
        }
    }

    /// Makes the runtime this is called in the one that wakes this receiver (a UDP socket is
    /// registered with it afresh; a serial device stays with the runtime that opened it). For a
    /// link served by a thread of its own: its datagrams then never wait for the runtime of
    /// another link to notice them.
    pub fn move_to_current_runtime(&mut self) -> Result<(), LinkError> {
        match &mut self.inner {
            RxKind::Udp(u) => u.move_to_current_runtime().map_err(|source| LinkError::Io {
                addr: u.name().to_string(),
                source,
            }),
            RxKind::Tcp(_) | RxKind::Serial(_) => Ok(()),
        }
    }

    /// When the datagram that carried the message [`LinkRx::recv`] returned last arrived at the
    /// socket (kernel clock, i.e. before any wait for the task to run), if
    /// [`LinkRx::stamp_arrivals`] is on and the kernel gave a stamp.
    pub fn arrival(&self) -> Option<std::time::SystemTime> {
        match &self.inner {
            RxKind::Udp(u) => u.arrival,
            RxKind::Tcp(_) | RxKind::Serial(_) => None,
        }
    }
}

impl Link {
    /// Opens a link from its address.
    pub async fn open(addr: &LinkAddr) -> Result<Self, LinkError> {
        match addr {
            LinkAddr::UdpIn(a) => udp::open_in(*a).await,
            LinkAddr::UdpOut(a) => udp::open_out(*a).await,
            LinkAddr::TcpIn(a) => tcp::open_in(*a).await,
            LinkAddr::TcpOut(a) => Ok(tcp::open_out(*a)),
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

    /// Puts `security` on both halves: inbound messages are admitted by it, outbound frames
    /// signed by it. Call before cloning [`Link::tx`].
    pub fn secure(&mut self, security: Arc<Security>) {
        self.tx.security = Some(security.clone());
        self.rx.security = Some(security);
    }

    /// From now on takes datagrams only from `only` (a UDP link; a serial link has one peer
    /// already). For the plant link: nobody but the vehicle may speak for it.
    pub fn only_from(&mut self, only: OnlyFrom) {
        if let RxKind::Udp(u) = &mut self.rx.inner {
            u.only_from = only;
        }
    }

    /// The fixed peer of a `udpout` link, if it is one.
    pub fn fixed_peer(&self) -> Option<SocketAddr> {
        match &self.tx.inner {
            TxKind::Udp(u) => u.fixed(),
            TxKind::Tcp(_) | TxKind::Serial(_) => None,
        }
    }

    /// The security layer, if any (for its counters).
    pub fn security(&self) -> Option<&Arc<Security>> {
        self.rx.security.as_ref()
    }
}

impl LinkRx {
    fn new(inner: RxKind) -> Self {
        Self {
            inner,
            security: None,
            since_yield: 0,
        }
    }
}

impl LinkTx {
    fn new(inner: TxKind, stats: Arc<LinkStats>) -> Self {
        Self {
            inner,
            stats,
            security: None,
        }
    }
}
