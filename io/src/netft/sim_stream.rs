//! The simulator's RDT thread: hears requests, streams records to the owner at absolute
//! deadlines, and applies the fault injection of [`Faults`](super::sim::Faults) per datagram.

use super::rdt::{Command, Record, Request, RECORD_LEN, STATUS_LATCHED_MONITOR};
use super::sim::{Shared, SimClock, SimConfig, SplitMix64, State, INTERNAL_RATE_HZ, MAX_DROPPED_LOG};
use super::units::CountsPerUnit;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

struct Stream {
    owner: SocketAddr,
    buffered: bool,
    remaining: Option<u32>,
    seq: u32,
    /// Datagrams of this stream so far (the k of [`Faults`]).
    k: u64,
    pending: Vec<u8>,
    held: Option<(Vec<u8>, bool, u32)>,
    next: Instant,
    silent_until: Option<Instant>,
    silence_done: bool,
}

pub(super) struct Streamer {
    socket: UdpSocket,
    period: Duration,
    buffered_records: usize,
    calibration: CountsPerUnit,
    shared: Arc<Shared>,
    epoch: Instant,
    bias: [i32; 6],
    rng: SplitMix64,
    stream: Option<Stream>,
    malformed_turn: usize,
    clock: SimClock,
    /// The host has triggered a record: from then on only the host paces the stream.
    hosted: bool,
}

impl Streamer {
    pub(super) fn new(socket: UdpSocket, config: &SimConfig, shared: Arc<Shared>) -> Streamer {
        Streamer {
            socket,
            period: Duration::from_nanos(1_000_000_000 / u64::from(config.rate_hz)),
            buffered_records: config.buffered_records as usize,
            calibration: config.calibration,
            shared,
            epoch: Instant::now(),
            bias: [0; 6],
            rng: SplitMix64(config.faults.seed),
            stream: None,
            malformed_turn: 0,
            clock: config.clock,
            hosted: false,
        }
    }

    /// Host-paced emission ([`SimClock::External`]): one record now, unless no stream runs or
    /// the sensor is silent.
    pub(super) fn emit_now(&mut self, st: &mut State, now: Instant) {
        self.hosted = true;
        if self.stream.is_some() && !self.silent(now) {
            self.emit(st, now);
        }
    }

    fn silent(&self, now: Instant) -> bool {
        self.stream.as_ref().and_then(|s| s.silent_until).is_some_and(|t| now < t)
    }

    fn requests(&mut self, st: &mut State, buf: &mut [u8], now: Instant) {
        for _ in 0..64 {
            let Ok((n, from)) = self.socket.recv_from(buf) else { return };
            if self.silent(now) {
                st.stats.requests_while_silent += 1;
                continue;
            }
            st.stats.requests += 1;
            let Ok(req) = Request::decode(&buf[..n.min(8)]) else {
                st.stats.bad_requests += 1;
                continue;
            };
            match req.command {
                Command::Stop => {
                    st.stats.stops += 1;
                    self.end_stream(st);
                }
                Command::ResetLatch => {
                    st.stats.latch_resets += 1;
                    st.latched = false;
                }
                Command::SetBias => {
                    st.stats.biases += 1;
                    self.bias = self.calibration.to_counts(st.force);
                }
                start => {
                    st.stats.starts += 1;
                    if st.stats.starts <= st.faults.ignore_starts {
                        st.stats.starts_ignored += 1;
                        continue;
                    }
                    self.end_stream(st);
                    st.stats.owner = Some(from);
                    self.stream = Some(Stream {
                        owner: from,
                        buffered: start == Command::StartBuffered,
                        remaining: (req.sample_count > 0).then_some(req.sample_count),
                        seq: 0,
                        k: 0,
                        pending: Vec::with_capacity(self.buffered_records * RECORD_LEN),
                        held: None,
                        next: now,
                        silent_until: None,
                        silence_done: false,
                    });
                    if self.clock == SimClock::External {
                        // The stream is host-paced: answer the start at once, so a client
                        // that waits for data sees the stream began.
                        self.emit(st, now);
                    }
                }
            }
        }
    }

    /// Ends the stream; a datagram held for reordering never goes out (counted as dropped).
    fn end_stream(&mut self, st: &mut State) {
        if let Some(s) = self.stream.take() {
            if let Some((_, _, seq)) = s.held {
                note_drop(st, seq);
            }
        }
    }

    fn stream_due(&mut self, st: &mut State, now: Instant) {
        let mut burst = 0;
        while let Some(s) = self.stream.as_mut() {
            if now < s.next {
                return;
            }
            s.next += self.period;
            burst += 1;
            if burst > 100 {
                s.next = now + self.period; // too far behind: re-anchor
            }
            if self.silent(now) {
                continue;
            }
            self.emit(st, now);
        }
    }

