//! cannelloni v2 DATA packets (docs/protocols.md, cannelloni), pure encode / decode.
//!
//! Header: `u8 version = 2, u8 op_code (0 = DATA), u8 seq_no, u16 count (BE)`, then per
//! frame `u32 can_id (BE, Linux flags), u8 len (0x80 set = CAN FD, then a u8 flags byte),
//! data`. Remote frames carry no data section although their length is sent (as cannelloni's
//! own parser does).
//!
//! Where this is stricter than cannelloni (which trusts its peer): a classic length over 8,
//! an FD length no DLC encodes, a standard id over 0x7FF, RTR on an FD frame, unknown FD flag
//! bits and bytes left over after `count` frames all reject the whole packet. The kernel's
//! `CANFD_FDF` bit (0x04) in the flags byte is accepted and dropped (it only restates FD).
//! Sequence numbers are reported, never enforced (cannelloni's receiver ignores them too).

use super::frame::{CanFrame, FrameError, CANFD_MAX_DLEN, CAN_EFF_FLAG, CAN_EFF_MASK, CAN_ERR_FLAG, CAN_MAX_DLEN, CAN_RTR_FLAG};
use std::fmt;

/// The only protocol version understood.
pub const CANNELLONI_VERSION: u8 = 2;
/// Op code of a DATA packet.
pub const OP_DATA: u8 = 0;
/// Bytes before the first frame.
pub const HEADER_LEN: usize = 5;
/// Bit in the length byte that marks a CAN FD frame (followed by a flags byte).
pub const LEN_FD_FLAG: u8 = 0x80;
/// Linux `CANFD_FDF`: newer kernels set it in FD flags; it is accepted and dropped.
const CANFD_FDF: u8 = 0x04;

/// A decoded DATA packet's header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PacketHeader {
    /// Sender's sequence number (wraps at 256).
    pub seq_no: u8,
    /// Number of frames in the packet.
    pub count: u16,
}

/// Why a packet was refused. A refused packet yields no frames at all.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CannelloniError {
    /// Shorter than the 5-byte header.
    TooShort(usize),
    /// Version byte other than 2.
    BadVersion(u8),
    /// Op code other than DATA.
    BadOpCode(u8),
    /// Frame number `frame` (0-based) runs past the end of the packet.
    Truncated { frame: u16 },
    /// Frame number `frame` has a length no CAN frame can have.
    BadLength { frame: u16, len: u8 },
    /// Frame number `frame` is not a valid CAN frame (id range, flags).
    BadFrame { frame: u16, error: FrameError },
    /// Bytes left after the last announced frame.
    TrailingBytes(usize),
    /// More than 65535 frames asked for in one packet.
    TooManyFrames(usize),
}

impl fmt::Display for CannelloniError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TooShort(n) => write!(f, "cannelloni packet of {n} bytes is shorter than its header"),
            Self::BadVersion(v) => write!(f, "cannelloni version {v} (want 2)"),
            Self::BadOpCode(o) => write!(f, "cannelloni op code {o} (want DATA = 0)"),
            Self::Truncated { frame } => write!(f, "cannelloni frame {frame} truncated"),
            Self::BadLength { frame, len } => write!(f, "cannelloni frame {frame}: bad length byte {len:#04x}"),
            Self::BadFrame { frame, error } => write!(f, "cannelloni frame {frame}: {error}"),
            Self::TrailingBytes(n) => write!(f, "{n} bytes after the last cannelloni frame"),
            Self::TooManyFrames(n) => write!(f, "{n} frames do not fit one cannelloni packet"),
        }
    }
}

impl std::error::Error for CannelloniError {}

/// Bytes `frame` takes in a packet.
pub fn encoded_frame_len(frame: &CanFrame) -> usize {
    4 + 1 + usize::from(frame.is_fd()) + frame.data().len()
}

/// Encode one DATA packet into `out` (cleared first).
pub fn encode_packet(seq_no: u8, frames: &[CanFrame], out: &mut Vec<u8>) -> Result<(), CannelloniError> {
    let count = u16::try_from(frames.len()).map_err(|_| CannelloniError::TooManyFrames(frames.len()))?;
    out.clear();
    out.extend_from_slice(&[CANNELLONI_VERSION, OP_DATA, seq_no]);
    out.extend_from_slice(&count.to_be_bytes());
    for f in frames {
        encode_frame(f, out);
    }
    Ok(())
}

