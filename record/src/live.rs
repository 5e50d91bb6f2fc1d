//! Live view: a Foxglove WebSocket (protocol v1) server, so the Foxglove app can watch a run
//! while it goes. The caller (a writer thread) hands messages over a bounded queue and never
//! waits; one server thread owns every socket, all non-blocking, and each client's unsent
//! bytes are capped, so a stalled client loses frames (counted) and holds up nobody else.

mod protocol;
#[cfg(test)]
mod tests;

use protocol::{ClientOp, Level};
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::Relaxed};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tungstenite::handshake::server::{Callback, ErrorResponse, Request, Response, ServerHandshake};
use tungstenite::handshake::{HandshakeError, MidHandshake};
use tungstenite::http::{header::SEC_WEBSOCKET_PROTOCOL, HeaderValue, StatusCode};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Error as WsError, Message, WebSocket};

/// One channel the server advertises (its id is its position in the list, plus one).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LiveChannel {
    pub topic: String,
    /// How each message is encoded, e.g. "cdr".
    pub encoding: String,
    pub schema_name: String,
    /// How `schema` is written, e.g. "ros2msg".
    pub schema_encoding: String,
    /// The schema text as-is (ros2msg text for cdr).
    pub schema: String,
}

/// Why the server did not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("live view: bad address {addr:?}: {reason}")]
    BadAddress { addr: String, reason: String },
    #[error("live view: cannot listen on {addr}: {source}")]
    Bind { addr: String, source: std::io::Error },
    #[error("live view: cannot start the server thread: {0}")]
    Spawn(std::io::Error),
}

/// What the server has done so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LiveStats {
    /// Clients connected now (handshake done).
    pub clients: usize,
    /// Message frames handed to a client's socket, one per subscribed client.
    pub sent: u64,
    /// Messages lost: the queue was full, a client's buffer was full, or the index was unknown.
    pub dropped: u64,
}

/// The server's limits; tests shrink them.
#[derive(Debug, Clone, Copy)]
struct Limits {
    /// Messages the publish queue holds.
    queue: usize,
    /// Payload bytes the publish queue holds.
    queue_bytes: usize,
    /// Clients at once, handshakes under way included; more are refused.
    max_clients: usize,
    /// A connection that has not finished its handshake by then is closed.
    handshake_timeout: Duration,
    /// Unsent bytes a client may have before its frames are dropped (a bigger message never goes).
    client_buffer: usize,
    /// Longest the server thread waits for a message before it looks at its sockets.
    idle: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            queue: 4096,
            queue_bytes: 64 << 20,
            max_clients: 16,
            handshake_timeout: Duration::from_secs(5),
            client_buffer: 4 << 20,
            idle: Duration::from_millis(5),
        }
    }
}

/// Messages taken from the queue in one go before the sockets are looked at again.
const BATCH: usize = 1024;
/// Connections accepted in one go (a flood of them cannot starve the clients).
const ACCEPTS: usize = 32;
/// Client messages read in one go from one client (a chatty client cannot starve the rest).
const READS: usize = 64;
/// Largest message a client may send (they send small JSON).
const MAX_CLIENT_MESSAGE: usize = 1 << 20;

/// State the caller and the server thread share.
struct Shared {
    stop: AtomicBool,
    clients: AtomicUsize,
    sent: AtomicU64,
    dropped: AtomicU64,
    queued_bytes: AtomicUsize,
    /// Subscriptions per channel: publish skips a channel nobody watches.
    watched: Box<[AtomicUsize]>,
}

struct Outgoing {
    index: usize,
    log_time_ns: u64,
    data: Vec<u8>,
}

/// A running server; dropping it stops it.
pub struct LiveServer {
    tx: SyncSender<Outgoing>,
    shared: Arc<Shared>,
    queue_bytes: usize,
    local_addr: SocketAddr,
    thread: Option<JoinHandle<()>>,
}

impl LiveServer {
    /// Binds `addr` ("127.0.0.1:8765"; port 0 picks a free one) and serves `channels` from its own thread.
    pub fn start(addr: &str, name: &str, channels: Vec<LiveChannel>) -> Result<LiveServer, LiveError> {
        Self::start_with(addr, name, channels, Limits::default())
    }

