//! TCP transport: `tcpin:HOST:PORT` listens and serves up to [`MAX_CLIENTS`] clients at once
//! (ArduPilot SITL's `tcp:127.0.0.1:5760`, a BlueOS endpoint), `tcpout:HOST:PORT` connects and
//! connects again every [`RECONNECT_EVERY`] while the peer is gone (as mavlink-router's TCP
//! client does). Clients come and go without harm to the link or to each other.
//!
//! Each client's byte stream is decoded by rust-mavlink's incremental reader (as a serial
//! link's), and its frames wait in the link's one bounded inbox, which clients take turns to
//! fill (tokio's channel is fair), so a flooding client cannot starve another. Each client has
//! a bounded write queue of its own: a client that does not read loses frames (counted), the
//! others get theirs. An answer can go to the one client that asked ([`LinkRx::last_sender`],
//! [`LinkTx::send_frame_to`]); a client is proven once its heartbeat passed the security
//! layer, and a `tcpout` link's peer is proven from the start (it is configured).

use super::codec::{decode_raw, is_standard, raw_frame};
use super::{Inbound, Link, LinkError, LinkRx, LinkStats, LinkTx, RxKind, TxKind};
use mavlink::dialects::common::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::AsyncMavlinkReader;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tokio::task::JoinSet;

/// Clients served at once by a `tcpin` link; a further one is closed at once (and logged).
pub const MAX_CLIENTS: usize = 8;
/// How often a `tcpout` link tries to connect again while its peer is gone.
pub const RECONNECT_EVERY: Duration = Duration::from_secs(1);
/// Frames waiting to be written to one client; beyond, they are dropped and counted.
const WRITE_QUEUE: usize = 256;
/// Decoded frames waiting for the receiver, from all clients together.
const INBOX: usize = 64;

/// One connected client.
struct Client {
    id: u64,
    peer: SocketAddr,
    queue: mpsc::Sender<Vec<u8>>,
    /// Its heartbeat passed the security layer, or it is the configured `tcpout` peer.
    proven: bool,
}

/// The clients' write queues, shared by the sending half and the tasks serving them.
#[derive(Default)]
struct Clients {
    next_id: u64,
    queues: Vec<Client>,
}

type SharedClients = Arc<Mutex<Clients>>;

fn lock(c: &SharedClients) -> MutexGuard<'_, Clients> {
    // No code holding this lock can panic; recover anyway.
    c.lock().unwrap_or_else(|e| e.into_inner())
}

/// Sending side: every frame to every connected client.
#[derive(Clone)]
pub(crate) struct TcpTx {
    clients: SharedClients,
}

impl TcpTx {
    /// Queues `bytes` for every client; a client whose queue is full misses it. The first
    /// error is returned (none connected: `NotConnected`).
    pub(crate) fn send(&self, bytes: &[u8]) -> std::io::Result<()> {
        let clients = lock(&self.clients);
        if clients.queues.is_empty() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::NotConnected,
                "no client connected",
            ));
        }
        let mut result = Ok(());
        for Client { queue: q, .. } in &clients.queues {
            if let Err(e) = q.try_send(bytes.to_vec()) {
                if result.is_ok() {
                    result = Err(std::io::Error::new(
                        std::io::ErrorKind::WouldBlock,
                        e.to_string(),
                    ));
                }
            }
        }
        result
    }

    /// Queues `bytes` for the client connected from `peer` only (gone: `NotConnected`; its
    /// queue full: `WouldBlock`).
    pub(crate) fn send_to_one(&self, bytes: &[u8], peer: SocketAddr) -> std::io::Result<()> {
        let clients = lock(&self.clients);
        let Some(c) = clients.queues.iter().find(|c| c.peer == peer) else {
            return Err(std::io::Error::new(
                std::io::ErrorKind::NotConnected,
                "client gone",
            ));
        };
        c.queue
            .try_send(bytes.to_vec())
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::WouldBlock, e.to_string()))
    }

    /// How many clients are connected.
    pub(crate) fn clients(&self) -> usize {
        lock(&self.clients).queues.len()
    }
}

