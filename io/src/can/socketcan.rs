//! SocketCAN transport (Linux `can0`, `vcan0`), through the `socketcan` crate, behind the same
//! [`CanTransport`] trait as cannelloni. Writes go straight to the kernel (`flush` has nothing
//! to do); reads never block.
//!
//! The development machine's kernel has no AF_CAN at all: [`af_can_available`] says so, and
//! opening a socket there fails with [`TransportError::NoAfCan`]. The frame conversions
//! (`to_libc_*` / `from_libc_*`) need no kernel support and are tested everywhere.

use super::frame::{CanFrame, FrameError, CANFD_FLAGS_MASK};
use super::{CanTransport, TransportCounters, TransportError};
use ::socketcan::frame::{can_frame_default, canfd_frame_default};
use ::socketcan::{CanFdFrame as ScFdFrame, CanFdSocket, CanFrame as ScFrame, CanRawFrame, CanSocket, Socket};
use std::io;
use std::os::fd::AsRawFd;
use std::time::Duration;

/// Whether this kernel offers CAN sockets: opens (and closes) a raw `AF_CAN` socket.
pub fn af_can_available() -> bool {
    // SAFETY: plain socket(2) call; the descriptor is closed right away.
    let fd = unsafe { libc::socket(libc::AF_CAN, libc::SOCK_RAW | libc::SOCK_CLOEXEC, libc::CAN_RAW) };
    if fd < 0 {
        return false;
    }
    // SAFETY: `fd` is ours and open.
    unsafe { libc::close(fd) };
    true
}

/// A classic frame as the kernel's `can_frame`; `None` for a CAN FD frame.
pub fn to_libc_classic(f: &CanFrame) -> Option<libc::can_frame> {
    if f.is_fd() {
        return None;
    }
    let mut raw = can_frame_default();
    raw.can_id = f.id_word();
    raw.can_dlc = f.len() as u8;
    raw.data[..f.data().len()].copy_from_slice(f.data());
    Some(raw)
}

/// Any frame as the kernel's `canfd_frame` (classic frames keep their flags byte 0; the kernel
/// tells them apart by the write size, so send classic frames with [`to_libc_classic`]).
pub fn to_libc_fd(f: &CanFrame) -> libc::canfd_frame {
    let mut raw = canfd_frame_default();
    raw.can_id = f.id_word();
    raw.len = f.len() as u8;
    raw.flags = if f.is_fd() { f.fd_flags() | libc::CANFD_FDF as u8 } else { 0 };
    raw.data[..f.data().len()].copy_from_slice(f.data());
    raw
}

/// A kernel `can_frame` back into a validated frame.
pub fn from_libc_classic(raw: &libc::can_frame) -> Result<CanFrame, FrameError> {
    let len = raw.can_dlc as usize;
    if len > raw.data.len() {
        return Err(FrameError::TooLong(len));
    }
    CanFrame::from_id_word(raw.can_id, &raw.data[..len])
}

/// A kernel `canfd_frame` (read from an FD socket as FD) back into a validated frame.
pub fn from_libc_fd(raw: &libc::canfd_frame) -> Result<CanFrame, FrameError> {
    let len = raw.len as usize;
    if len > raw.data.len() {
        return Err(FrameError::TooLong(len));
    }
    CanFrame::fd_from_id_word(raw.can_id, &raw.data[..len], raw.flags & CANFD_FLAGS_MASK)
}

enum Sock {
    Classic(CanSocket),
    Fd(CanFdSocket),
}

/// A raw SocketCAN socket bound to one interface, non-blocking.
pub struct SocketCanTransport {
    sock: Sock,
    counters: TransportCounters,
}

impl SocketCanTransport {
    /// Open `ifname` for classic CAN frames.
    pub fn open(ifname: &str) -> Result<Self, TransportError> {
        if !af_can_available() {
            return Err(TransportError::NoAfCan);
        }
        let s = CanSocket::open(ifname)?;
        s.set_nonblocking(true)?;
        Ok(Self { sock: Sock::Classic(s), counters: TransportCounters::default() })
    }

    /// Open `ifname` for classic and CAN FD frames.
    pub fn open_fd(ifname: &str) -> Result<Self, TransportError> {
        if !af_can_available() {
            return Err(TransportError::NoAfCan);
        }
        let s = CanFdSocket::open(ifname)?;
        s.set_nonblocking(true)?;
        Ok(Self { sock: Sock::Fd(s), counters: TransportCounters::default() })
    }

    /// Block up to `timeout` until a frame is waiting.
    pub fn wait_readable(&self, timeout: Duration) -> io::Result<bool> {
        let fd = match &self.sock {
            Sock::Classic(s) => s.as_raw_fd(),
            Sock::Fd(s) => s.as_raw_fd(),
        };
        let mut pfd = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask.
        let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        if r < 0 {
            let e = io::Error::last_os_error();
            return if e.kind() == io::ErrorKind::Interrupted { Ok(false) } else { Err(e) };
        }
        Ok(r > 0)
    }

    fn read_one(&mut self) -> io::Result<Result<CanFrame, FrameError>> {
        match &self.sock {
            Sock::Classic(s) => s.read_raw_frame().map(|raw| from_libc_classic(&raw)),
            Sock::Fd(s) => s.read_raw_frame().map(|raw| match raw {
                CanRawFrame::Classic(c) => from_libc_classic(&c),
                CanRawFrame::Fd(f) => from_libc_fd(&f),
            }),
        }
    }
}

impl CanTransport for SocketCanTransport {
    fn send(&mut self, frame: &CanFrame) -> Result<(), TransportError> {
        let r = match (&self.sock, frame.is_fd()) {
            (Sock::Classic(_), true) => return Err(TransportError::Unsupported("a CAN FD frame on a classic socket")),
            (Sock::Classic(s), false) => s.write_frame(&ScFrame::from(to_libc_classic(frame).expect("classic"))),
            (Sock::Fd(s), false) => s.write_frame(&ScFrame::from(to_libc_classic(frame).expect("classic"))),
            (Sock::Fd(s), true) => s.write_frame(&ScFdFrame::from(to_libc_fd(frame))),
        };
        match r {
            Ok(()) => {
                self.counters.frames_sent += 1;
                self.counters.packets_sent += 1;
                Ok(())
            }
            Err(e) => {
                self.counters.send_errors += 1;
                self.counters.dropped += 1;
                Err(e.into())
            }
        }
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, TransportError> {
        loop {
            match self.read_one() {
                Ok(Ok(f)) => {
                    self.counters.packets_received += 1;
                    self.counters.frames_received += 1;
                    return Ok(Some(f));
                }
                Ok(Err(_)) => {
                    self.counters.packets_received += 1;
                    self.counters.malformed += 1;
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => {
                    self.counters.recv_errors += 1;
                    return Err(e.into());
                }
            }
        }
    }

    fn flush(&mut self) -> Result<(), TransportError> {
        Ok(())
    }

    fn poll_fd(&self) -> Option<std::os::fd::RawFd> {
        use std::os::fd::AsRawFd;
        Some(match &self.sock {
            Sock::Classic(s) => s.as_raw_fd(),
            Sock::Fd(s) => s.as_raw_fd(),
        })
    }

    fn counters(&self) -> TransportCounters {
        self.counters
    }
}
