//! CANopen communication objects (CiA 301; docs/protocols.md, COB-IDs): COB-IDs per node, and
//! the small fixed-format frames: NMT commands, SYNC, heartbeat, EMCY. Encoders build frames;
//! parsers return `None` for anything malformed, which callers count.

use crate::can::CanFrame;

/// NMT command COB-ID.
pub const COB_NMT: u16 = 0x000;
/// SYNC COB-ID.
pub const COB_SYNC: u16 = 0x080;
/// EMCY base (+ node).
pub const COB_EMCY: u16 = 0x080;
/// TPDO1..4 bases (+ node): drive → master.
pub const COB_TPDO: [u16; 4] = [0x180, 0x280, 0x380, 0x480];
/// RPDO1..4 bases (+ node): master → drive.
pub const COB_RPDO: [u16; 4] = [0x200, 0x300, 0x400, 0x500];
/// SDO server → client (drive → master) base (+ node).
pub const COB_SDO_TX: u16 = 0x580;
/// SDO client → server (master → drive) base (+ node).
pub const COB_SDO_RX: u16 = 0x600;
/// Heartbeat / boot-up base (+ node).
pub const COB_HEARTBEAT: u16 = 0x700;

/// A valid CANopen node id (1..=127).
pub fn valid_node(node: u8) -> bool {
    (1..=127).contains(&node)
}

/// What an 11-bit COB-ID is, under the predefined connection set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cob {
    /// NMT command (0x000).
    Nmt,
    /// SYNC (0x080).
    Sync,
    /// EMCY from a node.
    Emcy(u8),
    /// TPDO `k` (1..=4) from a node.
    Tpdo(u8, u8),
    /// RPDO `k` (1..=4) to a node.
    Rpdo(u8, u8),
    /// SDO response from a node's server.
    SdoTx(u8),
    /// SDO request to a node's server.
    SdoRx(u8),
    /// Heartbeat or boot-up from a node.
    Heartbeat(u8),
    /// Anything else (time stamp, LSS, vendor ids, node 0 / node > 127 under a base).
    Other(u16),
}

/// Classify a COB-ID.
pub fn classify(cob: u16) -> Cob {
    let base = cob & 0x780;
    let node = (cob & 0x7F) as u8;
    match (base, node) {
        (0x000, 0) => Cob::Nmt,
        (0x080, 0) => Cob::Sync,
        (_, 0) => Cob::Other(cob),
        (0x080, n) => Cob::Emcy(n),
        (0x180, n) => Cob::Tpdo(1, n),
        (0x280, n) => Cob::Tpdo(2, n),
        (0x380, n) => Cob::Tpdo(3, n),
        (0x480, n) => Cob::Tpdo(4, n),
        (0x200, n) => Cob::Rpdo(1, n),
        (0x300, n) => Cob::Rpdo(2, n),
        (0x400, n) => Cob::Rpdo(3, n),
        (0x500, n) => Cob::Rpdo(4, n),
        (0x580, n) => Cob::SdoTx(n),
        (0x600, n) => Cob::SdoRx(n),
        (0x700, n) => Cob::Heartbeat(n),
        _ => Cob::Other(cob),
    }
}

/// Build a standard-id classic frame; CANopen payloads are always ≤ 8 bytes.
pub(crate) fn frame(cob: u16, data: &[u8]) -> CanFrame {
    CanFrame::new(cob, data).expect("CANopen frames are 11-bit ids with at most 8 bytes")
}

/// NMT commands (`[cmd, node]` on COB-ID 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum NmtCommand {
    /// Enter operational.
    Start = 0x01,
    /// Enter stopped.
    Stop = 0x02,
    /// Enter pre-operational.
    PreOperational = 0x80,
    /// Reset the application (whole object dictionary).
    ResetNode = 0x81,
    /// Reset communication parameters (0x1000..0x1FFF).
    ResetCommunication = 0x82,
}

impl NmtCommand {
    /// From its command byte.
    pub fn from_byte(b: u8) -> Option<Self> {
        Some(match b {
            0x01 => Self::Start,
            0x02 => Self::Stop,
            0x80 => Self::PreOperational,
            0x81 => Self::ResetNode,
            0x82 => Self::ResetCommunication,
            _ => return None,
        })
    }
}

