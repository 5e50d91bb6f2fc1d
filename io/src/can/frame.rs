//! One CAN frame: classic CAN 2.0 (11- or 29-bit identifier, up to 8 data bytes, remote and
//! error frames) or CAN FD (up to 64 data bytes, one of the FD lengths). The identifier word
//! uses the Linux SocketCAN layout (`EFF 0x8000_0000`, `RTR 0x4000_0000`, `ERR 0x2000_0000`),
//! which is also what cannelloni puts on the wire, so conversions are lossless.
//!
//! Every constructor validates; a `CanFrame` that exists is always a frame a CAN controller
//! could put on a bus.

use std::fmt;

/// Extended frame format (29-bit identifier) flag in the identifier word.
pub const CAN_EFF_FLAG: u32 = 0x8000_0000;
/// Remote transmission request flag in the identifier word.
pub const CAN_RTR_FLAG: u32 = 0x4000_0000;
/// Error frame flag in the identifier word.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// Mask of a standard (11-bit) identifier.
pub const CAN_SFF_MASK: u32 = 0x0000_07FF;
/// Mask of an extended (29-bit) identifier, and of an error frame's error class bits.
pub const CAN_EFF_MASK: u32 = 0x1FFF_FFFF;
/// Most data bytes in a classic frame.
pub const CAN_MAX_DLEN: usize = 8;
/// Most data bytes in a CAN FD frame.
pub const CANFD_MAX_DLEN: usize = 64;
/// CAN FD flag: bit rate switch (Linux `CANFD_BRS`).
pub const CANFD_BRS: u8 = 0x01;
/// CAN FD flag: error state indicator (Linux `CANFD_ESI`).
pub const CANFD_ESI: u8 = 0x02;
/// The CAN FD flags a frame may carry (BRS and ESI; the kernel's FDF marker is implied by FD).
pub const CANFD_FLAGS_MASK: u8 = CANFD_BRS | CANFD_ESI;

/// Why a frame could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// The identifier does not fit 11 bits (standard) or 29 bits (extended).
    IdOutOfRange(u32),
    /// More data than the frame kind allows (8 classic, 64 FD).
    TooLong(usize),
    /// A CAN FD length that no DLC encodes (valid: 0..=8, 12, 16, 20, 24, 32, 48, 64).
    InvalidFdLength(usize),
    /// A remote frame's requested length is over 8, or FD with RTR (FD has no remote frames).
    InvalidRemote,
    /// FD flags other than BRS / ESI.
    InvalidFdFlags(u8),
    /// Both RTR and ERR set: not a frame.
    ConflictingFlags,
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FrameError::IdOutOfRange(id) => write!(f, "CAN id {id:#x} out of range"),
            FrameError::TooLong(n) => write!(f, "{n} data bytes is too long for this frame kind"),
            FrameError::InvalidFdLength(n) => write!(f, "{n} is not a CAN FD data length"),
            FrameError::InvalidRemote => write!(f, "invalid remote frame"),
            FrameError::InvalidFdFlags(b) => write!(f, "invalid CAN FD flags {b:#04x}"),
            FrameError::ConflictingFlags => write!(f, "RTR and ERR flags both set"),
        }
    }
}

impl std::error::Error for FrameError {}

/// Whether `len` is a data length some CAN FD DLC encodes.
pub fn is_valid_fd_len(len: usize) -> bool {
    matches!(len, 0..=8 | 12 | 16 | 20 | 24 | 32 | 48 | 64)
}

/// A validated CAN or CAN FD frame. `Copy`, fixed size, no allocation.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    /// Linux identifier word: id bits plus EFF / RTR / ERR flags.
    id_word: u32,
    /// Data length (for a remote frame: the requested length; no data is carried).
    len: u8,
    /// `Some(flags)` for CAN FD (BRS / ESI bits), `None` for classic.
    fd: Option<u8>,
    data: [u8; CANFD_MAX_DLEN],
}

impl CanFrame {
    /// A classic data frame with a standard 11-bit identifier.
    pub fn new(id: u16, data: &[u8]) -> Result<Self, FrameError> {
        Self::data_frame(id as u32, false, data)
    }

    /// A classic data frame with an extended 29-bit identifier.
    pub fn new_extended(id: u32, data: &[u8]) -> Result<Self, FrameError> {
        Self::data_frame(id, true, data)
    }

    /// A remote frame (RTR) asking for `dlc` bytes; it carries no data.
    pub fn new_remote(id: u32, extended: bool, dlc: u8) -> Result<Self, FrameError> {
        check_id(id, extended)?;
        if dlc as usize > CAN_MAX_DLEN {
            return Err(FrameError::InvalidRemote);
        }
        let eff = if extended { CAN_EFF_FLAG } else { 0 };
        Ok(Self { id_word: id | eff | CAN_RTR_FLAG, len: dlc, fd: None, data: [0; CANFD_MAX_DLEN] })
    }

    /// A SocketCAN error frame: `class` holds the error class bits (`CAN_ERR_*`), `data`
    /// the details (up to 8 bytes).
    pub fn new_error(class: u32, data: &[u8]) -> Result<Self, FrameError> {
        if class & !CAN_EFF_MASK != 0 {
            return Err(FrameError::IdOutOfRange(class));
        }
        let mut f = Self::data_frame(0, false, data)?;
        f.id_word = class | CAN_ERR_FLAG;
        Ok(f)
    }

