//! An external base-pose input for real rigs (a motion-capture system, a localisation node):
//! one UDP datagram per measurement, in a fixed little-endian layout any sender can write
//! (docs/protocols.md, "Pose input"). The IO process re-anchors a WMM's odometry on each new
//! pose; when the stream goes silent it carries on from odometry alone, and says so.
//!
//! Datagram, 48 bytes: `b"CPOS"`, version `u16` = 1, `u16` 0, sequence `u32`, `u32` 0, the
//! sender's stamp `u64` (ns, informative), then `x`, `y` (m) and `φ` (rad) as `f64`: the
//! base CM's pose in the world frame.

use nalgebra::Vector3;
use std::net::{IpAddr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

pub const POSE_MAGIC: [u8; 4] = *b"CPOS";
pub const POSE_VERSION: u16 = 1;
pub const POSE_LEN: usize = 48;

/// One pose measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseDatagram {
    pub seq: u32,
    pub stamp_ns: u64,
    /// `(x_c, y_c, φ)`.
    pub pose: Vector3<f64>,
}

/// Why a datagram is not a pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PoseError {
    #[error("{0} bytes, a pose datagram has {POSE_LEN}")]
    Length(usize),
    #[error("magic {0:02x?}, not \"CPOS\"")]
    Magic([u8; 4]),
    #[error("version {0}, this reads version {POSE_VERSION}")]
    Version(u16),
    #[error("a pose value is not finite")]
    NotFinite,
}

impl PoseDatagram {
    pub fn encode(&self) -> [u8; POSE_LEN] {
        let mut b = [0u8; POSE_LEN];
        b[..4].copy_from_slice(&POSE_MAGIC);
        b[4..6].copy_from_slice(&POSE_VERSION.to_le_bytes());
        b[8..12].copy_from_slice(&self.seq.to_le_bytes());
        b[16..24].copy_from_slice(&self.stamp_ns.to_le_bytes());
        for (k, v) in self.pose.iter().enumerate() {
            b[24 + 8 * k..32 + 8 * k].copy_from_slice(&v.to_le_bytes());
        }
        b
    }

    pub fn decode(b: &[u8]) -> Result<PoseDatagram, PoseError> {
        if b.len() != POSE_LEN {
            return Err(PoseError::Length(b.len()));
        }
        let magic: [u8; 4] = b[..4].try_into().unwrap_or_default();
        if magic != POSE_MAGIC {
            return Err(PoseError::Magic(magic));
        }
        let version = u16::from_le_bytes([b[4], b[5]]);
        if version != POSE_VERSION {
            return Err(PoseError::Version(version));
        }
        let f = |k: usize| f64::from_le_bytes(b[24 + 8 * k..32 + 8 * k].try_into().unwrap_or_default());
        let pose = Vector3::new(f(0), f(1), f(2));
        if !pose.iter().all(|v| v.is_finite()) {
            return Err(PoseError::NotFinite);
        }
        let seq = u32::from_le_bytes(b[8..12].try_into().unwrap_or_default());
        let stamp_ns = u64::from_le_bytes(b[16..24].try_into().unwrap_or_default());
        Ok(PoseDatagram { seq, stamp_ns, pose })
    }
}

/// What the pose input counted.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PoseCounters {
    pub received: u64,
    pub malformed: u64,
    /// Older than (or the same as) one already taken, by less than [`RESTART_GAP`]: not used.
    pub out_of_order: u64,
    /// A sequence number far behind the last one (the sender started over), or any after a
    /// silence: taken, and counted.
    pub restarts: u64,
    /// From another address than the configured source: not used.
    pub foreign: u64,
    /// Newer datagrams that arrived in the same read as a later one: superseded.
    pub superseded: u64,
    /// Times the stream went silent past its timeout (the robot then ran on odometry alone).
    pub silences: u64,
    pub socket_errors: u64,
}

/// Datagrams read per poll at most (a flood cannot hold the loop).
const MAX_PER_POLL: usize = 64;

/// A sequence number this far behind the last one taken is a sender that started over (a
/// restarted motion-capture node), not a late datagram.
pub const RESTART_GAP: u32 = 1024;

