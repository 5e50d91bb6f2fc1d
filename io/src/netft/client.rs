//! The Net F/T RDT client: a non-blocking, unconnected UDP socket; starts the stream and
//! retries until data flows, drains the socket on every poll and keeps the newest record,
//! filters by source address, counts everything, converts to N and N·m, and stops the stream
//! on shutdown (and on drop).
//!
//! The socket is never connected: a connected UDP socket turns an ICMP "port unreachable"
//! into an error on the next receive (see docs/protocols.md, Net F/T client), and an
//! unconnected one lets datagrams from other senders be seen, counted and ignored. Any receive
//! error is counted and the poll goes on; nothing here blocks.
//!
//! Time: every decision takes `now` as an argument ([`NetFtClient::poll`], [`NetFtClient::health`],
//! [`NetFtClient::start`]); only [`NetFtClient::wait_for_data`], a start-up convenience, reads the
//! clock itself.

pub use super::config::{NetFtConfig, StreamMode, DEFAULT_MAX_DATAGRAMS_PER_POLL, DEFAULT_START_RETRY};
use super::health::{Health, HealthMonitor};
use super::rdt::{decode_datagram, Command, Request, Status, RECORD_LEN};
use super::sequence::SequenceTracker;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// Receive buffer: room for 255 records, plus one byte to detect a truncated (larger) datagram.
const RECV_BUF: usize = 255 * RECORD_LEN + 1;

/// One record, converted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    pub rdt_sequence: u32,
    pub ft_sequence: u32,
    pub status: u32,
    /// Raw counts as sent (no bias removed).
    pub counts: [i32; 6],
    /// Fx, Fy, Fz in N, Tx, Ty, Tz in N·m, software bias (tare) removed.
    pub wrench: [f64; 6],
    /// The `now` of the poll that received it.
    pub received_at: Instant,
}

/// What the client has seen. Per datagram: `datagrams`, `malformed`, `foreign`,
/// `socket_errors`; per record: the rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Datagrams from the sensor's address (well-formed or not).
    pub datagrams: u64,
    /// Well-formed records from the sensor, duplicates included.
    pub received: u64,
    /// Datagrams from the sensor that are not a whole number of 36-byte records.
    pub malformed: u64,
    /// Datagrams from any other address: ignored.
    pub foreign: u64,
    /// Records skipped by the sequence that never arrived (late arrivals are taken back out).
    pub lost: u64,
    pub duplicate: u64,
    /// Records older than one already received (reordered or stale).
    pub out_of_order: u64,
    /// Times the sequence tracker re-based on a stream restarted behind our back.
    pub resyncs: u64,
    /// Distinct records with status 0x80010000.
    pub warnings: u64,
    /// Distinct records with a fault status (saturation included).
    pub faults: u64,
    /// Receive errors (e.g. a reported ICMP port unreachable); counted, never fatal.
    pub socket_errors: u64,
    /// Requests that could not be sent.
    pub send_errors: u64,
    /// Start requests sent (first and retries).
    pub starts_sent: u64,
}

#[derive(Debug, Clone, Copy)]
struct Tare {
    wanted: u32,
    taken: u32,
    sum: [f64; 6],
}

/// The Net F/T client. See the module documentation.
#[derive(Debug)]
pub struct NetFtClient {
    socket: UdpSocket,
    config: NetFtConfig,
    buf: Box<[u8]>,
    tracker: SequenceTracker,
    monitor: HealthMonitor,
    counters: Counters,
    latest: Option<Reading>,
    streaming: bool,
    last_start: Option<Instant>,
    bias: [f64; 6],
    tare: Option<Tare>,
}