    fn start_with(addr: &str, name: &str, channels: Vec<LiveChannel>, limits: Limits) -> Result<LiveServer, LiveError> {
        let bad = |reason: String| LiveError::BadAddress { addr: addr.to_string(), reason };
        let addrs: Vec<SocketAddr> = addr.to_socket_addrs().map_err(|e| bad(e.to_string()))?.collect();
        if addrs.is_empty() {
            return Err(bad("it names no address".into()));
        }
        let bind_err = |source| LiveError::Bind { addr: addr.to_string(), source };
        let listener = TcpListener::bind(&addrs[..]).map_err(bind_err)?;
        listener.set_nonblocking(true).map_err(bind_err)?;
        let local_addr = listener.local_addr().map_err(bind_err)?;

        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            clients: AtomicUsize::new(0),
            sent: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            queued_bytes: AtomicUsize::new(0),
            watched: channels.iter().map(|_| AtomicUsize::new(0)).collect(),
        });
        let (tx, rx) = sync_channel(limits.queue);
        let session = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let server = Server {
            listener,
            rx,
            shared: shared.clone(),
            limits,
            greeting: [protocol::server_info(name, &format!("{session}-{}", std::process::id())), protocol::advertise(&channels)],
            channels: channels.len(),
            pending: Vec::new(),
            clients: Vec::new(),
            accept_failing: false,
            refusing: false,
        };
        let thread = std::thread::Builder::new().name("cohort-live".into()).spawn(move || server.run()).map_err(LiveError::Spawn)?;
        log::info!("live view: serving {} channels at ws://{local_addr}", channels.len());
        Ok(LiveServer { tx, shared, queue_bytes: limits.queue_bytes, local_addr, thread: Some(thread) })
    }

    /// The address it listens on (with the port picked, when 0 was asked for).
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// `ws://HOST:PORT` to connect to (`localhost` when bound to every interface).
    pub fn url(&self) -> String {
        if self.local_addr.ip().is_unspecified() {
            format!("ws://localhost:{}", self.local_addr.port())
        } else {
            format!("ws://{}", self.local_addr)
        }
    }

    /// Never blocks and never fails: hands message `data` of channel `index` (position in
    /// `channels`), stamped `log_time_ns` (ns since the UNIX epoch), to the server thread;
    /// dropped and counted if its bounded queue is full. A channel nobody subscribed to costs
    /// an atomic load (and is not counted); otherwise `data` is copied once.
    pub fn publish(&self, index: usize, log_time_ns: u64, data: &[u8]) {
        let s = &*self.shared;
        let Some(watched) = s.watched.get(index) else {
            s.dropped.fetch_add(1, Relaxed);
            return;
        };
        if watched.load(Relaxed) == 0 {
            return;
        }
        if s.queued_bytes.fetch_add(data.len(), Relaxed).saturating_add(data.len()) > self.queue_bytes {
            s.queued_bytes.fetch_sub(data.len(), Relaxed);
            s.dropped.fetch_add(1, Relaxed);
            return;
        }
        if self.tx.try_send(Outgoing { index, log_time_ns, data: data.to_vec() }).is_err() {
            s.queued_bytes.fetch_sub(data.len(), Relaxed);
            s.dropped.fetch_add(1, Relaxed);
        }
    }

    /// Clients connected now, messages sent (per client frame), messages dropped (queue full or a client too slow).
    pub fn stats(&self) -> LiveStats {
        let s = &*self.shared;
        LiveStats { clients: s.clients.load(Relaxed), sent: s.sent.load(Relaxed), dropped: s.dropped.load(Relaxed) }
    }
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer").field("local_addr", &self.local_addr).field("stats", &self.stats()).finish()
    }
}

impl Drop for LiveServer {
    /// Stops the server thread (within its idle wait) and joins it; it closes every client.
    fn drop(&mut self) {
        self.shared.stop.store(true, Relaxed);
        if let Some(thread) = self.thread.take() {
            if thread.join().is_err() {
                log::error!("live view: the server thread panicked");
            }
        }
    }
}

/// Selects our subprotocol, or refuses a client that does not offer it.
struct Negotiate;

impl Callback for Negotiate {
    fn on_request(self, request: &Request, mut response: Response) -> Result<Response, ErrorResponse> {
        let offered = request.headers().get_all(SEC_WEBSOCKET_PROTOCOL).iter().filter_map(|v| v.to_str().ok());
        if protocol::offers_subprotocol(offered) {
            response.headers_mut().insert(SEC_WEBSOCKET_PROTOCOL, HeaderValue::from_static(protocol::SUBPROTOCOL));
            Ok(response)
        } else {
            let mut refusal = ErrorResponse::new(Some(format!("this server speaks the {} subprotocol only\n", protocol::SUBPROTOCOL)));
            *refusal.status_mut() = StatusCode::BAD_REQUEST;
            Err(refusal)
        }
    }
}

type Handshake = MidHandshake<ServerHandshake<TcpStream, Negotiate>>;

struct Pending {
    handshake: Handshake,
    peer: SocketAddr,
    since: Instant,
}

