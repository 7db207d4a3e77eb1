//! UDP transport: one socket, datagrams decoded with [`FrameDecoder`](super::FrameDecoder),
//! answering the peers of [`Peers`] (proven stations kept, unproven senders in a small pool).

use super::peers::Peers;
use super::{FrameDecoder, Inbound, Link, LinkError, LinkRx, LinkStats, LinkTx, RxKind, TxKind};
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tokio::net::UdpSocket;

/// The largest datagram taken (bytes): 14 MAVLink 2 frames of the largest size. A larger one is
/// dropped unread and counted ([`LinkStats::oversize_dropped`]).
pub const MAX_DATAGRAM: usize = 4096;

/// After this many datagrams, or [`FAIR_BYTES`] bytes, read without a message to deliver, the
/// receiver lets the caller's other work run once: garbage costs the caller its turn only so
/// often, however fast it comes.
const FAIR_DATAGRAMS: u32 = 16;
/// See [`FAIR_DATAGRAMS`].
const FAIR_BYTES: usize = 16 * 1024;

/// The peer list, shared by both halves.
type SharedPeers = Arc<Mutex<Peers>>;

fn lock(peers: &SharedPeers) -> MutexGuard<'_, Peers> {
    // No code holding this lock can panic; recover anyway.
    peers.lock().unwrap_or_else(|e| e.into_inner())
}

/// Sending side: a fixed peer (`udpout`) and/or the peers heard recently (`udpin`).
pub(crate) struct UdpTx {
    socket: Arc<UdpSocket>,
    /// A duplicate of the socket's descriptor for sending: a non-blocking std send fails only
    /// when the kernel buffer is really full, whereas tokio's `try_send_to` also fails on a
    /// fresh socket whose writability the reactor has not reported yet.
    sender: Option<std::net::UdpSocket>,
    fixed: Option<SocketAddr>,
    peers: SharedPeers,
}

impl UdpTx {
    /// The fixed peer (`udpout`), if any.
    pub(crate) fn fixed(&self) -> Option<SocketAddr> {
        self.fixed
    }

    /// Sends to `to` only (the station that asked).
    pub(crate) fn send_to_one(&self, bytes: &[u8], to: SocketAddr) -> std::io::Result<()> {
        match &self.sender {
            Some(s) => s.send_to(bytes, to).map(|_| ()),
            None => self.socket.try_send_to(bytes, to).map(|_| ()),
        }
    }

    /// Sends to every peer; one peer that cannot take it (a full buffer, an ICMP error) does
    /// not keep the others from getting it. The first error is returned.
    pub(crate) fn send(&self, bytes: &[u8]) -> std::io::Result<()> {
        let mut any = false;
        let mut first_err = None;
        let mut send_to = |peer| {
            any = true;
            let result = match &self.sender {
                Some(s) => s.send_to(bytes, peer).map(|_| ()),
                None => self.socket.try_send_to(bytes, peer).map(|_| ()),
            };
            if let Err(e) = result {
                first_err.get_or_insert(e);
            }
        };
        if let Some(peer) = self.fixed {
            send_to(peer);
        }
        let peers: Vec<SocketAddr> = lock(&self.peers)
            .all()
            .filter(|p| Some(*p) != self.fixed)
            .collect();
        for peer in peers {
            send_to(peer);
        }
        match (first_err, any) {
            (Some(e), _) => Err(e),
            (None, true) => Ok(()),
            (None, false) => Err(std::io::Error::new(
                std::io::ErrorKind::NotConnected,
                "no peer yet",
            )),
        }
    }
}