/// Receiving side: the frames of all clients, in the order they were decoded.
pub(crate) struct TcpRx {
    inbox: mpsc::Receiver<(Inbound, SocketAddr)>,
    clients: SharedClients,
    /// The client of the message returned last.
    last_from: Option<SocketAddr>,
    name: String,
    /// The task accepting (or connecting); it owns the clients' tasks, so dropping the
    /// receiver ends them all.
    task: tokio::task::JoinHandle<()>,
}

impl Drop for TcpRx {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl TcpRx {
    pub(crate) async fn recv(&mut self) -> Result<Inbound, LinkError> {
        let (m, from) = self
            .inbox
            .recv()
            .await
            .ok_or_else(|| LinkError::Closed(self.name.clone()))?;
        self.last_from = Some(from);
        Ok(m)
    }

    /// The client of the message returned last, and whether it is proven (it may have left
    /// since: then unproven).
    pub(crate) fn last_sender(&self) -> super::Sender {
        let proven = self.last_from.is_some_and(|from| {
            lock(&self.clients)
                .queues
                .iter()
                .any(|c| c.peer == from && c.proven)
        });
        super::Sender {
            addr: self.last_from,
            proven,
        }
    }

    /// The client of the message returned last proved itself (an admitted heartbeat).
    pub(crate) fn prove_last(&self) {
        if let Some(from) = self.last_from {
            for c in lock(&self.clients).queues.iter_mut() {
                if c.peer == from {
                    c.proven = true;
                }
            }
        }
    }
}

/// Everything a client's tasks share.
#[derive(Clone)]
struct Shared {
    clients: SharedClients,
    inbox: mpsc::Sender<(Inbound, SocketAddr)>,
    stats: Arc<LinkStats>,
    name: String,
}

impl Shared {
    /// Serves one connected client until it leaves: its reader until end of stream, its
    /// writer as long as its queue is registered. `configured`: the peer a `tcpout` link
    /// connects to (proven from the start).
    async fn serve(self, stream: TcpStream, peer: SocketAddr, configured: bool) {
        let _ = stream.set_nodelay(true);
        let (reader, writer) = stream.into_split();
        let (queue, rx_queue) = mpsc::channel(WRITE_QUEUE);
        let id = {
            let mut c = lock(&self.clients);
            c.next_id += 1;
            let id = c.next_id;
            c.queues.push(Client {
                id,
                peer,
                queue,
                proven: configured,
            });
            id
        };
        tracing::info!(link = %self.name, %peer, "TCP client connected");
        // Ends the writer (and closes the connection) however this ends: the client left, or
        // the link was dropped.
        let _writer = AbortOnDrop(tokio::spawn(write_task(
            writer,
            rx_queue,
            self.stats.clone(),
        )));
        self.read(reader, peer).await;
        lock(&self.clients).queues.retain(|c| c.id != id);
        tracing::info!(link = %self.name, %peer, "TCP client left");
    }

    async fn read(&self, reader: OwnedReadHalf, peer: SocketAddr) {
        let mut reader = AsyncMavlinkReader::new(reader);
        loop {
            match reader.read_any_raw_message::<MavMessage>().await {
                Ok(raw) if !is_standard(&raw) => LinkStats::add(&self.stats.unknown_flags, 1),
                Ok(raw) => match decode_raw(&raw, raw_frame(&raw).to_vec()) {
                    Some(d) => {
                        LinkStats::add(&self.stats.received, 1);
                        if self.inbox.send((d.inbound, peer)).await.is_err() {
                            return;
                        }
                    }
                    None => LinkStats::add(&self.stats.parse_errors, 1),
                },
                Err(MessageReadError::Parse(_)) => LinkStats::add(&self.stats.parse_errors, 1),
                Err(MessageReadError::Io(_)) => return,
            }
        }
    }

    fn client_count(&self) -> usize {
        lock(&self.clients).queues.len()
    }
}

struct AbortOnDrop(tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

async fn write_task(
    mut writer: OwnedWriteHalf,
    mut queue: mpsc::Receiver<Vec<u8>>,
    stats: Arc<LinkStats>,
) {
    while let Some(frame) = queue.recv().await {
        if writer.write_all(&frame).await.is_err() {
            LinkStats::add(&stats.send_errors, 1);
            return;
        }
    }
}

async fn accept_loop(listener: TcpListener, shared: Shared) {
    let mut served = JoinSet::new();
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, peer)) => {
                    if shared.client_count() >= MAX_CLIENTS {
                        tracing::warn!(link = %shared.name, %peer, max = MAX_CLIENTS, "TCP client refused: too many clients");
                        drop(stream);
                        continue;
                    }
                    served.spawn(shared.clone().serve(stream, peer, false));
                }
                Err(e) => {
                    tracing::warn!(link = %shared.name, cause = %e, "TCP accept failed");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            },
            Some(_) = served.join_next(), if !served.is_empty() => {}
        }
    }
}

