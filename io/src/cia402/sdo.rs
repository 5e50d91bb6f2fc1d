//! SDO expedited transfers (CiA 301; docs/protocols.md, SDO): the 8-byte request and response
//! layouts and the abort codes. Download `0x23/0x27/0x2B/0x2F` for 4/3/2/1 bytes, reply `0x60`;
//! upload request `0x40`, response `0x43/0x47/0x4B/0x4F`; abort `0x80` + u32 code.
//! Segmented and block transfers are not supported: parsers report them as `Unsupported`
//! so a server can answer with an abort, and a client can give up cleanly.
//!
//! CiA 301 frames are always 8 bytes; parsers here accept shorter frames when every byte the
//! command needs is present (some masters trim upload requests), and reject anything else.

/// CiA 301 SDO abort codes used here.
pub mod abort {
    /// Toggle bit not alternated.
    pub const TOGGLE: u32 = 0x0503_0000;
    /// SDO protocol timed out.
    pub const TIMEOUT: u32 = 0x0504_0000;
    /// Client/server command specifier not valid or unknown.
    pub const BAD_COMMAND: u32 = 0x0504_0001;
    /// Unsupported access to an object.
    pub const UNSUPPORTED_ACCESS: u32 = 0x0601_0000;
    /// Attempt to read a write-only object.
    pub const WRITE_ONLY: u32 = 0x0601_0001;
    /// Attempt to write a read-only object.
    pub const READ_ONLY: u32 = 0x0601_0002;
    /// Object does not exist.
    pub const NO_OBJECT: u32 = 0x0602_0000;
    /// Object cannot be mapped to the PDO.
    pub const NOT_MAPPABLE: u32 = 0x0604_0041;
    /// Number and length of mapped objects exceed the PDO length.
    pub const PDO_TOO_LONG: u32 = 0x0604_0042;
    /// Data type does not match, length of service parameter does not match.
    pub const LENGTH_MISMATCH: u32 = 0x0607_0010;
    /// Length of service parameter too high.
    pub const LENGTH_TOO_HIGH: u32 = 0x0607_0012;
    /// Length of service parameter too low.
    pub const LENGTH_TOO_LOW: u32 = 0x0607_0013;
    /// Sub-index does not exist.
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    /// Value range of parameter exceeded.
    pub const VALUE_RANGE: u32 = 0x0609_0030;
    /// General error.
    pub const GENERAL: u32 = 0x0800_0000;
    /// Data cannot be transferred or stored because of the present device state.
    pub const DEVICE_STATE: u32 = 0x0800_0022;
}

/// Client → server (COB-ID 0x600 + node).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoRequest {
    /// Expedited download of `len` (1..=4) bytes.
    Download { index: u16, sub: u8, data: [u8; 4], len: u8 },
    /// Upload initiate.
    Upload { index: u16, sub: u8 },
    /// Abort transfer.
    Abort { index: u16, sub: u8, code: u32 },
}

/// Server → client (COB-ID 0x580 + node).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoResponse {
    /// Download acknowledged (0x60).
    DownloadAck { index: u16, sub: u8 },
    /// Expedited upload response with `len` (1..=4) bytes.
    Upload { index: u16, sub: u8, data: [u8; 4], len: u8 },
    /// Abort transfer.
    Abort { index: u16, sub: u8, code: u32 },
}

/// Why an SDO frame was not understood.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoParseError {
    /// Too short for its command, or otherwise not an SDO frame: ignore and count.
    Malformed,
    /// A valid but unsupported command (segmented / block): answer or end with an abort.
    Unsupported { index: u16, sub: u8 },
}

fn header(cmd: u8, index: u16, sub: u8) -> [u8; 8] {
    let i = index.to_le_bytes();
    [cmd, i[0], i[1], sub, 0, 0, 0, 0]
}

fn with_data(mut b: [u8; 8], data: &[u8]) -> [u8; 8] {
    b[4..4 + data.len()].copy_from_slice(data);
    b
}

/// Index and sub-index of an SDO frame (bytes 1..=3), if present.
fn mux(data: &[u8]) -> Option<(u16, u8)> {
    (data.len() >= 4).then(|| (u16::from_le_bytes([data[1], data[2]]), data[3]))
}