/// Receiving side: one datagram at a time, frames queued in order.
pub(crate) struct UdpRx {
    socket: Arc<UdpSocket>,
    peers: SharedPeers,
    decoder: FrameDecoder,
    /// Frames waiting, with the address their datagram came from.
    queue: VecDeque<(Inbound, SocketAddr)>,
    /// Where the datagram of the message returned last came from.
    last_from: Option<SocketAddr>,
    /// The link's configured peer (`udpout`), trusted like a proven one.
    fixed: Option<SocketAddr>,
    stats: Arc<LinkStats>,
    name: String,
    buf: Vec<u8>,
    /// Whether to ask the kernel when each datagram arrived ([`LinkRx::stamp_arrivals`]).
    pub(crate) stamp_arrivals: bool,
    /// When the datagram the queued messages came from arrived (kernel clock), if asked for.
    pub(crate) arrival: Option<SystemTime>,
    /// Whose datagrams are taken ([`OnlyFrom`]).
    pub(crate) only_from: OnlyFrom,
}

/// Whose datagrams a UDP link takes; the others are dropped unread and counted
/// ([`LinkStats::foreign_dropped`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnlyFrom {
    /// Anyone's (a ground-station link).
    Anyone,
    /// Only this address's (the configured vehicle, or the bridge of a simulator).
    Addr(SocketAddr),
    /// Only the address of the first datagram, from then on (a vehicle whose address is not
    /// configured: trust on first use).
    FirstHeard,
}

impl UdpRx {
    pub(crate) async fn recv(&mut self) -> Result<Inbound, LinkError> {
        let (mut datagrams, mut bytes) = (0u32, 0usize);
        loop {
            if datagrams >= FAIR_DATAGRAMS || bytes >= FAIR_BYTES {
                (datagrams, bytes) = (0, 0);
                tokio::task::yield_now().await;
            }
            if let Some((m, from)) = self.queue.pop_front() {
                LinkStats::add(&self.stats.received, 1);
                self.last_from = Some(from);
                return Ok(m);
            }
            let (n, from) = match self.socket.recv_from(&mut self.buf).await {
                Ok(x) => x,
                // ICMP port unreachable from a peer that went away: transient, keep listening.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => continue,
                Err(source) => {
                    return Err(LinkError::Io {
                        addr: self.name.clone(),
                        source,
                    })
                }
            };
            datagrams += 1;
            bytes += n;
            if n > MAX_DATAGRAM {
                LinkStats::add(&self.stats.oversize_dropped, 1);
                continue;
            }
            match self.only_from {
                OnlyFrom::Addr(a) if a != from => {
                    LinkStats::add(&self.stats.foreign_dropped, 1);
                    continue;
                }
                OnlyFrom::FirstHeard => {
                    tracing::info!(link = %self.name, %from, "taking datagrams only from here on");
                    self.only_from = OnlyFrom::Addr(from);
                }
                _ => {}
            }
            lock(&self.peers).heard(from, Instant::now());
            if self.stamp_arrivals {
                self.arrival = kernel_arrival(&self.socket);
            }
            let d = &self.decoder;
            let before = (d.bytes_dropped, d.parse_errors, d.unknown_flags);
            let frames = self.decoder.decode_datagram(&self.buf[..n]);
            let d = &self.decoder;
            LinkStats::add(&self.stats.bytes_dropped, d.bytes_dropped - before.0);
            LinkStats::add(&self.stats.parse_errors, d.parse_errors - before.1);
            LinkStats::add(&self.stats.unknown_flags, d.unknown_flags - before.2);
            self.queue
                .extend(frames.into_iter().map(|d| (d.inbound, from)));
        }
    }

    /// The link's name, for errors.
    pub(crate) fn name(&self) -> &str {
        &self.name
    }

    /// Registers the socket with the runtime this is called in (a duplicate of its descriptor:
    /// the sending half keeps its own), so that its readiness wakes that runtime's thread
    /// directly instead of passing through the runtime that opened it.
    pub(crate) fn move_to_current_runtime(&mut self) -> std::io::Result<()> {
        use std::os::fd::AsFd;
        let dup = std::net::UdpSocket::from(self.socket.as_fd().try_clone_to_owned()?);
        dup.set_nonblocking(true)?;
        self.socket = Arc::new(UdpSocket::from_std(dup)?);
        Ok(())
    }