struct Client {
    ws: WebSocket<TcpStream>,
    peer: SocketAddr,
    /// Subscription id per channel index (one per channel, as the protocol allows).
    subscription: Vec<Option<u32>>,
    /// Why it is to be closed.
    gone: Option<String>,
}

/// What became of one frame handed to a client.
enum Sent {
    Yes,
    Full,
    Gone,
}

impl Client {
    fn send(&mut self, message: Message) -> Sent {
        match self.ws.write(message) {
            Ok(()) => Sent::Yes,
            // The frame is in the client's buffer; the socket takes it later.
            Err(WsError::Io(e)) if is_transient(&e) => Sent::Yes,
            Err(WsError::WriteBufferFull(_)) => Sent::Full,
            Err(e) => {
                self.gone.get_or_insert_with(|| e.to_string());
                Sent::Gone
            }
        }
    }

    fn send_text(&mut self, text: String) {
        if let Sent::Full = self.send(Message::Text(text.into())) {
            log::debug!("live view: {}: a status message was dropped (buffer full)", self.peer);
        }
    }
}

fn is_transient(e: &std::io::Error) -> bool {
    matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted)
}

struct Server {
    listener: TcpListener,
    rx: Receiver<Outgoing>,
    shared: Arc<Shared>,
    limits: Limits,
    /// serverInfo and advertise, as sent to every new client.
    greeting: [String; 2],
    channels: usize,
    pending: Vec<Pending>,
    clients: Vec<Client>,
    /// Whether accept failed, or a client was refused, last time (each is logged once in a row).
    accept_failing: bool,
    refusing: bool,
}

