//! CAN frames and the two CAN transports of docs/protocols.md, CAN transports: SocketCAN (Linux
//! `can0` / `vcan0`; absent on the development machine, whose kernel has no AF_CAN) and
//! cannelloni CAN-over-UDP, which runs anywhere. Both sit behind [`CanTransport`], so the
//! CiA 402 master and the simulated drives never know which one carries their frames.

pub mod cannelloni;
pub mod cannelloni_udp;
pub mod frame;
pub mod kernel_stamp;
pub mod socketcan;

pub use cannelloni::{fuzz_cannelloni, CannelloniError};
pub use cannelloni_udp::CannelloniUdp;
pub use frame::{CanFrame, FrameError};
pub use socketcan::{af_can_available, SocketCanTransport};

use std::fmt;

/// What moves CAN frames. `send` may batch (cannelloni does, until `flush`); `try_recv`
/// never blocks; `flush` pushes out whatever `send` batched. Call `flush` once per period.
pub trait CanTransport {
    /// Queue (or write) one frame.
    fn send(&mut self, frame: &CanFrame) -> Result<(), TransportError>;
    /// The next received frame, `Ok(None)` when nothing is waiting. Malformed input is
    /// counted (see [`TransportCounters::malformed`]) and skipped, never returned.
    fn try_recv(&mut self) -> Result<Option<CanFrame>, TransportError>;
    /// Send everything batched so far.
    fn flush(&mut self) -> Result<(), TransportError>;
    /// Counters since the transport was opened.
    fn counters(&self) -> TransportCounters;
    /// The descriptor that becomes readable when frames arrive, for a caller that sleeps in
    /// `poll` until then (`None`: poll `try_recv` instead).
    fn poll_fd(&self) -> Option<std::os::fd::RawFd> {
        None
    }
    /// Frames already decoded and waiting (a cannelloni datagram carries several): the
    /// descriptor will not signal them.
    fn has_buffered(&self) -> bool {
        false
    }
}

/// Counters every transport keeps (fields a transport has no use for stay 0).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TransportCounters {
    /// Frames handed to the wire (after a successful flush for batching transports).
    pub frames_sent: u64,
    /// Frames received and accepted.
    pub frames_received: u64,
    /// Datagrams sent (cannelloni) or frames written (SocketCAN).
    pub packets_sent: u64,
    /// Datagrams received from the peer (cannelloni) or frames read (SocketCAN).
    pub packets_received: u64,
    /// Received input refused as malformed (a whole cannelloni packet counts once).
    pub malformed: u64,
    /// Datagrams from a source other than the configured peer, dropped.
    pub foreign: u64,
    /// Sequence numbers skipped by the peer (cannelloni; informative only).
    pub seq_gaps: u64,
    /// Sends that failed.
    pub send_errors: u64,
    /// Receives that failed with an error other than "nothing waiting".
    pub recv_errors: u64,
    /// Frames lost because their send failed.
    pub dropped: u64,
}

/// Why a transport call failed.
#[derive(Debug)]
pub enum TransportError {
    /// The operating system said no.
    Io(std::io::Error),
    /// The kernel has no CAN sockets (AF_CAN missing).
    NoAfCan,
    /// The transport cannot carry this frame (e.g. CAN FD on a classic SocketCAN socket).
    Unsupported(&'static str),
}

impl fmt::Display for TransportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TransportError::Io(e) => write!(f, "CAN transport I/O: {e}"),
            TransportError::NoAfCan => write!(f, "this kernel has no CAN sockets (AF_CAN)"),
            TransportError::Unsupported(what) => write!(f, "CAN transport cannot carry {what}"),
        }
    }
}

impl std::error::Error for TransportError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            TransportError::Io(e) => Some(e),
            _ => None,
        }
    }
}

impl From<std::io::Error> for TransportError {
    fn from(e: std::io::Error) -> Self {
        TransportError::Io(e)
    }
}
