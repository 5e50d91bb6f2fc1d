//! The three message paths under test, each one direction pair (out, in) of one endpoint:
//!
//! - **ours**: the runtime's `Outlet`/`Inlet` (publish–subscribe paired with an event service,
//!   sized by `RunIpc`), exactly as the plant and agents use them;
//! - **raw**: iceoryx2 0.10's own API with its default service settings and nothing of ours;
//!   blocking pairs the pub/sub service with an event service (a subscriber cannot wake
//!   anyone), spinning polls the subscriber and uses no event at all;
//! - **udp**: a loopback socket pair carrying the same bytes.
//!
//! Blocking waits in the kernel (the event's listener, a blocking `recv`); spinning busy-polls
//! (`receive()` until a sample is there, a non-blocking `recv` loop). No call here allocates on
//! our side once the ports exist (iceoryx2 itself allocates a little per loaned sample).

use super::wire::{bytes, bytes_mut, get_raw, put_raw, RawPayload, Stamps, Wire};
use cohort_runtime::ipc::{Inlet, Outlet, RunIpc, Svc};
use iceoryx2::config::Config;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::net::UdpSocket;
use std::time::Duration;

/// One endpoint of a ping–pong: sends a message with stamps, waits for the next one.
pub trait Endpoint {
    fn send(&mut self, s: &Stamps) -> Result<(), String>;
    fn recv(&mut self) -> Result<Stamps, String>;
}

fn err(what: &str, e: impl std::fmt::Debug) -> String {
    format!("{what}: {e:?}")
}

/// Service names of one path and wait strategy; `dir` is `ping` or `pong`.
pub fn service(path: &str, spin: bool, dir: &str) -> String {
    format!("bench/{path}/{}/{dir}", if spin { "spin" } else { "block" })
}

/// Our message path: the runtime's `Outlet` and `Inlet`.
pub struct Ours<T: Wire> {
    out: Outlet<T>,
    inlet: Inlet<T>,
    spin: bool,
}

impl<T: Wire> Ours<T> {
    pub fn new(ipc: &RunIpc, node: &Node<Svc>, spin: bool, send_on: &str, recv_on: &str) -> Result<Self, String> {
        Ok(Ours { out: ipc.outlet(node, &service("ours", spin, send_on))?, inlet: ipc.inlet(node, &service("ours", spin, recv_on))?, spin })
    }
}

impl<T: Wire> Endpoint for Ours<T> {
    fn send(&mut self, s: &Stamps) -> Result<(), String> {
        Ok(self.out.send_with(|m| T::put(m, s))?)
    }

    /// As the plant and agents wait: on the listener (blocking) or polling (spinning).
    fn recv(&mut self) -> Result<Stamps, String> {
        loop {
            if !self.spin {
                self.inlet.wait(None)?;
            }
            if let Some(m) = self.inlet.next()? {
                return Ok(T::get(&m));
            }
            std::hint::spin_loop();
        }
    }
}

/// The raw iceoryx2 path, with a payload of `W` 8-byte words.
pub struct Raw<const W: usize> {
    publisher: Publisher<ipc::Service, RawPayload<W>, ()>,
    subscriber: Subscriber<ipc::Service, RawPayload<W>, ()>,
    /// Blocking only: the event pair that wakes the peer.
    notifier: Option<Notifier<ipc::Service>>,
    listener: Option<Listener<ipc::Service>>,
}

/// A raw node on the run's prefix (iceoryx2's own calls; signals left to us, as in a run).
pub fn raw_node(prefix: &str, name: &str) -> Result<Node<ipc::Service>, String> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| err("prefix", e))?;
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| err("node name", e))?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| err("node", e))
}

impl<const W: usize> Raw<W> {
    pub fn new(node: &Node<ipc::Service>, spin: bool, send_on: &str, recv_on: &str) -> Result<Self, String> {
        let name = |dir: &str| ServiceName::new(&service("raw", spin, dir)).map_err(|e| err("service name", e));
        let pubsub =
            |dir: &str| node.service_builder(&name(dir)?).publish_subscribe::<RawPayload<W>>().open_or_create().map_err(|e| err(dir, e));
        let event = |dir: &str| node.service_builder(&name(dir)?).event().open_or_create().map_err(|e| err(dir, e));
        let publisher = pubsub(send_on)?.publisher_builder().create().map_err(|e| err("publisher", e))?;
        let subscriber = pubsub(recv_on)?.subscriber_builder().create().map_err(|e| err("subscriber", e))?;
        let (notifier, listener) = if spin {
            (None, None)
        } else {
            (
                Some(event(send_on)?.notifier_builder().create().map_err(|e| err("notifier", e))?),
                Some(event(recv_on)?.listener_builder().create().map_err(|e| err("listener", e))?),
            )
        };
        Ok(Raw { publisher, subscriber, notifier, listener })
    }
}

impl<const W: usize> Endpoint for Raw<W> {
    fn send(&mut self, s: &Stamps) -> Result<(), String> {
        let mut payload = [0u64; W];
        put_raw(&mut payload, s);
        let sample = self.publisher.loan_uninit().map_err(|e| err("loan", e))?.write_payload(payload);
        sample.send().map_err(|e| err("send", e))?;
        if let Some(n) = &self.notifier {
            n.notify().map_err(|e| err("notify", e))?;
        }
        Ok(())
    }

    fn recv(&mut self) -> Result<Stamps, String> {
        loop {
            if let Some(l) = &self.listener {
                l.blocking_wait(|_| {}).map_err(|e| err("wait", e))?;
            }
            if let Some(sample) = self.subscriber.receive().map_err(|e| err("receive", e))? {
                return Ok(get_raw(sample.payload()));
            }
            std::hint::spin_loop();
        }
    }
}

/// UDP over loopback, the same bytes as our message.
pub struct Udp<T: Wire> {
    socket: UdpSocket,
    out: T,
    inb: T,
    spin: bool,
}

/// Binds a loopback socket on a free port (the peer learns it before connecting).
pub fn udp_bind() -> Result<UdpSocket, String> {
    UdpSocket::bind("127.0.0.1:0").map_err(|e| err("udp bind", e))
}

impl<T: Wire> Udp<T> {
    pub fn new(socket: UdpSocket, peer_port: u16, spin: bool) -> Result<Self, String> {
        socket.connect(("127.0.0.1", peer_port)).map_err(|e| err("udp connect", e))?;
        socket.set_nonblocking(spin).map_err(|e| err("udp nonblocking", e))?;
        // A lost peer ends the wait instead of hanging the run.
        socket.set_read_timeout((!spin).then_some(Duration::from_secs(10))).map_err(|e| err("udp timeout", e))?;
        Ok(Udp { socket, out: T::zeroed(), inb: T::zeroed(), spin })
    }
}

impl<T: Wire> Endpoint for Udp<T> {
    fn send(&mut self, s: &Stamps) -> Result<(), String> {
        T::put(&mut self.out, s);
        self.socket.send(bytes(&self.out)).map_err(|e| err("udp send", e))?;
        Ok(())
    }

    fn recv(&mut self) -> Result<Stamps, String> {
        loop {
            match self.socket.recv(bytes_mut(&mut self.inb)) {
                Ok(n) if n == std::mem::size_of::<T>() => return Ok(T::get(&self.inb)),
                Ok(n) => return Err(format!("udp: {n}-byte datagram")),
                Err(e) if self.spin && e.kind() == std::io::ErrorKind::WouldBlock => std::hint::spin_loop(),
                Err(e) => return Err(err("udp recv", e)),
            }
        }
    }
}
