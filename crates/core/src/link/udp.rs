//! UDP transport: one socket, datagrams decoded with [`FrameDecoder`](super::FrameDecoder).

use super::{FrameDecoder, Inbound, Link, LinkError, LinkRx, LinkStats, LinkTx, RxKind, TxKind};
use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tokio::net::UdpSocket;

/// How long a peer that spoke to a `udpin` link keeps getting our traffic after it went quiet.
const PEER_TTL: Duration = Duration::from_secs(30);
/// How many distinct peers a `udpin` link answers at once.
const MAX_PEERS: usize = 8;

/// Sending side: a fixed peer (`udpout`) and/or the peers heard recently (`udpin`).
pub(crate) struct UdpTx {
    socket: Arc<UdpSocket>,
    /// A duplicate of the socket's descriptor for sending: a non-blocking std send fails only
    /// when the kernel buffer is really full, whereas tokio's `try_send_to` also fails on a
    /// fresh socket whose writability the reactor has not reported yet.
    sender: Option<std::net::UdpSocket>,
    fixed: Option<SocketAddr>,
    peers: Arc<Mutex<Vec<(SocketAddr, Instant)>>>,
}

impl UdpTx {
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
        let peers: Vec<SocketAddr> = {
            let peers = self.peers.lock().unwrap_or_else(|e| e.into_inner());
            peers
                .iter()
                .map(|(p, _)| *p)
                .filter(|p| Some(*p) != self.fixed)
                .collect()
        };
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
    peers: Arc<Mutex<Vec<(SocketAddr, Instant)>>>,
    decoder: FrameDecoder,
    queue: VecDeque<Inbound>,
    stats: Arc<LinkStats>,
    name: String,
    buf: Vec<u8>,
    /// Whether to ask the kernel when each datagram arrived ([`LinkRx::stamp_arrivals`]).
    pub(crate) stamp_arrivals: bool,
    /// When the datagram the queued messages came from arrived (kernel clock), if asked for.
    pub(crate) arrival: Option<SystemTime>,
}

impl UdpRx {
    pub(crate) async fn recv(&mut self) -> Result<Inbound, LinkError> {
        loop {
            if let Some(m) = self.queue.pop_front() {
                LinkStats::add(&self.stats.received, 1);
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
            self.note_peer(from);
            if self.stamp_arrivals {
                self.arrival = kernel_arrival(&self.socket);
            }
            let before = (self.decoder.bytes_dropped, self.decoder.parse_errors);
            let frames = self.decoder.decode_all(&self.buf[..n]);
            LinkStats::add(
                &self.stats.bytes_dropped,
                self.decoder.bytes_dropped - before.0,
            );
            LinkStats::add(
                &self.stats.parse_errors,
                self.decoder.parse_errors - before.1,
            );
            self.queue.extend(frames.into_iter().map(|d| d.inbound));
        }
    }

    fn note_peer(&self, from: SocketAddr) {
        let now = Instant::now();
        let mut peers = self.peers.lock().expect("peer list lock");
        peers.retain(|(p, t)| *p != from && now.duration_since(*t) < PEER_TTL);
        peers.push((from, now));
        if peers.len() > MAX_PEERS {
            peers.remove(0);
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
    let peers = Arc::new(Mutex::new(Vec::new()));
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
        stats: stats.clone(),
        name: format!("udp:{local}"),
        buf: vec![0u8; 65536],
        stamp_arrivals: false,
        arrival: None,
    };
    Link {
        tx: LinkTx::new(TxKind::Udp(Arc::new(tx)), stats.clone()),
        rx: LinkRx::new(RxKind::Udp(rx)),
        stats,
        local,
    }
}