/// Who may send poses: an address, and a port if given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoseSource {
    pub ip: IpAddr,
    pub port: Option<u16>,
}

impl PoseSource {
    fn admits(&self, from: SocketAddr) -> bool {
        from.ip() == self.ip && self.port.is_none_or(|p| p == from.port())
    }
}

/// The receiving end: a non-blocking socket, the newest pose per poll.
#[derive(Debug)]
pub struct PoseInput {
    socket: UdpSocket,
    timeout: Duration,
    source: Option<PoseSource>,
    last_seq: Option<u32>,
    last_at: Option<Instant>,
    silent: bool,
    counters: PoseCounters,
}

impl PoseInput {
    /// Listens on `bind` for poses from `source` (any sender if `None`); silence for longer
    /// than `timeout` counts as the stream lost.
    pub fn bind(bind: SocketAddr, timeout: Duration, source: Option<PoseSource>) -> std::io::Result<PoseInput> {
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        Ok(PoseInput { socket, timeout, source, last_seq: None, last_at: None, silent: false, counters: PoseCounters::default() })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// The newest pose that arrived since the last poll, if any. A sequence number at or
    /// up to [`RESTART_GAP`] behind the last one taken (modulo wrap) is out of order and
    /// dropped; further behind, or after a silence, the sender started over: taken.
    pub fn poll(&mut self, now: Instant) -> Option<PoseDatagram> {
        let mut buf = [0u8; 128];
        let mut newest: Option<PoseDatagram> = None;
        let mut restarted = false;
        for _ in 0..MAX_PER_POLL {
            match self.socket.recv_from(&mut buf) {
                Ok((_, from)) if self.source.is_some_and(|s| !s.admits(from)) => self.counters.foreign += 1,
                Ok((n, _)) => match PoseDatagram::decode(&buf[..n]) {
                    Ok(d) => {
                        // Behind `s` by 0..RESTART_GAP: late (or a duplicate).
                        let late = |s: u32| s.wrapping_sub(d.seq) < RESTART_GAP;
                        let reference = newest.map(|p| p.seq).or(self.last_seq.filter(|_| !self.silent));
                        match reference {
                            Some(s) if late(s) => self.counters.out_of_order += 1,
                            Some(s) => {
                                // Far behind: the sender started over (ahead is just newer).
                                restarted |= s.wrapping_sub(d.seq) <= u32::MAX / 2;
                                self.counters.superseded += u64::from(newest.is_some());
                                newest = Some(d);
                            }
                            None => {
                                restarted |= self.last_seq.is_some();
                                newest = Some(d);
                            }
                        }
                    }
                    Err(_) => self.counters.malformed += 1,
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(_) => {
                    self.counters.socket_errors += 1;
                    break;
                }
            }
        }
        if let Some(d) = newest {
            self.counters.received += 1;
            self.counters.restarts += u64::from(restarted);
            self.last_seq = Some(d.seq);
            self.last_at = Some(now);
            self.silent = false;
        } else if !self.silent && self.last_at.is_some_and(|t| now.saturating_duration_since(t) > self.timeout) {
            self.silent = true;
            self.counters.silences += 1;
        }
        newest
    }

    /// The stream is silent past its timeout, or has not begun.
    pub fn silent(&self) -> bool {
        self.silent || self.last_at.is_none()
    }

    pub fn counters(&self) -> PoseCounters {
        self.counters
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_configured_source_is_heard() {
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
        let source = PoseSource { ip: "127.0.0.1".parse().unwrap(), port: Some(tx.local_addr().unwrap().port()) };
        let mut input = PoseInput::bind("127.0.0.1:0".parse().unwrap(), Duration::from_secs(1), Some(source)).unwrap();
        let to = input.local_addr().unwrap();
        let d = |seq: u32, x: f64| PoseDatagram { seq, stamp_ns: 0, pose: Vector3::new(x, 0.0, 0.0) }.encode();
        stranger.send_to(&d(50, 7.0), to).unwrap();
        tx.send_to(&d(1, 1.0), to).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(input.poll(Instant::now()).map(|p| p.pose.x), Some(1.0));
        assert_eq!(input.counters().foreign, 1);
    }

    #[test]
    fn a_datagram_round_trips_and_bad_ones_say_why() {
        let d = PoseDatagram { seq: 7, stamp_ns: 123_456_789, pose: Vector3::new(1.5, -2.25, 0.125) };
        let b = d.encode();
        assert_eq!(&b[..4], b"CPOS");
        assert_eq!(PoseDatagram::decode(&b), Ok(d));
        assert_eq!(PoseDatagram::decode(&b[..47]), Err(PoseError::Length(47)));
        let mut bad = b;
        bad[0] = b'X';
        assert!(matches!(PoseDatagram::decode(&bad), Err(PoseError::Magic(_))));
        let mut v2 = b;
        v2[4] = 2;
        assert_eq!(PoseDatagram::decode(&v2), Err(PoseError::Version(2)));
        let nan = PoseDatagram { pose: Vector3::new(f64::NAN, 0.0, 0.0), ..d }.encode();
        assert_eq!(PoseDatagram::decode(&nan), Err(PoseError::NotFinite));
    }

    /// docs/protocols.md's test vector (the bytes Python's `struct.pack("<HHIIQddd", …)`
    /// after `b"CPOS"` gives).
    #[test]
    fn the_documented_test_vector() {
        let want: Vec<u8> = "43 50 4f 53 01 00 00 00 07 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 \
                             00 00 00 00 00 00 f0 3f 00 00 00 00 00 00 00 40 00 00 00 00 00 00 e0 3f"
            .split_whitespace()
            .map(|h| u8::from_str_radix(h, 16).unwrap())
            .collect();
        let d = PoseDatagram { seq: 7, stamp_ns: 0, pose: Vector3::new(1.0, 2.0, 0.5) };
        assert_eq!(d.encode().to_vec(), want);
    }

    #[test]
    fn the_newest_in_order_pose_is_taken_and_silence_is_counted_once() {
        let mut input = PoseInput::bind("127.0.0.1:0".parse().unwrap(), Duration::from_millis(50), None).unwrap();
        let to = input.local_addr().unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let send = |seq: u32, x: f64| tx.send_to(&PoseDatagram { seq, stamp_ns: 0, pose: Vector3::new(x, 0.0, 0.0) }.encode(), to).unwrap();
        assert!(input.silent(), "silent until the first pose");
        for (seq, x) in [(10, 1.0), (11, 2.0), (9, 9.0)] {
            send(seq, x);
        }
        tx.send_to(b"garbage", to).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        let t0 = Instant::now();
        let got = input.poll(t0).expect("a pose");
        assert_eq!((got.seq, got.pose.x), (11, 2.0));
        let c = input.counters();
        assert_eq!((c.received, c.superseded, c.out_of_order, c.malformed), (1, 1, 1, 1), "{c:?}");
        send(11, 5.0); // the same again: not newer
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(input.poll(t0), None);
        assert_eq!(input.counters().out_of_order, 2);
        assert!(!input.silent());
        for dt in [100, 200] {
            assert_eq!(input.poll(t0 + Duration::from_millis(dt)), None);
        }
        assert!(input.silent());
        assert_eq!(input.counters().silences, 1, "one silence, however long");
        // After the silence the sender starts over at 0: taken, counted as a restart.
        send(0, 4.0);
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(input.poll(t0 + Duration::from_millis(300)).map(|d| d.seq), Some(0));
        assert_eq!(input.counters().restarts, 1);
        // Wrapping sequence numbers are in order: u32::MAX is 1 behind 0, late.
        send(u32::MAX, 1.0);
        std::thread::sleep(Duration::from_millis(20));
        assert!(input.poll(t0 + Duration::from_millis(300)).is_none());
        // A sender restarted without a silence in between: far behind is a restart too.
        for seq in [1, 2, 5000] {
            send(seq, 1.0);
            std::thread::sleep(Duration::from_millis(5));
            assert!(input.poll(t0 + Duration::from_millis(300)).is_some());
        }
        send(3, 9.0);
        std::thread::sleep(Duration::from_millis(20));
        assert_eq!(input.poll(t0 + Duration::from_millis(300)).map(|d| d.pose.x), Some(9.0), "4997 behind: started over");
        assert_eq!(input.counters().restarts, 2);
        assert!(!input.silent());
    }
}