    /// A CAN FD frame; `data.len()` must be a valid FD length, `flags` BRS / ESI only.
    pub fn new_fd(id: u32, extended: bool, data: &[u8], flags: u8) -> Result<Self, FrameError> {
        check_id(id, extended)?;
        if data.len() > CANFD_MAX_DLEN {
            return Err(FrameError::TooLong(data.len()));
        }
        if !is_valid_fd_len(data.len()) {
            return Err(FrameError::InvalidFdLength(data.len()));
        }
        if flags & !CANFD_FLAGS_MASK != 0 {
            return Err(FrameError::InvalidFdFlags(flags));
        }
        let mut buf = [0u8; CANFD_MAX_DLEN];
        buf[..data.len()].copy_from_slice(data);
        let eff = if extended { CAN_EFF_FLAG } else { 0 };
        Ok(Self { id_word: id | eff, len: data.len() as u8, fd: Some(flags), data: buf })
    }

    /// A classic frame from a Linux identifier word (flags included). For a remote frame
    /// `data` is ignored except for its length, which becomes the requested length.
    pub fn from_id_word(id_word: u32, data: &[u8]) -> Result<Self, FrameError> {
        let extended = id_word & CAN_EFF_FLAG != 0;
        let rtr = id_word & CAN_RTR_FLAG != 0;
        let err = id_word & CAN_ERR_FLAG != 0;
        if rtr && err {
            return Err(FrameError::ConflictingFlags);
        }
        if err {
            return Self::new_error(id_word & CAN_EFF_MASK, data);
        }
        let id = id_word & CAN_EFF_MASK;
        if rtr {
            if data.len() > CAN_MAX_DLEN {
                return Err(FrameError::InvalidRemote);
            }
            return Self::new_remote(id, extended, data.len() as u8);
        }
        Self::data_frame(id, extended, data)
    }

    /// A CAN FD frame from a Linux identifier word (no RTR: FD has no remote frames; ERR is
    /// refused too, error frames are classic).
    pub fn fd_from_id_word(id_word: u32, data: &[u8], flags: u8) -> Result<Self, FrameError> {
        if id_word & (CAN_RTR_FLAG | CAN_ERR_FLAG) != 0 {
            return Err(FrameError::InvalidRemote);
        }
        Self::new_fd(id_word & CAN_EFF_MASK, id_word & CAN_EFF_FLAG != 0, data, flags)
    }

    fn data_frame(id: u32, extended: bool, data: &[u8]) -> Result<Self, FrameError> {
        check_id(id, extended)?;
        if data.len() > CAN_MAX_DLEN {
            return Err(FrameError::TooLong(data.len()));
        }
        let mut buf = [0u8; CANFD_MAX_DLEN];
        buf[..data.len()].copy_from_slice(data);
        let eff = if extended { CAN_EFF_FLAG } else { 0 };
        Ok(Self { id_word: id | eff, len: data.len() as u8, fd: None, data: buf })
    }

    /// The identifier without flags (for an error frame: its error class bits).
    pub fn id(&self) -> u32 {
        if self.is_extended() || self.is_error() {
            self.id_word & CAN_EFF_MASK
        } else {
            self.id_word & CAN_SFF_MASK
        }
    }

    /// The Linux identifier word, flags included (what cannelloni and SocketCAN carry).
    pub fn id_word(&self) -> u32 {
        self.id_word
    }

    /// The 11-bit identifier of a classic standard data frame (what CANopen uses), else `None`.
    pub fn std_id(&self) -> Option<u16> {
        if self.id_word & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG) == 0 && self.fd.is_none() {
            Some(self.id_word as u16)
        } else {
            None
        }
    }

    /// 29-bit identifier.
    pub fn is_extended(&self) -> bool {
        self.id_word & CAN_EFF_FLAG != 0
    }

    /// Remote transmission request.
    pub fn is_remote(&self) -> bool {
        self.id_word & CAN_RTR_FLAG != 0
    }

    /// SocketCAN error frame.
    pub fn is_error(&self) -> bool {
        self.id_word & CAN_ERR_FLAG != 0
    }

    /// CAN FD frame.
    pub fn is_fd(&self) -> bool {
        self.fd.is_some()
    }

    /// CAN FD flags (BRS / ESI); 0 for a classic frame.
    pub fn fd_flags(&self) -> u8 {
        self.fd.unwrap_or(0)
    }

    /// Data length (for a remote frame, the requested length).
    pub fn len(&self) -> usize {
        self.len as usize
    }

    /// No data bytes.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The data bytes; empty for a remote frame.
    pub fn data(&self) -> &[u8] {
        if self.is_remote() {
            &[]
        } else {
            &self.data[..self.len as usize]
        }
    }
}

fn check_id(id: u32, extended: bool) -> Result<(), FrameError> {
    let mask = if extended { CAN_EFF_MASK } else { CAN_SFF_MASK };
    if id & !mask != 0 {
        Err(FrameError::IdOutOfRange(id))
    } else {
        Ok(())
    }
}

impl fmt::Debug for CanFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_extended() {
            write!(f, "{:08X}", self.id())?;
        } else if self.is_error() {
            write!(f, "ERR {:08X}", self.id())?;
        } else {
            write!(f, "{:03X}", self.id())?;
        }
        if self.is_fd() {
            write!(f, " FD({:#x})", self.fd_flags())?;
        }
        if self.is_remote() {
            return write!(f, " RTR [{}]", self.len);
        }
        write!(f, " [{}]", self.len)?;
        for b in self.data() {
            write!(f, " {b:02X}")?;
        }
        Ok(())
    }
}