    /// Who sent the message returned last: proven if it is the configured peer or a proven
    /// peer ([`Peers`]).
    pub(crate) fn last_sender(&self) -> super::Sender {
        super::Sender {
            addr: self.last_from,
            proven: self
                .last_from
                .is_some_and(|a| Some(a) == self.fixed || lock(&self.peers).is_proven(a)),
        }
    }

    /// The sender of the message returned last proved itself (an admitted heartbeat).
    pub(crate) fn prove_last(&self) {
        if let Some(from) = self.last_from {
            lock(&self.peers).prove(from, Instant::now());
        }
    }
}

/// When the kernel received the last datagram read from `socket` (`SIOCGSTAMPNS`, the
/// realtime clock); `None` where that is not available. The first call only turns the kernel's
/// stamping on, so the first datagram has no stamp.
#[cfg(target_os = "linux")]
fn kernel_arrival(socket: &UdpSocket) -> Option<SystemTime> {
    use std::os::fd::AsRawFd;
    /// `SIOCGSTAMPNS` (`SIOCGSTAMPNS_OLD` in linux/sockios.h), a `struct timespec` with the
    /// native `time_t`.
    const SIOCGSTAMPNS: libc::c_ulong = 0x8907;
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: the descriptor is a live UDP socket owned by `socket`, and the ioctl writes one
    // `timespec` into `ts`, which outlives the call.
    let r = unsafe { libc::ioctl(socket.as_raw_fd(), SIOCGSTAMPNS as _, &mut ts) };
    if r != 0 || ts.tv_sec <= 0 {
        return None;
    }
    Some(UNIX_EPOCH + Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32))
}

#[cfg(not(target_os = "linux"))]
fn kernel_arrival(_socket: &UdpSocket) -> Option<SystemTime> {
    None
}

pub(super) async fn open_in(addr: SocketAddr) -> Result<Link, LinkError> {
    let socket = UdpSocket::bind(addr)
        .await
        .map_err(|source| LinkError::Io {
            addr: format!("udpin:{addr}"),
            source,
        })?;
    Ok(from_socket(socket, None))
}

pub(super) async fn open_out(peer: SocketAddr) -> Result<Link, LinkError> {
    let local: SocketAddr = if peer.ip().is_loopback() {
        (std::net::Ipv4Addr::LOCALHOST, 0).into()
    } else if peer.is_ipv4() {
        (std::net::Ipv4Addr::UNSPECIFIED, 0).into()
    } else {
        (std::net::Ipv6Addr::UNSPECIFIED, 0).into()
    };
    let socket = UdpSocket::bind(local)
        .await
        .map_err(|source| LinkError::Io {
            addr: format!("udpout:{peer}"),
            source,
        })?;
    Ok(from_socket(socket, Some(peer)))
}

pub(super) fn from_socket(socket: UdpSocket, fixed: Option<SocketAddr>) -> Link {
    let local = socket
        .local_addr()
        .map(|a| a.to_string())
        .unwrap_or_else(|_| "?".into());
    let sender = {
        use std::os::fd::AsFd;
        socket
            .as_fd()
            .try_clone_to_owned()
            .ok()
            .map(std::net::UdpSocket::from)
    };
    let socket = Arc::new(socket);
    let stats = Arc::new(LinkStats::default());
    let peers = Arc::new(Mutex::new(Peers::default()));
    let tx = UdpTx {
        socket: socket.clone(),
        sender,
        fixed,
        peers: peers.clone(),
    };
    let rx = UdpRx {
        socket,
        peers,
        decoder: FrameDecoder::default(),
        queue: VecDeque::new(),
        last_from: None,
        fixed,
        stats: stats.clone(),
        name: format!("udp:{local}"),
        // One byte more than the largest datagram taken: a larger one fills it.
        buf: vec![0u8; MAX_DATAGRAM + 1],
        stamp_arrivals: false,
        arrival: None,
        only_from: OnlyFrom::Anyone,
    };
    Link {
        tx: LinkTx::new(TxKind::Udp(Arc::new(tx)), stats.clone()),
        rx: LinkRx::new(RxKind::Udp(rx)),
        stats,
        local,
    }
}
