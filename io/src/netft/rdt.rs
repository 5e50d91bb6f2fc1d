//! RDT wire format (docs/protocols.md, Net F/T; thesis §7.3.1): the 8-byte request, the 36-byte
//! record, the status word and wrap-safe sequence arithmetic. Pure functions on bytes: no
//! sockets, no clocks, no allocation, so everything here is fuzzable and usable in the
//! real-time path.

use std::fmt;

/// UDP port the sensor listens on for RDT requests and sends records from.
pub const RDT_PORT: u16 = 49152;
/// First two bytes of every request (and of the TCP calibration reply).
pub const HEADER: u16 = 0x1234;
/// Length of an RDT request.
pub const REQUEST_LEN: usize = 8;
/// Length of one RDT record.
pub const RECORD_LEN: usize = 36;

/// Status word 0x80010000: error summary (bit 31) + monitor condition latched (bit 16).
/// A warning, cleared by [`Command::ResetLatch`].
pub const STATUS_LATCHED_MONITOR: u32 = 0x8001_0000;
/// Bit 31: error summary.
pub const STATUS_ERROR_SUMMARY: u32 = 0x8000_0000;
/// Bit 17: transducer saturation / A-D error.
pub const STATUS_SATURATION: u32 = 0x0002_0000;

/// RDT command codes (docs/protocols.md, RDT request).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// 0x0000: stop streaming.
    Stop,
    /// 0x0002: start real-time streaming (one record per datagram).
    StartRealtime,
    /// 0x0003: start buffered streaming (several records per datagram).
    StartBuffered,
    /// 0x0004: start multi-unit synchronised streaming.
    StartMultiUnit,
    /// 0x0041: reset the threshold (monitor) latch.
    ResetLatch,
    /// 0x0042: set the sensor's software bias (tare).
    SetBias,
}

impl Command {
    /// Every command, for tests and fuzzing.
    pub const ALL: [Command; 6] =
        [Command::Stop, Command::StartRealtime, Command::StartBuffered, Command::StartMultiUnit, Command::ResetLatch, Command::SetBias];

    /// The 16-bit code on the wire.
    pub const fn code(self) -> u16 {
        match self {
            Command::Stop => 0x0000,
            Command::StartRealtime => 0x0002,
            Command::StartBuffered => 0x0003,
            Command::StartMultiUnit => 0x0004,
            Command::ResetLatch => 0x0041,
            Command::SetBias => 0x0042,
        }
    }

    /// The command with this code, if it is one we know.
    pub const fn from_code(code: u16) -> Option<Command> {
        match code {
            0x0000 => Some(Command::Stop),
            0x0002 => Some(Command::StartRealtime),
            0x0003 => Some(Command::StartBuffered),
            0x0004 => Some(Command::StartMultiUnit),
            0x0041 => Some(Command::ResetLatch),
            0x0042 => Some(Command::SetBias),
            _ => None,
        }
    }

    /// True for the three commands that start a stream.
    pub const fn is_start(self) -> bool {
        matches!(self, Command::StartRealtime | Command::StartBuffered | Command::StartMultiUnit)
    }
}

/// One RDT request: `u16 0x1234, u16 command, u32 sample_count` (big-endian).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Request {
    pub command: Command,
    /// Records to send; 0 = stream until stopped. Ignored by the sensor for non-start commands.
    pub sample_count: u32,
}

/// Why bytes are not an RDT request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RequestError {
    WrongLength(usize),
    BadHeader(u16),
    UnknownCommand(u16),
}

impl fmt::Display for RequestError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RequestError::WrongLength(n) => write!(f, "RDT request is {n} bytes, not {REQUEST_LEN}"),
            RequestError::BadHeader(h) => write!(f, "RDT request header 0x{h:04x}, not 0x1234"),
            RequestError::UnknownCommand(c) => write!(f, "unknown RDT command 0x{c:04x}"),
        }
    }
}

impl std::error::Error for RequestError {}

impl Request {
    pub const fn new(command: Command, sample_count: u32) -> Request {
        Request { command, sample_count }
    }

    /// `command` with sample count 0 (stream until stopped / not applicable).
    pub const fn of(command: Command) -> Request {
        Request { command, sample_count: 0 }
    }

    /// The 8 bytes on the wire.
    pub fn encode(&self) -> [u8; REQUEST_LEN] {
        let mut b = [0u8; REQUEST_LEN];
        b[0..2].copy_from_slice(&HEADER.to_be_bytes());
        b[2..4].copy_from_slice(&self.command.code().to_be_bytes());
        b[4..8].copy_from_slice(&self.sample_count.to_be_bytes());
        b
    }

    /// Strict decoding: exactly 8 bytes, header 0x1234, a known command.
    pub fn decode(data: &[u8]) -> Result<Request, RequestError> {
        let b: &[u8; REQUEST_LEN] = data.try_into().map_err(|_| RequestError::WrongLength(data.len()))?;
        let header = u16::from_be_bytes([b[0], b[1]]);
        if header != HEADER {
            return Err(RequestError::BadHeader(header));
        }
        let code = u16::from_be_bytes([b[2], b[3]]);
        let command = Command::from_code(code).ok_or(RequestError::UnknownCommand(code))?;
        Ok(Request { command, sample_count: u32::from_be_bytes([b[4], b[5], b[6], b[7]]) })
    }
}