/// Data of an expedited transfer: `e` and `s` bits of the command byte and `n` (bits 2..3).
/// Returns (bytes, len) or None when the frame is too short.
fn expedited_data(cmd: u8, data: &[u8]) -> Option<([u8; 4], u8)> {
    let len = if cmd & 0x01 != 0 { 4 - ((cmd >> 2) & 0x03) } else { 4 };
    let bytes = data.get(4..4 + len as usize)?;
    let mut out = [0u8; 4];
    out[..bytes.len()].copy_from_slice(bytes);
    Some((out, len))
}

fn abort_code(data: &[u8]) -> Option<u32> {
    data.get(4..8).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

impl SdoRequest {
    /// The 8 bytes on the wire.
    pub fn encode(&self) -> [u8; 8] {
        match *self {
            SdoRequest::Download { index, sub, data, len } => {
                let len = len.clamp(1, 4);
                let cmd = 0x20 | ((4 - len) << 2) | 0x03;
                with_data(header(cmd, index, sub), &data[..len as usize])
            }
            SdoRequest::Upload { index, sub } => header(0x40, index, sub),
            SdoRequest::Abort { index, sub, code } => with_data(header(0x80, index, sub), &code.to_le_bytes()),
        }
    }

    /// Parse a request (server side).
    pub fn parse(data: &[u8]) -> Result<Self, SdoParseError> {
        let cmd = *data.first().ok_or(SdoParseError::Malformed)?;
        let Some((index, sub)) = mux(data) else {
            return Err(SdoParseError::Malformed);
        };
        match cmd >> 5 {
            1 if cmd & 0x02 != 0 => {
                let (bytes, len) = expedited_data(cmd, data).ok_or(SdoParseError::Malformed)?;
                Ok(SdoRequest::Download { index, sub, data: bytes, len })
            }
            2 => Ok(SdoRequest::Upload { index, sub }),
            4 => Ok(SdoRequest::Abort { index, sub, code: abort_code(data).ok_or(SdoParseError::Malformed)? }),
            _ => Err(SdoParseError::Unsupported { index, sub }),
        }
    }
}

impl SdoResponse {
    /// The 8 bytes on the wire.
    pub fn encode(&self) -> [u8; 8] {
        match *self {
            SdoResponse::DownloadAck { index, sub } => header(0x60, index, sub),
            SdoResponse::Upload { index, sub, data, len } => {
                let len = len.clamp(1, 4);
                let cmd = 0x40 | ((4 - len) << 2) | 0x03;
                with_data(header(cmd, index, sub), &data[..len as usize])
            }
            SdoResponse::Abort { index, sub, code } => with_data(header(0x80, index, sub), &code.to_le_bytes()),
        }
    }

    /// Parse a response (client side).
    pub fn parse(data: &[u8]) -> Result<Self, SdoParseError> {
        let cmd = *data.first().ok_or(SdoParseError::Malformed)?;
        let Some((index, sub)) = mux(data) else {
            return Err(SdoParseError::Malformed);
        };
        match cmd >> 5 {
            3 => Ok(SdoResponse::DownloadAck { index, sub }),
            2 if cmd & 0x02 != 0 => {
                let (bytes, len) = expedited_data(cmd, data).ok_or(SdoParseError::Malformed)?;
                Ok(SdoResponse::Upload { index, sub, data: bytes, len })
            }
            4 => Ok(SdoResponse::Abort { index, sub, code: abort_code(data).ok_or(SdoParseError::Malformed)? }),
            _ => Err(SdoParseError::Unsupported { index, sub }),
        }
    }
}

/// Text for an abort code (for logs and reports).
pub fn abort_text(code: u32) -> &'static str {
    match code {
        abort::TOGGLE => "toggle bit not alternated",
        abort::TIMEOUT => "SDO protocol timed out",
        abort::BAD_COMMAND => "command specifier not valid",
        abort::UNSUPPORTED_ACCESS => "unsupported access to an object",
        abort::WRITE_ONLY => "attempt to read a write-only object",
        abort::READ_ONLY => "attempt to write a read-only object",
        abort::NO_OBJECT => "object does not exist",
        abort::NOT_MAPPABLE => "object cannot be mapped to the PDO",
        abort::PDO_TOO_LONG => "mapped objects exceed the PDO length",
        abort::LENGTH_MISMATCH => "data type / length does not match",
        abort::LENGTH_TOO_HIGH => "length of service parameter too high",
        abort::LENGTH_TOO_LOW => "length of service parameter too low",
        abort::NO_SUBINDEX => "sub-index does not exist",
        abort::VALUE_RANGE => "value range of parameter exceeded",
        abort::GENERAL => "general error",
        abort::DEVICE_STATE => "not possible in the present device state",
        _ => "unknown abort code",
    }
}