/// NMT command to `node` (0 = all nodes).
pub fn nmt_frame(cmd: NmtCommand, node: u8) -> CanFrame {
    frame(COB_NMT, &[cmd as u8, node])
}

/// Parse an NMT command frame: exactly 2 bytes, a known command, node 0..=127.
pub fn parse_nmt(data: &[u8]) -> Option<(NmtCommand, u8)> {
    match data {
        [cmd, node] if *node <= 127 => Some((NmtCommand::from_byte(*cmd)?, *node)),
        _ => None,
    }
}

/// SYNC frame, no counter (CiA 301 allows an optional 1-byte counter; receivers here accept
/// both).
pub fn sync_frame() -> CanFrame {
    frame(COB_SYNC, &[])
}

/// Whether a SYNC payload is well formed (empty, or a counter 1..=240).
pub fn valid_sync(data: &[u8]) -> bool {
    matches!(data, [] | [1..=240])
}

/// NMT states as heartbeats report them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum NmtState {
    /// Boot-up message (sent once after a reset).
    BootUp = 0x00,
    /// Stopped.
    Stopped = 0x04,
    /// Operational.
    Operational = 0x05,
    /// Pre-operational.
    PreOperational = 0x7F,
}

impl NmtState {
    /// From a heartbeat byte (bit 7, the node-guarding toggle, is ignored).
    pub fn from_byte(b: u8) -> Option<Self> {
        Some(match b & 0x7F {
            0x00 => Self::BootUp,
            0x04 => Self::Stopped,
            0x05 => Self::Operational,
            0x7F => Self::PreOperational,
            _ => return None,
        })
    }
}

/// Heartbeat (or boot-up, with `NmtState::BootUp`) from `node`.
pub fn heartbeat_frame(node: u8, state: NmtState) -> CanFrame {
    frame(COB_HEARTBEAT + node as u16, &[state as u8])
}

/// Parse a heartbeat payload: exactly 1 byte with a known state.
pub fn parse_heartbeat(data: &[u8]) -> Option<NmtState> {
    match data {
        [b] => NmtState::from_byte(*b),
        _ => None,
    }
}

/// An emergency message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Emcy {
    /// Emergency error code (0x0000 = error reset / no error; e.g. 0x2310 over-current).
    pub code: u16,
    /// Error register (object 0x1001).
    pub register: u8,
    /// Manufacturer-specific bytes.
    pub vendor: [u8; 5],
}

impl Emcy {
    /// An "error reset / no error" EMCY.
    pub fn is_reset(&self) -> bool {
        self.code == 0
    }

    /// The frame `node` sends.
    pub fn to_frame(&self, node: u8) -> CanFrame {
        let c = self.code.to_le_bytes();
        let v = self.vendor;
        frame(COB_EMCY + node as u16, &[c[0], c[1], self.register, v[0], v[1], v[2], v[3], v[4]])
    }
}

/// Parse an EMCY payload. CiA 301 says 8 bytes; some drives send fewer, so anything from 3
/// bytes (code + register) up is accepted and the vendor bytes padded with zeros.
pub fn parse_emcy(data: &[u8]) -> Option<Emcy> {
    if data.len() < 3 || data.len() > 8 {
        return None;
    }
    let mut vendor = [0u8; 5];
    vendor[..data.len() - 3].copy_from_slice(&data[3..]);
    Some(Emcy { code: u16::from_le_bytes([data[0], data[1]]), register: data[2], vendor })
}

/// Common EMCY codes used here.
pub mod emcy_code {
    /// Error reset / no error.
    pub const NO_ERROR: u16 = 0x0000;
    /// Generic error.
    pub const GENERIC: u16 = 0x1000;
    /// Continuous over-current.
    pub const OVER_CURRENT: u16 = 0x2310;
    /// DC link over-voltage.
    pub const OVER_VOLTAGE: u16 = 0x3210;
    /// Excess temperature of the device.
    pub const OVER_TEMPERATURE: u16 = 0x4210;
    /// PDO not processed due to length error.
    pub const PDO_LENGTH: u16 = 0x8210;
    /// Heartbeat (life guard) error.
    pub const HEARTBEAT: u16 = 0x8130;
}
