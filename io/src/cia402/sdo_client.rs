//! SDO expedited client for one node: a queue of jobs, one transfer in flight, a deadline per
//! transfer, a few retries on timeout (an expedited transfer is idempotent), then an abort
//! `0x05040000` to the server and a `TimedOut` outcome. Pure: time comes in as `now`.

use super::cob::{frame, COB_SDO_RX};
use super::sdo::{abort, SdoParseError, SdoRequest, SdoResponse};
use crate::can::CanFrame;
use std::collections::VecDeque;
use std::time::Duration;

/// What a job does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoOp {
    /// Expedited download of `len` (1..=4) bytes.
    Download { data: [u8; 4], len: u8 },
    /// Expedited upload.
    Upload,
}

/// One transfer to run. `tag` is the caller's (e.g. a start-up step number).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SdoJob {
    pub index: u16,
    pub sub: u8,
    pub op: SdoOp,
    pub tag: u16,
}

impl SdoJob {
    fn down(index: u16, sub: u8, bytes: &[u8]) -> Self {
        let mut data = [0u8; 4];
        data[..bytes.len()].copy_from_slice(bytes);
        Self { index, sub, op: SdoOp::Download { data, len: bytes.len() as u8 }, tag: 0 }
    }
    /// Download an i8 (command 0x2F).
    pub fn write_i8(index: u16, sub: u8, v: i8) -> Self {
        Self::down(index, sub, &v.to_le_bytes())
    }
    /// Download a u8 (command 0x2F).
    pub fn write_u8(index: u16, sub: u8, v: u8) -> Self {
        Self::down(index, sub, &[v])
    }
    /// Download a u16 (command 0x2B).
    pub fn write_u16(index: u16, sub: u8, v: u16) -> Self {
        Self::down(index, sub, &v.to_le_bytes())
    }
    /// Download an i16 (command 0x2B).
    pub fn write_i16(index: u16, sub: u8, v: i16) -> Self {
        Self::down(index, sub, &v.to_le_bytes())
    }
    /// Download a u32 (command 0x23).
    pub fn write_u32(index: u16, sub: u8, v: u32) -> Self {
        Self::down(index, sub, &v.to_le_bytes())
    }
    /// Upload (command 0x40).
    pub fn read(index: u16, sub: u8) -> Self {
        Self { index, sub, op: SdoOp::Upload, tag: 0 }
    }
    /// The same job with a tag.
    pub fn tagged(mut self, tag: u16) -> Self {
        self.tag = tag;
        self
    }
    fn request(&self) -> SdoRequest {
        match self.op {
            SdoOp::Download { data, len } => SdoRequest::Download { index: self.index, sub: self.sub, data, len },
            SdoOp::Upload => SdoRequest::Upload { index: self.index, sub: self.sub },
        }
    }
}

/// How a job ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoOutcome {
    /// Download acknowledged.
    Downloaded,
    /// Upload answered with `len` bytes (little-endian in `data`).
    Uploaded { data: [u8; 4], len: u8 },
    /// The server aborted with this code.
    Aborted(u32),
    /// No answer after all retries.
    TimedOut,
    /// The server answered with the wrong kind of response or an unsupported (segmented)
    /// one; the client sent an abort `0x05040001`.
    Protocol,
}

impl SdoOutcome {
    /// An upload's value as u32 (zero-extended).
    pub fn value_u32(&self) -> Option<u32> {
        match *self {
            SdoOutcome::Uploaded { data, .. } => Some(u32::from_le_bytes(data)),
            _ => None,
        }
    }
    /// Succeeded.
    pub fn is_ok(&self) -> bool {
        matches!(self, SdoOutcome::Downloaded | SdoOutcome::Uploaded { .. })
    }
}

/// A finished job.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SdoCompletion {
    pub job: SdoJob,
    pub outcome: SdoOutcome,
}

/// Client counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SdoCounters {
    pub requests_sent: u64,
    pub retries: u64,
    pub timeouts: u64,
    pub aborts_received: u64,
    /// Responses with no transfer in flight, or for another object.
    pub unexpected: u64,
    /// Responses that did not parse.
    pub malformed: u64,
}

#[derive(Debug, Clone, Copy)]
struct InFlight {
    job: SdoJob,
    deadline: Duration,
    attempts: u8,
}

/// SDO client for one node.
#[derive(Debug, Clone)]
pub struct SdoClient {
    node: u8,
    timeout: Duration,
    retries: u8,
    queue: VecDeque<SdoJob>,
    in_flight: Option<InFlight>,
    counters: SdoCounters,
}

