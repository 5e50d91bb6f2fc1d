//! cannelloni over UDP (std::net::UdpSocket, non-blocking). Frames given to `send` are batched
//! into one DATA packet and go out on `flush` (call it every control period: cannelloni's own
//! 100 ms default is far too slow for control), or earlier when the next frame would make
//! the packet larger than `max_payload` (default 1472 bytes: one Ethernet MTU less IP and UDP
//! headers). Received packets from anyone but the peer are dropped and counted; malformed
//! packets are refused whole and counted.

use super::cannelloni::{decode_packet, encode_packet, encoded_frame_len, CannelloniError, HEADER_LEN};
use super::{CanFrame, CanTransport, TransportCounters, TransportError};
use std::collections::VecDeque;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::time::Duration;

/// Default largest datagram payload.
pub const DEFAULT_MAX_PAYLOAD: usize = 1472;
/// Smallest `max_payload` accepted: one header plus the largest CAN FD frame.
pub const MIN_MAX_PAYLOAD: usize = HEADER_LEN + 6 + 64;

/// A cannelloni endpoint: one UDP socket talking to one peer.
pub struct CannelloniUdp {
    socket: UdpSocket,
    peer: SocketAddr,
    accept_any_source: bool,
    max_payload: usize,
    tx_frames: Vec<CanFrame>,
    tx_bytes: usize,
    tx_buf: Vec<u8>,
    seq: u8,
    rx_buf: Box<[u8]>,
    rx_decoded: Vec<CanFrame>,
    rx_frames: VecDeque<CanFrame>,
    /// Kernel receive times of the frames in `rx_frames`, when asked for.
    rx_stamps: Option<VecDeque<u64>>,
    last_rx_stamp: Option<u64>,
    last_rx_seq: Option<u8>,
    last_error: Option<CannelloniError>,
    counters: TransportCounters,
}

impl CannelloniUdp {
    /// Bind `local` (port 0 picks one) and talk to `peer`. The socket is non-blocking.
    pub fn bind(local: SocketAddr, peer: SocketAddr) -> io::Result<Self> {
        Self::from_socket(UdpSocket::bind(local)?, peer)
    }

    /// Use an already bound socket (made non-blocking here).
    pub fn from_socket(socket: UdpSocket, peer: SocketAddr) -> io::Result<Self> {
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            peer,
            accept_any_source: false,
            max_payload: DEFAULT_MAX_PAYLOAD,
            tx_frames: Vec::with_capacity(64),
            tx_bytes: HEADER_LEN,
            tx_buf: Vec::with_capacity(DEFAULT_MAX_PAYLOAD),
            seq: 0,
            rx_buf: vec![0u8; 65536].into_boxed_slice(),
            rx_decoded: Vec::with_capacity(64),
            rx_frames: VecDeque::with_capacity(256),
            rx_stamps: None,
            last_rx_stamp: None,
            last_rx_seq: None,
            last_error: None,
            counters: TransportCounters::default(),
        })
    }

    /// The bound local address (to tell the peer).
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// From now on, every datagram is stamped by the kernel on arrival (`SO_TIMESTAMPNS`);
    /// [`last_rx_kernel_ns`](Self::last_rx_kernel_ns) gives the stamp of the frame `try_recv`
    /// returned last. For wire-level checks: the time is the wire's, not the reader's.
    pub fn enable_kernel_timestamps(&mut self) -> io::Result<()> {
        super::kernel_stamp::enable(&self.socket)?;
        self.rx_stamps = Some(VecDeque::with_capacity(256));
        Ok(())
    }

    /// The kernel's receive time (ns, `CLOCK_REALTIME`) of the datagram that carried the frame
    /// `try_recv` returned last.
    pub fn last_rx_kernel_ns(&self) -> Option<u64> {
        self.last_rx_stamp
    }

    /// Where packets go, and the only source accepted unless `accept_any_source`.
    pub fn peer(&self) -> SocketAddr {
        self.peer
    }

    /// Change the peer (e.g. once the other end's ephemeral port is known).
    pub fn set_peer(&mut self, peer: SocketAddr) {
        self.peer = peer;
    }

    /// Accept packets from any source address (default: only from the peer).
    pub fn set_accept_any_source(&mut self, yes: bool) {
        self.accept_any_source = yes;
    }

    /// Largest datagram to send; clamped up to [`MIN_MAX_PAYLOAD`].
    pub fn set_max_payload(&mut self, bytes: usize) {
        self.max_payload = bytes.max(MIN_MAX_PAYLOAD);
    }

    /// Frames batched and not yet flushed.
    pub fn pending_frames(&self) -> usize {
        self.tx_frames.len()
    }

    /// The last reason a received packet was refused.
    pub fn last_error(&self) -> Option<CannelloniError> {
        self.last_error
    }

    /// Block up to `timeout` until a datagram is waiting (or a decoded frame already is).
    pub fn wait_readable(&self, timeout: Duration) -> io::Result<bool> {
        if !self.rx_frames.is_empty() {
            return Ok(true);
        }
        let mut pfd = libc::pollfd { fd: self.socket.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask.
        let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        match r {
            r if r < 0 => {
                let e = io::Error::last_os_error();
                if e.kind() == io::ErrorKind::Interrupted {
                    Ok(false)
                } else {
                    Err(e)
                }
            }
            0 => Ok(false),
            _ => Ok(true),
        }
    }

    /// `try_recv`, waiting up to `timeout` for something to arrive.
    pub fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<CanFrame>, TransportError> {
        if let Some(f) = self.try_recv()? {
            return Ok(Some(f));
        }
        if self.wait_readable(timeout)? {
            self.try_recv()
        } else {
            Ok(None)
        }
    }

    /// Handle one received datagram of `n` bytes in `rx_buf`.
    fn accept_datagram(&mut self, n: usize, stamp: Option<u64>) {
        self.counters.packets_received += 1;
        self.rx_decoded.clear();
        match decode_packet(&self.rx_buf[..n], &mut self.rx_decoded) {
            Ok(h) => {
                if let Some(prev) = self.last_rx_seq {
                    self.counters.seq_gaps += u64::from(h.seq_no.wrapping_sub(prev).wrapping_sub(1));
                }
                self.last_rx_seq = Some(h.seq_no);
                self.counters.frames_received += self.rx_decoded.len() as u64;
                if let Some(stamps) = &mut self.rx_stamps {
                    stamps.extend(std::iter::repeat_n(stamp.unwrap_or(0), self.rx_decoded.len()));
                }
                self.rx_frames.extend(self.rx_decoded.drain(..));
            }
            Err(e) => {
                self.counters.malformed += 1;
                self.last_error = Some(e);
            }
        }
    }
}

