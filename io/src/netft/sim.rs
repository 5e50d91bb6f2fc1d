//! A simulated Net F/T that speaks the same bytes as the real one: RDT over UDP (start
//! real-time / buffered / multi-unit, stop, bias, reset latch; one owner, the sender of the last
//! start), the calibration endpoints (HTTP `GET /netftapi2.xml`, TCP READCALINFO; see
//! `sim_tcp`), and fault injection ([`Faults`]). Forces are fed through the handle
//! ([`SimNetFt::set_force`]). Threads run until the handle is dropped, which joins them.
//!
//! Not real-time code: one mutex guards the state, the streaming thread sleeps to absolute
//! deadlines (`next += period`) and catches up after a late wake-up, re-anchoring only when
//! more than 100 periods behind.
//!
//! Tolerances (docs/protocols.md, Tolerances: drivers disagree): a request longer than 8 bytes
//! is read from its first 8; multi-unit (0x0004) streams like real-time; stop and bias are
//! accepted from any address, start makes its sender the owner.

use super::sim_stream::Streamer;
use super::sim_tcp;
use super::units::CountsPerUnit;
use std::io;
use std::net::{Ipv4Addr, SocketAddr, TcpListener, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

/// Highest output rate of the real sensor.
pub const MAX_RATE_HZ: u32 = 7000;
/// The sensor's internal sample rate: `ft_sequence` advances at this rate.
pub const INTERNAL_RATE_HZ: u64 = 7000;
/// `SimStats::dropped_sequences` keeps at most this many entries.
pub const MAX_DROPPED_LOG: usize = 65536;

/// A small deterministic generator (SplitMix64) for loss injection and for tests.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Stop sending for a while: after the `after_datagrams`-th datagram of a stream, for
/// `duration`. While silent the sim neither sends nor hears requests (as if unplugged) and its
/// sequence does not advance; afterwards the same stream goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Silence {
    pub after_datagrams: u64,
    pub duration: Duration,
}

/// Fault injection. Datagrams of a stream are numbered k = 1, 2, …; in real-time mode k equals
/// the `rdt_sequence` of the datagram's record. `*_every: n` applies to every k with k % n == 0
/// (0 = off).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Faults {
    /// Random drop probability per datagram (seeded by `seed`).
    pub loss_rate: f64,
    pub seed: u64,
    /// Drop datagram k.
    pub drop_every: u64,
    /// Hold datagram k back and send it after datagram k + 1.
    pub reorder_every: u64,
    /// Send datagram k twice.
    pub duplicate_every: u64,
    /// After datagram k, send a malformed datagram (35, 37, 1 or 73 bytes in turn).
    pub malformed_every: u64,
    /// Status word ORed into every record.
    pub status: u32,
    pub silence: Option<Silence>,
    /// Ignore the first n start requests (a lost start).
    pub ignore_starts: u64,
}

/// Simulator configuration; [`SimConfig::loopback`] gives a loopback one for tests.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// UDP address for RDT (port 0 = ephemeral).
    pub rdt_bind: SocketAddr,
    /// TCP address of the web server (`None`: not served).
    pub http_bind: Option<SocketAddr>,
    /// TCP address of the READCALINFO interface (`None`: not served).
    pub calinfo_bind: Option<SocketAddr>,
    /// Records per second, 1..=7000.
    pub rate_hz: u32,
    /// Records per datagram in buffered mode, 1..=255 (the web setting `comrdtbsiz`).
    pub buffered_records: u32,
    /// What the sensor reports, and how it turns forces into counts.
    pub calibration: CountsPerUnit,
    pub faults: Faults,
    /// Who paces the stream: the simulator's own clock at `rate_hz`, or its host.
    pub clock: SimClock,
}

/// What paces a stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SimClock {
    /// The simulator's thread, at `rate_hz` on absolute deadlines (a real sensor).
    #[default]
    Free,
    /// One record per [`SimNetFt::trigger`] (and one in answer to each start): a host that
    /// steps a model in lock-step gets exactly the record of its step, reproducibly. Before
    /// the first trigger the simulator streams at `rate_hz` on its own (start-up).
    External,
}

impl SimConfig {
    /// Everything on 127.0.0.1 with ephemeral ports, 1000 Hz, 4 records per buffered datagram.
    pub fn loopback(calibration: CountsPerUnit) -> SimConfig {
        let any = SocketAddr::from((Ipv4Addr::LOCALHOST, 0));
        SimConfig {
            rdt_bind: any,
            http_bind: Some(any),
            calinfo_bind: Some(any),
            rate_hz: 1000,
            buffered_records: 4,
            calibration,
            faults: Faults::default(),
            clock: SimClock::Free,
        }
    }
}