impl SdoClient {
    /// A client for `node`: each try waits `timeout`, a timed-out transfer is retried `retries`
    /// times.
    pub fn new(node: u8, timeout: Duration, retries: u8) -> Self {
        Self { node, timeout, retries, queue: VecDeque::new(), in_flight: None, counters: SdoCounters::default() }
    }

    /// Queue a job.
    pub fn push(&mut self, job: SdoJob) {
        self.queue.push_back(job);
    }

    /// Drop every queued job and the one in flight (no abort is sent).
    pub fn clear(&mut self) {
        self.queue.clear();
        self.in_flight = None;
    }

    /// Nothing queued and nothing in flight.
    pub fn is_idle(&self) -> bool {
        self.queue.is_empty() && self.in_flight.is_none()
    }

    /// Counters.
    pub fn counters(&self) -> SdoCounters {
        self.counters
    }

    fn send(&mut self, job: SdoJob, out: &mut Vec<CanFrame>) {
        out.push(frame(COB_SDO_RX + self.node as u16, &job.request().encode()));
        self.counters.requests_sent += 1;
    }

    fn send_abort(&mut self, job: &SdoJob, code: u32, out: &mut Vec<CanFrame>) {
        let req = SdoRequest::Abort { index: job.index, sub: job.sub, code };
        out.push(frame(COB_SDO_RX + self.node as u16, &req.encode()));
    }

    /// Handle timeouts and start the next job; frames to send go to `out`. Returns a job
    /// that timed out for good, if any.
    pub fn poll(&mut self, now: Duration, out: &mut Vec<CanFrame>) -> Option<SdoCompletion> {
        let mut done = None;
        if let Some(mut f) = self.in_flight {
            if now >= f.deadline {
                if f.attempts <= self.retries {
                    f.attempts += 1;
                    f.deadline = now + self.timeout;
                    self.counters.retries += 1;
                    self.in_flight = Some(f);
                    self.send(f.job, out);
                } else {
                    self.counters.timeouts += 1;
                    self.send_abort(&f.job, abort::TIMEOUT, out);
                    self.in_flight = None;
                    done = Some(SdoCompletion { job: f.job, outcome: SdoOutcome::TimedOut });
                }
            }
        }
        if self.in_flight.is_none() {
            if let Some(job) = self.queue.pop_front() {
                self.in_flight = Some(InFlight { job, deadline: now + self.timeout, attempts: 1 });
                self.send(job, out);
            }
        }
        done
    }

    /// Handle a frame from the server (COB-ID 0x580 + node). Frames to send (an abort on a
    /// protocol error) go to `out`. Returns the finished job, if this frame finished one.
    /// `Err(SdoParseError::Malformed)` when the frame is malformed (also counted here).
    pub fn on_response(&mut self, data: &[u8], out: &mut Vec<CanFrame>) -> Result<Option<SdoCompletion>, SdoParseError> {
        let parsed = SdoResponse::parse(data);
        let (index, sub) = match parsed {
            Ok(SdoResponse::DownloadAck { index, sub })
            | Ok(SdoResponse::Upload { index, sub, .. })
            | Ok(SdoResponse::Abort { index, sub, .. })
            | Err(SdoParseError::Unsupported { index, sub }) => (index, sub),
            Err(SdoParseError::Malformed) => {
                self.counters.malformed += 1;
                return Err(SdoParseError::Malformed);
            }
        };
        let Some(f) = self.in_flight else {
            self.counters.unexpected += 1;
            return Ok(None);
        };
        if (index, sub) != (f.job.index, f.job.sub) {
            self.counters.unexpected += 1;
            return Ok(None);
        }
        let outcome = match (parsed, f.job.op) {
            (Ok(SdoResponse::DownloadAck { .. }), SdoOp::Download { .. }) => SdoOutcome::Downloaded,
            (Ok(SdoResponse::Upload { data, len, .. }), SdoOp::Upload) => SdoOutcome::Uploaded { data, len },
            (Ok(SdoResponse::Abort { code, .. }), _) => {
                self.counters.aborts_received += 1;
                SdoOutcome::Aborted(code)
            }
            _ => {
                self.send_abort(&f.job, abort::BAD_COMMAND, out);
                SdoOutcome::Protocol
            }
        };
        self.in_flight = None;
        Ok(Some(SdoCompletion { job: f.job, outcome }))
    }
}