/// Append one frame's encoding (no header) to `out`.
pub fn encode_frame(f: &CanFrame, out: &mut Vec<u8>) {
    out.extend_from_slice(&f.id_word().to_be_bytes());
    if f.is_fd() {
        out.push(LEN_FD_FLAG | f.len() as u8);
        out.push(f.fd_flags());
    } else {
        out.push(f.len() as u8);
    }
    out.extend_from_slice(f.data());
}

/// Decode one DATA packet, appending its frames to `out`. On error `out` is left as it was.
pub fn decode_packet(buf: &[u8], out: &mut Vec<CanFrame>) -> Result<PacketHeader, CannelloniError> {
    let start = out.len();
    let r = decode_inner(buf, out);
    if r.is_err() {
        out.truncate(start);
    }
    r
}

fn decode_inner(buf: &[u8], out: &mut Vec<CanFrame>) -> Result<PacketHeader, CannelloniError> {
    if buf.len() < HEADER_LEN {
        return Err(CannelloniError::TooShort(buf.len()));
    }
    if buf[0] != CANNELLONI_VERSION {
        return Err(CannelloniError::BadVersion(buf[0]));
    }
    if buf[1] != OP_DATA {
        return Err(CannelloniError::BadOpCode(buf[1]));
    }
    let header = PacketHeader { seq_no: buf[2], count: u16::from_be_bytes([buf[3], buf[4]]) };
    let mut pos = HEADER_LEN;
    for frame in 0..header.count {
        let truncated = CannelloniError::Truncated { frame };
        let id_bytes = buf.get(pos..pos + 4).ok_or(truncated)?;
        let id_word = u32::from_be_bytes([id_bytes[0], id_bytes[1], id_bytes[2], id_bytes[3]]);
        let len_byte = *buf.get(pos + 4).ok_or(truncated)?;
        pos += 5;
        let fd = len_byte & LEN_FD_FLAG != 0;
        let len = (len_byte & !LEN_FD_FLAG) as usize;
        let flags = if fd {
            let b = *buf.get(pos).ok_or(truncated)?;
            pos += 1;
            Some(b & !CANFD_FDF)
        } else {
            None
        };
        let max = if fd { CANFD_MAX_DLEN } else { CAN_MAX_DLEN };
        if len > max {
            return Err(CannelloniError::BadLength { frame, len: len_byte });
        }
        let rtr = id_word & CAN_RTR_FLAG != 0;
        if rtr && id_word & CAN_ERR_FLAG != 0 {
            return Err(CannelloniError::BadFrame { frame, error: FrameError::ConflictingFlags });
        }
        let data_len = if rtr { 0 } else { len };
        let data = buf.get(pos..pos + data_len).ok_or(truncated)?;
        pos += data_len;
        let built = match flags {
            Some(flags) => CanFrame::fd_from_id_word(id_word, data, flags),
            None if rtr => CanFrame::new_remote(id_word & CAN_EFF_MASK, id_word & CAN_EFF_FLAG != 0, len as u8),
            None => CanFrame::from_id_word(id_word, data),
        };
        let f = built.map_err(|error| match error {
            FrameError::InvalidFdLength(_) | FrameError::TooLong(_) => CannelloniError::BadLength { frame, len: len_byte },
            error => CannelloniError::BadFrame { frame, error },
        })?;
        out.push(f);
    }
    if pos != buf.len() {
        return Err(CannelloniError::TrailingBytes(buf.len() - pos));
    }
    Ok(header)
}

/// Fuzz entry point: decode arbitrary bytes; whatever decodes must re-encode and decode to the
/// same frames. Never panics on any input (a panic here is a codec bug, which is the point).
pub fn fuzz_cannelloni(data: &[u8]) {
    let mut frames = Vec::new();
    if let Ok(h) = decode_packet(data, &mut frames) {
        assert_eq!(frames.len(), h.count as usize);
        let mut bytes = Vec::new();
        encode_packet(h.seq_no, &frames, &mut bytes).expect("count fits u16");
        let mut again = Vec::new();
        let h2 = decode_packet(&bytes, &mut again).expect("own encoding decodes");
        assert_eq!(h, h2);
        assert_eq!(frames, again);
        assert_eq!(bytes.len(), data.len(), "re-encoding keeps the size");
    } else {
        assert!(frames.is_empty(), "a refused packet yields no frames");
    }
}