    fn emit(&mut self, st: &mut State, now: Instant) {
        let ft = (now.duration_since(self.epoch).as_nanos() * u128::from(INTERNAL_RATE_HZ) / 1_000_000_000) as u32;
        let raw = self.calibration.to_counts(st.force);
        let status = st.faults.status | if st.latched { STATUS_LATCHED_MONITOR } else { 0 };
        let Some(s) = self.stream.as_mut() else { return };
        s.seq = s.seq.wrapping_add(1);
        let mut counts = [0i32; 6];
        for i in 0..6 {
            counts[i] = raw[i].saturating_sub(self.bias[i]);
        }
        let record = Record { rdt_sequence: s.seq, ft_sequence: ft, status, counts };
        s.pending.extend_from_slice(&record.encode());
        let last = match s.remaining.as_mut() {
            Some(r) => {
                *r -= 1;
                *r == 0
            }
            None => false,
        };
        if !s.buffered || s.pending.len() >= self.buffered_records * RECORD_LEN || last {
            let datagram = std::mem::take(&mut s.pending);
            // The buffer comes back unless it was held for reordering: no allocation per
            // record in the steady state.
            if let Some(mut buf) = self.deliver(st, datagram) {
                buf.clear();
                if let Some(s) = self.stream.as_mut() {
                    if s.pending.capacity() == 0 {
                        s.pending = buf;
                    }
                }
            }
        }
        if last {
            self.end_stream(st);
        }
    }

    fn deliver(&mut self, st: &mut State, datagram: Vec<u8>) -> Option<Vec<u8>> {
        let f = st.faults.clone();
        let Some(s) = self.stream.as_mut() else { return Some(datagram) };
        s.k += 1;
        let k = s.k;
        let hit = |n: u64| n > 0 && k.is_multiple_of(n);
        let first_seq = u32::from_be_bytes([datagram[0], datagram[1], datagram[2], datagram[3]]);
        let owner = s.owner;
        let bad = hit(f.malformed_every).then(|| {
            const LENGTHS: [usize; 4] = [RECORD_LEN - 1, RECORD_LEN + 1, 1, 2 * RECORD_LEN + 1];
            let len = LENGTHS[self.malformed_turn % LENGTHS.len()];
            self.malformed_turn += 1;
            (0..len).map(|i| datagram.get(i).copied().unwrap_or(0xab)).collect::<Vec<u8>>()
        });
        let mut kept = None;
        if hit(f.drop_every) || (f.loss_rate > 0.0 && self.rng.next_f64() < f.loss_rate) {
            note_drop(st, first_seq);
            kept = Some(datagram);
        } else if hit(f.reorder_every) && s.held.is_none() {
            s.held = Some((datagram, hit(f.duplicate_every), first_seq));
        } else {
            let held = s.held.take();
            self.transmit(st, owner, &datagram, hit(f.duplicate_every));
            if let Some((h, dup, _)) = held {
                self.transmit(st, owner, &h, dup);
                st.stats.reordered += 1;
            }
            kept = Some(datagram);
        }
        if let Some(bad) = bad {
            if self.socket.send_to(&bad, owner).is_ok() {
                st.stats.malformed += 1;
            } else {
                st.stats.send_errors += 1;
            }
        }
        let Some(s) = self.stream.as_mut() else { return kept };
        if let Some(silence) = f.silence {
            if !s.silence_done && k == silence.after_datagrams {
                let now = Instant::now();
                s.silence_done = true;
                s.silent_until = Some(now + silence.duration);
                st.stats.silence_started_at = Some(now);
            }
        }
        kept
    }

    fn transmit(&mut self, st: &mut State, to: SocketAddr, datagram: &[u8], duplicate: bool) {
        // On an unconnected socket an ICMP error from a vanished client is not reported; any
        // send error is counted and streaming goes on.
        if self.socket.send_to(datagram, to).is_err() {
            st.stats.send_errors += 1;
            return;
        }
        st.stats.datagrams_sent += 1;
        st.stats.records_sent += (datagram.len() / RECORD_LEN) as u64;
        let n = datagram.len() - RECORD_LEN;
        let last = [datagram[n], datagram[n + 1], datagram[n + 2], datagram[n + 3]];
        st.stats.last_sent_seq = Some(u32::from_be_bytes(last));
        st.stats.last_sent_at = Some(Instant::now());
        if duplicate {
            if self.socket.send_to(datagram, to).is_ok() {
                st.stats.duplicated += 1;
            } else {
                st.stats.send_errors += 1;
            }
        }
    }
}

/// The simulator's RDT thread: hears requests and, on its own clock, streams. The streamer
/// is shared with [`SimNetFt::trigger`](super::sim::SimNetFt::trigger) for host-paced streams.
pub(super) fn run(streamer: &Mutex<Streamer>) {
    let mut buf = [0u8; 1500];
    loop {
        let mut me = streamer.lock().unwrap_or_else(|e| e.into_inner());
        if me.shared.stop.load(Ordering::Relaxed) {
            return;
        }
        let shared = me.shared.clone();
        let mut st = shared.lock();
        let now = Instant::now();
        me.requests(&mut st, &mut buf, now);
        // Until its host first triggers it, an externally clocked sensor streams on its own
        // clock (start-up: the client sees data, a tare can average).
        let own_clock = me.clock == SimClock::Free || !me.hosted;
        if own_clock {
            me.stream_due(&mut st, now);
        }
        st.stats.streaming = me.stream.is_some();
        drop(st);
        let now = Instant::now();
        let mut wake = now + Duration::from_millis(1);
        if let Some(s) = me.stream.as_ref().filter(|_| own_clock) {
            wake = wake.min(s.next);
        }
        drop(me);
        if wake > now {
            thread::sleep(wake - now);
        }
    }
}

fn note_drop(st: &mut State, seq: u32) {
    st.stats.dropped += 1;
    if st.stats.dropped_sequences.len() < MAX_DROPPED_LOG {
        st.stats.dropped_sequences.push(seq);
    }
}