/// Datagrams one `try_recv` reads at most before it returns.
pub const MAX_DATAGRAMS_PER_RECV: usize = 64;

impl CannelloniUdp {
    fn pop_frame(&mut self) -> Option<CanFrame> {
        let f = self.rx_frames.pop_front()?;
        self.last_rx_stamp = self.rx_stamps.as_mut().and_then(|s| s.pop_front()).filter(|&t| t != 0);
        Some(f)
    }
}

impl CanTransport for CannelloniUdp {
    fn send(&mut self, frame: &CanFrame) -> Result<(), TransportError> {
        let len = encoded_frame_len(frame);
        if !self.tx_frames.is_empty() && (self.tx_bytes + len > self.max_payload || self.tx_frames.len() == u16::MAX as usize) {
            self.flush()?;
        }
        self.tx_frames.push(*frame);
        self.tx_bytes += len;
        Ok(())
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, TransportError> {
        // Bounded: a flood of foreign or malformed datagrams cannot hold the caller; what is
        // left waits for the next call.
        for _ in 0..MAX_DATAGRAMS_PER_RECV {
            if let Some(f) = self.pop_frame() {
                return Ok(Some(f));
            }
            let got = match self.rx_stamps {
                Some(_) => super::kernel_stamp::recv_from(&self.socket, &mut self.rx_buf),
                None => self.socket.recv_from(&mut self.rx_buf).map(|(n, src)| (n, src, None)),
            };
            match got {
                Ok((n, src, stamp)) => {
                    if !self.accept_any_source && src != self.peer {
                        self.counters.foreign += 1;
                        continue;
                    }
                    self.accept_datagram(n, stamp);
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                // An ICMP port-unreachable left over from an earlier send: not fatal.
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {
                    self.counters.recv_errors += 1;
                    continue;
                }
                Err(e) => {
                    self.counters.recv_errors += 1;
                    return Err(e.into());
                }
            }
        }
        Ok(self.pop_frame())
    }

    fn flush(&mut self) -> Result<(), TransportError> {
        if self.tx_frames.is_empty() {
            return Ok(());
        }
        encode_packet(self.seq, &self.tx_frames, &mut self.tx_buf).expect("send() keeps a batch under 65536 frames");
        let n = self.tx_frames.len() as u64;
        self.tx_frames.clear();
        self.tx_bytes = HEADER_LEN;
        self.seq = self.seq.wrapping_add(1);
        loop {
            match self.socket.send_to(&self.tx_buf, self.peer) {
                Ok(_) => {
                    self.counters.packets_sent += 1;
                    self.counters.frames_sent += n;
                    return Ok(());
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    self.counters.send_errors += 1;
                    self.counters.dropped += n;
                    return Err(e.into());
                }
            }
        }
    }

    fn poll_fd(&self) -> Option<std::os::fd::RawFd> {
        Some(self.socket.as_raw_fd())
    }

    fn has_buffered(&self) -> bool {
        !self.rx_frames.is_empty()
    }

    fn counters(&self) -> TransportCounters {
        self.counters
    }
}