/// What the simulator did (totals since it started).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimStats {
    /// Datagrams received on the RDT port (silent periods excluded).
    pub requests: u64,
    pub bad_requests: u64,
    pub requests_while_silent: u64,
    pub starts: u64,
    pub starts_ignored: u64,
    pub stops: u64,
    pub biases: u64,
    pub latch_resets: u64,
    /// Sender of the last honoured start.
    pub owner: Option<SocketAddr>,
    pub streaming: bool,
    /// Good datagrams transmitted (each once; duplicates and malformed ones not included).
    pub datagrams_sent: u64,
    pub records_sent: u64,
    pub last_sent_seq: Option<u32>,
    pub last_sent_at: Option<Instant>,
    /// Datagrams never transmitted (dropped, or held for reordering when the stream ended).
    pub dropped: u64,
    /// `rdt_sequence` of the first record of each dropped datagram (first [`MAX_DROPPED_LOG`]).
    pub dropped_sequences: Vec<u32>,
    pub reordered: u64,
    pub duplicated: u64,
    pub malformed: u64,
    pub send_errors: u64,
    /// When the last silence began: right after the last datagram before it went out.
    pub silence_started_at: Option<Instant>,
    pub http_requests: u64,
    pub calinfo_requests: u64,
}

pub(super) struct State {
    pub(super) force: [f64; 6],
    pub(super) faults: Faults,
    pub(super) latched: bool,
    pub(super) stats: SimStats,
}

pub(super) struct Shared {
    pub(super) stop: AtomicBool,
    state: Mutex<State>,
}

impl Shared {
    pub(super) fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The running simulator. Dropping it stops and joins its threads.
pub struct SimNetFt {
    shared: Arc<Shared>,
    streamer: Arc<Mutex<Streamer>>,
    threads: Vec<JoinHandle<()>>,
    rdt_addr: SocketAddr,
    http_addr: Option<SocketAddr>,
    calinfo_addr: Option<SocketAddr>,
}

impl SimNetFt {
    /// Binds every socket, then starts the threads.
    pub fn start(config: SimConfig) -> io::Result<SimNetFt> {
        if !(1..=MAX_RATE_HZ).contains(&config.rate_hz) {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, "rate_hz must be 1..=7000"));
        }
        if !(1..=255).contains(&config.buffered_records) {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, "buffered_records must be 1..=255"));
        }
        let socket = UdpSocket::bind(config.rdt_bind)?;
        socket.set_nonblocking(true)?;
        let rdt_addr = socket.local_addr()?;
        let bind = |a: Option<SocketAddr>| -> io::Result<Option<TcpListener>> {
            a.map(|a| {
                let l = TcpListener::bind(a)?;
                l.set_nonblocking(true)?;
                Ok(l)
            })
            .transpose()
        };
        let http = bind(config.http_bind)?;
        let calinfo = bind(config.calinfo_bind)?;
        let http_addr = http.as_ref().map(TcpListener::local_addr).transpose()?;
        let calinfo_addr = calinfo.as_ref().map(TcpListener::local_addr).transpose()?;
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            state: Mutex::new(State { force: [0.0; 6], faults: config.faults.clone(), latched: false, stats: SimStats::default() }),
        });
        let mut threads = Vec::new();
        let streamer = Arc::new(Mutex::new(Streamer::new(socket, &config, shared.clone())));
        let s = streamer.clone();
        threads.push(thread::Builder::new().name("sim-netft-rdt".into()).spawn(move || super::sim_stream::run(&s))?);
        if http.is_some() || calinfo.is_some() {
            let (s, cal, rate, buf) = (shared.clone(), config.calibration, config.rate_hz, config.buffered_records);
            let f = move || sim_tcp::serve(http, calinfo, s, cal, rate, buf);
            threads.push(thread::Builder::new().name("sim-netft-tcp".into()).spawn(f)?);
        }
        Ok(SimNetFt { shared, streamer, threads, rdt_addr, http_addr, calinfo_addr })
    }

    /// Where to send RDT requests (and where records come from).
    pub fn rdt_addr(&self) -> SocketAddr {
        self.rdt_addr
    }
    pub fn http_addr(&self) -> Option<SocketAddr> {
        self.http_addr
    }
    pub fn calinfo_addr(&self) -> Option<SocketAddr> {
        self.calinfo_addr
    }

    /// The wrench the sensor measures from now on: Fx, Fy, Fz in N, Tx, Ty, Tz in N·m.
    pub fn set_force(&self, wrench: [f64; 6]) {
        self.shared.lock().force = wrench;
    }

    /// With [`SimClock::External`]: measure `wrench` now and send its record to the stream's
    /// owner before returning (nothing when no stream runs). Fault injection applies as usual.
    pub fn trigger(&self, wrench: [f64; 6]) {
        let mut streamer = self.streamer.lock().unwrap_or_else(|e| e.into_inner());
        let mut st = self.shared.lock();
        st.force = wrench;
        streamer.emit_now(&mut st, Instant::now());
    }

    /// Replace the fault injection (applies from the next datagram).
    pub fn set_faults(&self, faults: Faults) {
        self.shared.lock().faults = faults;
    }

    /// Latch a monitor condition: status 0x80010000 until a reset-latch request.
    pub fn trip_monitor(&self) {
        self.shared.lock().latched = true;
    }

    pub fn stats(&self) -> SimStats {
        self.shared.lock().stats.clone()
    }
}

impl Drop for SimNetFt {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
