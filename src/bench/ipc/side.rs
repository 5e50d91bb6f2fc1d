//! The variants, the order both processes run them in, and one process's set of endpoints. Both
//! processes derive the schedule from the same arguments, so no control channel is needed: the
//! echo answers exactly the round trips the pinger makes, variant after variant.

use super::paths::{raw_node, udp_bind, Endpoint, Ours, Raw, Udp};
use super::wire::Wire;
use cohort_runtime::ipc::{RunIpc, Svc};
use iceoryx2::prelude::*;
use std::net::UdpSocket;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Path {
    Ours,
    Raw,
    Udp,
}

/// One path with one wait strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Variant {
    pub path: Path,
    pub spin: bool,
}

/// Every variant, in the order the tables list them.
pub const VARIANTS: [Variant; 6] = [
    Variant { path: Path::Ours, spin: false },
    Variant { path: Path::Raw, spin: false },
    Variant { path: Path::Udp, spin: false },
    Variant { path: Path::Ours, spin: true },
    Variant { path: Path::Raw, spin: true },
    Variant { path: Path::Udp, spin: true },
];

impl Variant {
    pub fn path_name(&self) -> &'static str {
        match self.path {
            Path::Ours => "ours",
            Path::Raw => "raw iceoryx2",
            Path::Udp => "udp loopback",
        }
    }

    pub fn wait_name(&self) -> &'static str {
        if self.spin {
            "spinning"
        } else {
            "blocking"
        }
    }

    pub fn label(&self) -> String {
        format!("{} {}", self.path_name(), self.wait_name())
    }

    /// File stem, e.g. `ours-blocking`.
    pub fn stem(&self) -> String {
        let p = match self.path {
            Path::Ours => "ours",
            Path::Raw => "raw",
            Path::Udp => "udp",
        };
        format!("{p}-{}", self.wait_name())
    }
}

/// Indices into [`VARIANTS`], block after block; each block starts one variant later, so that
/// no variant always runs first (cold) or right after the same neighbour.
pub fn schedule(blocks: u64) -> impl Iterator<Item = usize> {
    let n = VARIANTS.len();
    (0..blocks as usize).flat_map(move |b| (0..n).map(move |i| (i + b) % n))
}

/// Which way a process talks: the pinger sends on `ping` and listens on `pong`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Pinger,
    Echo,
}

impl Role {
    fn dirs(self) -> (&'static str, &'static str) {
        match self {
            Role::Pinger => ("ping", "pong"),
            Role::Echo => ("pong", "ping"),
        }
    }
}

/// One process's iceoryx2 endpoints (ours and raw, both strategies) and its UDP sockets, bound
/// but not yet connected (the peer's ports are learnt at start-up).
pub struct Side {
    /// In [`VARIANTS`] order; the UDP ones are filled in by [`Side::connect_udp`].
    endpoints: Vec<Option<Box<dyn Endpoint>>>,
    udp: Vec<Option<UdpSocket>>,
    // Dropped after the ports (fields drop in declaration order).
    _ours_node: Node<Svc>,
    _raw_node: Node<ipc::Service>,
}

impl Side {
    /// `W` is the message size in 8-byte words, for the raw payload.
    pub fn new<T: Wire, const W: usize>(prefix: &str, role: Role) -> Result<Self, String> {
        const { assert!(W * 8 == std::mem::size_of::<T>()) };
        let (send_on, recv_on) = role.dirs();
        let name = match role {
            Role::Pinger => "bench-pinger",
            Role::Echo => "bench-echo",
        };
        let ipc = RunIpc::new(prefix, 1)?;
        let ours_node = ipc.node(name)?;
        let raw_node = raw_node(prefix, name)?;
        let mut endpoints: Vec<Option<Box<dyn Endpoint>>> = Vec::with_capacity(VARIANTS.len());
        let mut udp = Vec::with_capacity(VARIANTS.len());
        for v in VARIANTS {
            match v.path {
                Path::Ours => endpoints.push(Some(Box::new(Ours::<T>::new(&ipc, &ours_node, v.spin, send_on, recv_on)?))),
                Path::Raw => endpoints.push(Some(Box::new(Raw::<W>::new(&raw_node, v.spin, send_on, recv_on)?))),
                Path::Udp => {
                    endpoints.push(None);
                    udp.push(Some(udp_bind()?));
                    continue;
                }
            }
            udp.push(None);
        }
        Ok(Side { endpoints, udp, _ours_node: ours_node, _raw_node: raw_node })
    }

    /// This side's UDP ports, in [`VARIANTS`] order of the UDP variants.
    pub fn udp_ports(&self) -> Vec<u16> {
        self.udp.iter().flatten().filter_map(|s| s.local_addr().ok()).map(|a| a.port()).collect()
    }

    /// Connects the UDP variants to the peer's ports (as [`Side::udp_ports`] listed them).
    pub fn connect_udp<T: Wire>(&mut self, peer: &[u16]) -> Result<(), String> {
        let mut ports = peer.iter();
        for (i, v) in VARIANTS.iter().enumerate() {
            if let Some(sock) = self.udp[i].take() {
                let port = *ports.next().ok_or("too few UDP ports from the peer")?;
                self.endpoints[i] = Some(Box::new(Udp::<T>::new(sock, port, v.spin)?));
            }
        }
        Ok(())
    }

    pub fn endpoint(&mut self, i: usize) -> Result<&mut dyn Endpoint, String> {
        match self.endpoints.get_mut(i) {
            Some(Some(e)) => Ok(e.as_mut()),
            _ => Err(format!("variant {i} not connected")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_block_runs_every_variant_once_in_rotating_order() {
        let s: Vec<usize> = schedule(3).collect();
        assert_eq!(s.len(), 18);
        for b in s.chunks(6) {
            let mut sorted = b.to_vec();
            sorted.sort();
            assert_eq!(sorted, vec![0, 1, 2, 3, 4, 5]);
        }
        assert_eq!((s[0], s[6], s[12]), (0, 1, 2));
    }
}