/// SO_RCVBUF (the kernel may cap it at `net.core.rmem_max`).
#[cfg(unix)]
fn set_recv_buffer(socket: &UdpSocket, bytes: usize) -> io::Result<()> {
    use std::os::fd::AsRawFd;
    let value = libc::c_int::try_from(bytes).unwrap_or(libc::c_int::MAX);
    // SAFETY: a valid socket descriptor, and a pointer to a c_int with its correct length.
    let rc = unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&value as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

#[cfg(not(unix))]
fn set_recv_buffer(_socket: &UdpSocket, _bytes: usize) -> io::Result<()> {
    Err(io::Error::new(io::ErrorKind::Unsupported, "recv_buffer_bytes needs a Unix platform"))
}

fn same_endpoint(a: SocketAddr, b: SocketAddr) -> bool {
    a.port() == b.port() && a.ip().to_canonical() == b.ip().to_canonical()
}

impl NetFtClient {
    /// Binds the socket (non-blocking). Sends nothing yet: see [`NetFtClient::start`].
    pub fn new(config: NetFtConfig) -> io::Result<NetFtClient> {
        let socket = UdpSocket::bind(config.bind)?;
        socket.set_nonblocking(true)?;
        if let Some(bytes) = config.recv_buffer_bytes {
            set_recv_buffer(&socket, bytes)?;
        }
        Ok(NetFtClient {
            socket,
            config,
            buf: vec![0u8; RECV_BUF].into_boxed_slice(),
            tracker: SequenceTracker::new(),
            monitor: HealthMonitor::new(config.silence_timeout),
            counters: Counters::default(),
            latest: None,
            streaming: false,
            last_start: None,
            bias: [0.0; 6],
            tare: None,
        })
    }

    pub fn config(&self) -> &NetFtConfig {
        &self.config
    }

    /// The socket's descriptor, readable when a datagram is waiting (for `poll`).
    pub fn poll_fd(&self) -> std::os::fd::RawFd {
        use std::os::fd::AsRawFd;
        self.socket.as_raw_fd()
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    fn send(&mut self, request: Request) -> io::Result<()> {
        match self.socket.send_to(&request.encode(), self.config.sensor) {
            Ok(_) => Ok(()),
            Err(e) => {
                self.counters.send_errors += 1;
                Err(e)
            }
        }
    }

    fn send_start(&mut self, now: Instant) -> io::Result<()> {
        // The sensor restarts `rdt_sequence` at 1 on every start: forget the old baseline.
        self.tracker.reset();
        self.last_start = Some(now);
        self.counters.starts_sent += 1;
        self.send(Request::new(self.config.mode.command(), self.config.sample_count))
    }

    /// Sends the start request and keeps re-sending it from [`poll`](Self::poll) every
    /// `start_retry` while no data flows. A send error is returned but the retries stay armed.
    pub fn start(&mut self, now: Instant) -> io::Result<()> {
        self.streaming = true;
        self.send_start(now)
    }

    /// Sends stop and disarms the retries. Records already in flight are still read by `poll`.
    pub fn stop(&mut self) -> io::Result<()> {
        self.streaming = false;
        self.send(Request::of(Command::Stop))
    }

    /// True between [`start`](Self::start) and [`stop`](Self::stop).
    pub fn is_streaming(&self) -> bool {
        self.streaming
    }

    /// Asks the sensor to tare itself (0x0042): its own bias, applied to the counts it sends.
    pub fn send_bias(&mut self) -> io::Result<()> {
        self.send(Request::of(Command::SetBias))
    }

    /// Asks the sensor to clear a latched monitor condition (0x0041).
    pub fn reset_latch(&mut self) -> io::Result<()> {
        self.send(Request::of(Command::ResetLatch))
    }

    /// Software tare: the mean of the next `samples` distinct healthy records becomes the bias
    /// subtracted from every wrench (until then the previous bias stays). 0 clears the bias.
    pub fn tare(&mut self, samples: u32) {
        if samples == 0 {
            self.bias = [0.0; 6];
            self.tare = None;
        } else {
            self.tare = Some(Tare { wanted: samples, taken: 0, sum: [0.0; 6] });
        }
    }

    /// A tare started by [`tare`](Self::tare) is still collecting.
    pub fn tare_pending(&self) -> bool {
        self.tare.is_some()
    }

    /// The software bias in N and N·m.
    pub fn bias(&self) -> [f64; 6] {
        self.bias
    }

    /// Reads every waiting datagram (up to `max_datagrams_per_poll`), accounts for each record,
    /// and returns the newest record received by this poll, if any. Re-sends the start request
    /// if streaming is wanted and data does not flow. Never blocks; socket errors are counted.
    pub fn poll(&mut self, now: Instant) -> Option<Reading> {
        let mut newest: Option<Reading> = None;
        // Taken out for the loop (an empty box does not allocate) so records can borrow it.
        let mut buf = std::mem::take(&mut self.buf);
        for _ in 0..self.config.max_datagrams_per_poll {
            let (n, from) = match self.socket.recv_from(&mut buf) {
                Ok(r) => r,
                Err(e) => match e.kind() {
                    io::ErrorKind::WouldBlock => break,
                    io::ErrorKind::Interrupted => continue,
                    // ICMP errors, where the platform reports them on an unconnected socket.
                    io::ErrorKind::ConnectionRefused | io::ErrorKind::ConnectionReset => {
                        self.counters.socket_errors += 1;
                        continue;
                    }
                    _ => {
                        self.counters.socket_errors += 1;
                        break;
                    }
                },
            };
            if !same_endpoint(from, self.config.sensor) {
                self.counters.foreign += 1;
                continue;
            }
            self.counters.datagrams += 1;
            // A datagram filling the whole buffer may have been truncated: malformed.
            let records = if n < buf.len() { decode_datagram(&buf[..n]).ok() } else { None };
            let Some(records) = records else {
                self.counters.malformed += 1;
                continue;
            };
            for record in records {
                self.counters.received += 1;
                let event = self.tracker.observe(record.rdt_sequence);
                if !event.is_distinct() {
                    continue;
                }
                let status = record.status_class();
                match status {
                    Status::Healthy => {}
                    Status::LatchedMonitor => self.counters.warnings += 1,
                    Status::Saturation(_) | Status::Fault(_) => self.counters.faults += 1,
                }
                let raw = self.config.calibration.to_si(record.counts);
                if status == Status::Healthy {
                    self.accumulate_tare(raw);
                }
                if !event.is_newest() {
                    continue; // late: counted, but older than what we hold
                }
                self.monitor.on_record(now, record.status);
                let mut wrench = raw;
                for (w, b) in wrench.iter_mut().zip(self.bias) {
                    *w -= b;
                }
                newest = Some(Reading {
                    rdt_sequence: record.rdt_sequence,
                    ft_sequence: record.ft_sequence,
                    status: record.status,
                    counts: record.counts,
                    wrench,
                    received_at: now,
                });
            }
        }
        self.buf = buf;
        if newest.is_some() {
            self.latest = newest;
        }
        self.retry_start(now);
        newest
    }

    fn accumulate_tare(&mut self, raw: [f64; 6]) {
        let Some(t) = self.tare.as_mut() else { return };
        for (s, r) in t.sum.iter_mut().zip(raw) {
            *s += r;
        }
        t.taken += 1;
        if t.taken >= t.wanted {
            let n = f64::from(t.taken);
            self.bias = t.sum.map(|s| s / n);
            self.tare = None;
        }
    }

    /// Before data flowed since the last start: re-send it every `start_retry`. After: only
    /// when `restart_on_silence`, for an endless stream, once the sensor has been silent for
    /// the silence timeout (and at least `start_retry`), i.e. when [`health`](Self::health)
    /// reports it silent; a slow stream configured with a matching timeout is left alone.
    fn retry_start(&mut self, now: Instant) {
        if !self.streaming {
            return;
        }
        let Some(last_start) = self.last_start else { return };
        let last_rx = self.monitor.last_record_at().filter(|r| *r >= last_start);
        let due = match last_rx {
            None => now.saturating_duration_since(last_start) >= self.config.start_retry,
            Some(_) if self.config.sample_count != 0 || !self.config.restart_on_silence => false,
            Some(rx) => {
                let wait = self.config.silence_timeout.max(self.config.start_retry);
                now.saturating_duration_since(rx) >= wait
            }
        };
        if due {
            let _ = self.send_start(now); // counted in send_errors; retried again later
        }
    }

    /// The newest record received so far.
    pub fn latest(&self) -> Option<&Reading> {
        self.latest.as_ref()
    }

    /// Health at `now`: [`Health::Fault`] before the first record, after `silence_timeout`
    /// without a new record, or when the newest record reports a fault; [`Health::Warning`]
    /// for a latched monitor condition.
    pub fn health(&self, now: Instant) -> Health {
        self.monitor.health(now)
    }

    pub fn counters(&self) -> Counters {
        let s = self.tracker.counts();
        Counters { lost: s.lost, duplicate: s.duplicate, out_of_order: s.out_of_order, resyncs: s.resyncs, ..self.counters }
    }

    /// `rdt_sequence` of the record the sequence accounting started from (the first record
    /// after the latest start, or after a resync).
    pub fn sequence_baseline(&self) -> Option<u32> {
        self.tracker.baseline()
    }

    /// Start-up convenience (reads the clock): starts if not started, then polls every
    /// 200 µs until a record arrives or `timeout` passes.
    pub fn wait_for_data(&mut self, timeout: Duration) -> io::Result<Reading> {
        let begin = Instant::now();
        if !self.streaming {
            // A send error here is retried by poll like a lost start.
            let _ = self.start(begin);
        }
        loop {
            let now = Instant::now();
            if let Some(r) = self.poll(now) {
                return Ok(r);
            }
            if now.duration_since(begin) >= timeout {
                return Err(io::Error::new(io::ErrorKind::TimedOut, "no data from the Net F/T"));
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

impl Drop for NetFtClient {
    fn drop(&mut self) {
        if self.streaming {
            let _ = self.stop();
        }
    }
}