async fn connect_loop(peer: SocketAddr, shared: Shared) {
    loop {
        match TcpStream::connect(peer).await {
            Ok(stream) => shared.clone().serve(stream, peer, true).await,
            Err(e) => tracing::debug!(link = %shared.name, cause = %e, "TCP peer not there yet"),
        }
        if shared.inbox.is_closed() {
            return;
        }
        tokio::time::sleep(RECONNECT_EVERY).await;
    }
}

fn link(
    name: String,
    local: String,
    start: impl FnOnce(Shared) -> tokio::task::JoinHandle<()>,
) -> Link {
    let stats = Arc::new(LinkStats::default());
    let clients = SharedClients::default();
    let (inbox_tx, inbox) = mpsc::channel(INBOX);
    let task = start(Shared {
        clients: clients.clone(),
        inbox: inbox_tx,
        stats: stats.clone(),
        name: name.clone(),
    });
    Link {
        tx: LinkTx::new(
            TxKind::Tcp(TcpTx {
                clients: clients.clone(),
            }),
            stats.clone(),
        ),
        rx: LinkRx::new(RxKind::Tcp(TcpRx {
            inbox,
            clients,
            last_from: None,
            name,
            task,
        })),
        stats,
        local,
    }
}

pub(super) async fn open_in(addr: SocketAddr) -> Result<Link, LinkError> {
    let name = format!("tcpin:{addr}");
    let listener = TcpListener::bind(addr)
        .await
        .map_err(|source| LinkError::Io {
            addr: name.clone(),
            source,
        })?;
    let local = listener
        .local_addr()
        .map(|a| a.to_string())
        .unwrap_or_else(|_| "?".into());
    Ok(link(name, local, |shared| {
        tokio::spawn(accept_loop(listener, shared))
    }))
}

pub(super) fn open_out(peer: SocketAddr) -> Link {
    let name = format!("tcpout:{peer}");
    link(name.clone(), name, |shared| {
        tokio::spawn(connect_loop(peer, shared))
    })
}

#[cfg(test)]
mod tests {
    use super::super::LinkAddr;
    use super::*;

    #[test]
    fn tcp_addresses_parse_and_print_back() {
        for s in ["tcpin:127.0.0.1:5760", "tcpout:127.0.0.1:14550"] {
            let a: LinkAddr = s.parse().unwrap();
            assert_eq!(a.to_string(), s);
        }
        assert!("tcpin:nowhere".parse::<LinkAddr>().is_err());
        assert!("tcp:127.0.0.1:5760".parse::<LinkAddr>().is_err());
    }

    #[tokio::test]
    async fn a_client_beyond_the_limit_is_closed_and_the_others_are_served() {
        let link = open_in("127.0.0.1:0".parse().unwrap()).await.unwrap();
        let addr: SocketAddr = link.local.parse().unwrap();
        let mut clients = Vec::new();
        for _ in 0..MAX_CLIENTS {
            clients.push(TcpStream::connect(addr).await.unwrap());
        }
        while link.tx.tcp_clients() != Some(MAX_CLIENTS) {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        let mut extra = TcpStream::connect(addr).await.unwrap();
        let mut buf = [0u8; 16];
        let n = tokio::time::timeout(Duration::from_secs(5), {
            use tokio::io::AsyncReadExt;
            extra.read(&mut buf)
        })
        .await
        .expect("closed at once")
        .unwrap_or(0);
        assert_eq!(n, 0, "the extra client is closed");
        assert_eq!(link.tx.tcp_clients(), Some(MAX_CLIENTS));
        // One leaves: its place is free again.
        drop(clients.pop());
        while link.tx.tcp_clients() != Some(MAX_CLIENTS - 1) {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        let _again = TcpStream::connect(addr).await.unwrap();
        while link.tx.tcp_clients() != Some(MAX_CLIENTS) {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
}