impl Server {
    fn run(mut self) {
        while !self.shared.stop.load(Relaxed) {
            match self.rx.recv_timeout(self.limits.idle) {
                Ok(first) => {
                    self.deliver(first);
                    for _ in 0..BATCH {
                        let Ok(message) = self.rx.try_recv() else { break };
                        self.deliver(message);
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            self.accept();
            self.handshakes();
            self.read_clients();
            for client in &mut self.clients {
                match client.ws.flush() {
                    Ok(()) => {}
                    Err(WsError::Io(e)) if is_transient(&e) => {}
                    Err(e) => {
                        client.gone.get_or_insert_with(|| e.to_string());
                    }
                }
            }
            self.remove_gone();
        }
        for client in &mut self.clients {
            _ = client.ws.close(None);
            _ = client.ws.flush();
        }
        log::info!("live view: stopped, {} clients closed", self.clients.len());
        self.shared.clients.store(0, Relaxed);
    }

    fn deliver(&mut self, message: Outgoing) {
        self.shared.queued_bytes.fetch_sub(message.data.len(), Relaxed);
        let (mut sent, mut dropped) = (0, 0);
        for client in &mut self.clients {
            let Some(id) = client.subscription.get(message.index).copied().flatten() else { continue };
            let frame = protocol::message_data(id, message.log_time_ns, &message.data);
            match client.send(Message::Binary(frame.into())) {
                Sent::Yes => sent += 1,
                Sent::Full => dropped += 1,
                Sent::Gone => {}
            }
        }
        self.shared.sent.fetch_add(sent, Relaxed);
        self.shared.dropped.fetch_add(dropped, Relaxed);
    }

    fn accept(&mut self) {
        for _ in 0..ACCEPTS {
            let (stream, peer) = match self.listener.accept() {
                Ok(conn) => conn,
                Err(e) if is_transient(&e) => break,
                Err(e) => {
                    if !std::mem::replace(&mut self.accept_failing, true) {
                        log::warn!("live view: accept failed: {e}");
                    }
                    break;
                }
            };
            self.accept_failing = false;
            if self.clients.len() + self.pending.len() >= self.limits.max_clients {
                if !std::mem::replace(&mut self.refusing, true) {
                    log::warn!("live view: refusing connections (as {peer}): already {} clients", self.limits.max_clients);
                }
                continue;
            }
            self.refusing = false;
            if let Err(e) = stream.set_nonblocking(true) {
                log::warn!("live view: {peer}: {e}");
                continue;
            }
            _ = stream.set_nodelay(true);
            let config = WebSocketConfig::default()
                .read_buffer_size(16 << 10)
                .write_buffer_size(64 << 10)
                .max_write_buffer_size(self.limits.client_buffer)
                .max_message_size(Some(MAX_CLIENT_MESSAGE))
                .max_frame_size(Some(MAX_CLIENT_MESSAGE));
            let result = tungstenite::accept_hdr_with_config(stream, Negotiate, Some(config));
            self.handshake_result(result, peer, Instant::now());
        }
    }

    fn handshakes(&mut self) {
        for pending in std::mem::take(&mut self.pending) {
            if pending.since.elapsed() > self.limits.handshake_timeout {
                log::debug!("live view: {}: no handshake in {:?}, closed", pending.peer, self.limits.handshake_timeout);
                continue;
            }
            let result = pending.handshake.handshake();
            self.handshake_result(result, pending.peer, pending.since);
        }
    }

    fn handshake_result(
        &mut self,
        result: Result<WebSocket<TcpStream>, HandshakeError<ServerHandshake<TcpStream, Negotiate>>>,
        peer: SocketAddr,
        since: Instant,
    ) {
        match result {
            Ok(ws) => {
                let mut client = Client { ws, peer, subscription: vec![None; self.channels], gone: None };
                for text in &self.greeting {
                    client.send_text(text.clone());
                }
                log::info!("live view: {peer} connected");
                self.clients.push(client);
                self.shared.clients.store(self.clients.len(), Relaxed);
            }
            Err(HandshakeError::Interrupted(handshake)) => self.pending.push(Pending { handshake, peer, since }),
            Err(HandshakeError::Failure(e)) => log::info!("live view: {peer}: handshake failed: {e}"),
        }
    }

    fn read_clients(&mut self) {
        let channels = self.channels;
        for client in &mut self.clients {
            for _ in 0..READS {
                match client.ws.read() {
                    Ok(Message::Text(text)) => on_text(client, text.as_str(), channels, &self.shared),
                    Ok(Message::Binary(_)) => {
                        client.send_text(protocol::status(Level::Error, "this server takes no binary messages (no clientPublish)"))
                    }
                    // Pings are answered, and a close is replied to, by tungstenite itself.
                    Ok(_) => {}
                    Err(WsError::Io(e)) if is_transient(&e) => break,
                    Err(WsError::ConnectionClosed | WsError::AlreadyClosed) => {
                        client.gone.get_or_insert_with(|| "closed".into());
                        break;
                    }
                    Err(e) => {
                        client.gone.get_or_insert_with(|| e.to_string());
                        break;
                    }
                }
            }
        }
    }

    fn remove_gone(&mut self) {
        let before = self.clients.len();
        self.clients.retain(|c| {
            let Some(why) = &c.gone else { return true };
            log::info!("live view: {} disconnected: {why}", c.peer);
            for (index, _) in c.subscription.iter().enumerate().filter(|(_, s)| s.is_some()) {
                self.shared.watched[index].fetch_sub(1, Relaxed);
            }
            false
        });
        if self.clients.len() != before {
            self.shared.clients.store(self.clients.len(), Relaxed);
        }
    }
}

/// One text message from a client: subscribe and unsubscribe are done, anything else is
/// answered with a status message (the client stays connected).
fn on_text(client: &mut Client, text: &str, channels: usize, shared: &Shared) {
    let refuse = |client: &mut Client, level, why: String| {
        log::debug!("live view: {}: {why}", client.peer);
        client.send_text(protocol::status(level, &why));
    };
    match protocol::parse_client(text) {
        Ok(ClientOp::Subscribe { subs, malformed }) => {
            if malformed > 0 {
                refuse(client, Level::Error, format!("subscribe: {malformed} malformed subscriptions ignored"));
            }
            for (id, channel) in subs {
                let Some(index) = protocol::channel_index(channel, channels) else {
                    refuse(client, Level::Error, format!("subscribe: no channel {channel}"));
                    continue;
                };
                if client.subscription.contains(&Some(id)) {
                    refuse(client, Level::Error, format!("subscribe: subscription id {id} is in use"));
                } else if client.subscription[index].is_some() {
                    refuse(client, Level::Error, format!("subscribe: already subscribed to channel {channel}"));
                } else {
                    client.subscription[index] = Some(id);
                    shared.watched[index].fetch_add(1, Relaxed);
                }
            }
        }
        Ok(ClientOp::Unsubscribe { ids, malformed }) => {
            if malformed > 0 {
                refuse(client, Level::Error, format!("unsubscribe: {malformed} malformed subscription ids ignored"));
            }
            for id in ids {
                match client.subscription.iter().position(|s| *s == Some(id)) {
                    Some(index) => {
                        client.subscription[index] = None;
                        shared.watched[index].fetch_sub(1, Relaxed);
                    }
                    None => refuse(client, Level::Warning, format!("unsubscribe: no subscription {id}")),
                }
            }
        }
        Ok(ClientOp::Unsupported(op)) => refuse(client, Level::Warning, format!("op {op:?} is not supported by this server")),
        Err(why) => refuse(client, Level::Error, format!("bad message: {why}")),
    }
}