/// One RDT record as it travels: sequence numbers, status and the six values in counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Record {
    /// Position in the current stream, 1 for the first record after a start; +1 per record.
    pub rdt_sequence: u32,
    /// The sensor's internal sample counter (advances at its internal rate; a timestamp).
    pub ft_sequence: u32,
    /// Status word; see [`Status`].
    pub status: u32,
    /// Fx, Fy, Fz, Tx, Ty, Tz in counts.
    pub counts: [i32; 6],
}

/// Why bytes are not a record (or a whole number of records).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordError {
    /// A record must be 36 bytes; a datagram a non-zero multiple of 36.
    WrongLength(usize),
}

impl fmt::Display for RecordError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RecordError::WrongLength(n) => {
                write!(f, "RDT datagram of {n} bytes is not a whole number of {RECORD_LEN}-byte records")
            }
        }
    }
}

impl std::error::Error for RecordError {}

fn be_u32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

impl Record {
    /// The 36 bytes on the wire.
    pub fn encode(&self) -> [u8; RECORD_LEN] {
        let mut b = [0u8; RECORD_LEN];
        b[0..4].copy_from_slice(&self.rdt_sequence.to_be_bytes());
        b[4..8].copy_from_slice(&self.ft_sequence.to_be_bytes());
        b[8..12].copy_from_slice(&self.status.to_be_bytes());
        for (i, c) in self.counts.iter().enumerate() {
            b[12 + 4 * i..16 + 4 * i].copy_from_slice(&c.to_be_bytes());
        }
        b
    }

    /// Exactly 36 bytes → a record; any other length is an error (the caller counts it).
    pub fn decode(data: &[u8]) -> Result<Record, RecordError> {
        if data.len() != RECORD_LEN {
            return Err(RecordError::WrongLength(data.len()));
        }
        let mut counts = [0i32; 6];
        for (i, c) in counts.iter_mut().enumerate() {
            *c = be_u32(data, 12 + 4 * i) as i32;
        }
        Ok(Record { rdt_sequence: be_u32(data, 0), ft_sequence: be_u32(data, 4), status: be_u32(data, 8), counts })
    }

    /// The status word classified.
    pub fn status_class(&self) -> Status {
        Status::classify(self.status)
    }
}

/// The records of one datagram: real-time mode sends one, buffered mode several back to back.
/// Any non-zero multiple of 36 bytes is accepted in every mode (tolerant: drivers disagree on
/// whether a real-time datagram may carry more than one record).
pub fn decode_datagram(data: &[u8]) -> Result<Records<'_>, RecordError> {
    if data.is_empty() || !data.len().is_multiple_of(RECORD_LEN) {
        return Err(RecordError::WrongLength(data.len()));
    }
    Ok(Records { chunks: data.chunks_exact(RECORD_LEN) })
}

/// Iterator over the records of a datagram that passed [`decode_datagram`].
#[derive(Debug, Clone)]
pub struct Records<'a> {
    chunks: std::slice::ChunksExact<'a, u8>,
}

impl Iterator for Records<'_> {
    type Item = Record;
    fn next(&mut self) -> Option<Record> {
        // Every chunk is exactly RECORD_LEN long, so decode cannot fail.
        self.chunks.next().and_then(|c| Record::decode(c).ok())
    }
    fn size_hint(&self) -> (usize, Option<usize>) {
        self.chunks.size_hint()
    }
}

impl ExactSizeIterator for Records<'_> {}

/// The status word classified (docs/protocols.md, Status word): 0 healthy; exactly 0x80010000
/// a warning (monitor condition latched, cleared by 0x0041); bit 17 set saturation; any other
/// non-zero word a fault. Saturation wins over the latch when both are set (the values are
/// invalid either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Status {
    Healthy,
    /// 0x80010000.
    LatchedMonitor,
    /// Bit 17 (transducer saturation / A-D error); carries the whole word.
    Saturation(u32),
    /// Any other non-zero word.
    Fault(u32),
}

impl Status {
    pub const fn classify(word: u32) -> Status {
        if word == 0 {
            Status::Healthy
        } else if word & STATUS_SATURATION != 0 {
            Status::Saturation(word)
        } else if word == STATUS_LATCHED_MONITOR {
            Status::LatchedMonitor
        } else {
            Status::Fault(word)
        }
    }

    /// Saturation or another fault: the values must not be used.
    pub const fn is_fault(self) -> bool {
        matches!(self, Status::Saturation(_) | Status::Fault(_))
    }
}

/// `seq − last` as a signed distance, wrap-safe: 1 = next, > 1 = a gap, 0 = duplicate,
/// < 0 = out of order (older). `0u32.wrapping_sub(u32::MAX)` is +1, not −4 294 967 295.
pub const fn seq_delta(seq: u32, last: u32) -> i32 {
    seq.wrapping_sub(last) as i32
}

/// How a sequence number relates to the newest one seen (see [`classify_seq`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SeqOrder {
    /// `seq = last + 1`.
    Next,
    /// `seq = last + 1 + lost`: `lost` records never arrived (so far).
    Gap { lost: u32 },
    /// `seq = last`.
    Duplicate,
    /// `seq` is `behind` records older than `last` (reordered, or a stale copy).
    OutOfOrder { behind: u32 },
}

/// Classifies `seq` against the newest sequence number seen, with [`seq_delta`].
pub const fn classify_seq(seq: u32, last: u32) -> SeqOrder {
    let d = seq_delta(seq, last);
    if d == 1 {
        SeqOrder::Next
    } else if d > 1 {
        SeqOrder::Gap { lost: (d - 1) as u32 }
    } else if d == 0 {
        SeqOrder::Duplicate
    } else {
        SeqOrder::OutOfOrder { behind: d.unsigned_abs() }
    }
}
