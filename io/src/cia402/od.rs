//! The object dictionary subset this project uses (docs/protocols.md, Object dictionary: the
//! drive objects plus the CiA 301 communication objects the CST start-up touches), with a small
//! typed store used by the simulated drive: each entry has a type, an access right and a
//! PDO-mappable flag, and the store answers SDO-style reads and writes with CiA 301 abort codes.

use super::sdo::abort;
use std::collections::BTreeMap;

/// Device type.
pub const DEVICE_TYPE: u16 = 0x1000;
/// Error register (u8).
pub const ERROR_REGISTER: u16 = 0x1001;
/// Consumer heartbeat time (array): sub 0 number of entries (u8), sub 1.. one producer each
/// (u32, [`consumer_heartbeat_entry`]).
pub const CONSUMER_HEARTBEAT_TIME: u16 = 0x1016;
/// Producer heartbeat time, ms (u16).
pub const HEARTBEAT_TIME: u16 = 0x1017;
/// Identity object (sub 1 vendor, 2 product, 3 revision, 4 serial).
pub const IDENTITY: u16 = 0x1018;
/// RPDO1 communication parameters (RPDO k: + k-1). Sub 1 COB-ID (u32), sub 2 type (u8).
pub const RPDO_COMM: u16 = 0x1400;
/// RPDO1 mapping (RPDO k: + k-1). Sub 0 count (u8), subs 1..=8 entries (u32).
pub const RPDO_MAP: u16 = 0x1600;
/// TPDO1 communication parameters (TPDO k: + k-1).
pub const TPDO_COMM: u16 = 0x1800;
/// TPDO1 mapping (TPDO k: + k-1).
pub const TPDO_MAP: u16 = 0x1A00;
/// Abort connection option code (i16): what the drive does when the master's heartbeat is
/// lost ([`abort_connection`]).
pub const ABORT_CONNECTION: u16 = 0x6007;
/// Error code (u16), last drive error.
pub const ERROR_CODE: u16 = 0x603F;
/// Controlword (u16).
pub const CONTROLWORD: u16 = 0x6040;
/// Statusword (u16).
pub const STATUSWORD: u16 = 0x6041;
/// Modes of operation (i8); 10 = cyclic synchronous torque.
pub const MODES_OF_OPERATION: u16 = 0x6060;
/// Modes of operation display (i8).
pub const MODES_DISPLAY: u16 = 0x6061;
/// Position actual value, counts (i32).
pub const POSITION_ACTUAL: u16 = 0x6064;
/// Velocity actual value (i32).
pub const VELOCITY_ACTUAL: u16 = 0x606C;
/// Target torque, per mille of rated torque (i16).
pub const TARGET_TORQUE: u16 = 0x6071;
/// Max torque, per mille of rated torque (u16).
pub const MAX_TORQUE: u16 = 0x6072;
/// Motor rated torque, mN·m (u32).
pub const RATED_TORQUE: u16 = 0x6076;
/// Torque actual value, per mille (i16).
pub const TORQUE_ACTUAL: u16 = 0x6077;
/// Supported drive modes (u32); bit 9 = CST.
pub const SUPPORTED_MODES: u16 = 0x6502;

/// Mode of operation: cyclic synchronous torque.
pub const MODE_CST: i8 = 10;
/// CiA 402 device profile number in the low 16 bits of 0x1000.
pub const PROFILE_402: u32 = 402;
/// PDO COB-ID bit 31: PDO not valid (disabled).
pub const PDO_INVALID: u32 = 0x8000_0000;
/// PDO transmission type 1: synchronous, every SYNC.
pub const TRANSMISSION_SYNC: u8 = 1;

/// Abort connection option codes (0x6007, CiA 402); negative codes are manufacturer-specific.
pub mod abort_connection {
    /// No action.
    pub const NO_ACTION: i16 = 0;
    /// Fault signal: fault reaction, then fault.
    pub const FAULT: i16 = 1;
    /// Disable voltage command: → switch-on disabled.
    pub const DISABLE_VOLTAGE: i16 = 2;
    /// Quick stop command: → quick stop active.
    pub const QUICK_STOP: i16 = 3;
}

/// A consumer heartbeat time entry (0x1016 sub 1..): bits 16..=23 the producer's node id,
/// bits 0..=15 the time in ms, bits 24..=31 reserved (0).
pub const fn consumer_heartbeat_entry(producer: u8, ms: u16) -> u32 {
    (producer as u32) << 16 | ms as u32
}

/// Split a consumer heartbeat time entry into (producer node id, ms); `None` when the entry
/// is not used (CiA 301: node id 0 or above 127, or time 0).
pub fn split_consumer_heartbeat(e: u32) -> Option<(u8, u16)> {
    let (node, ms) = ((e >> 16) as u8, e as u16);
    ((1..=127).contains(&node) && ms > 0).then_some((node, ms))
}

/// Data types used here; all little-endian on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OdType {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
}

impl OdType {
    /// Size in bytes.
    pub fn size(self) -> usize {
        match self {
            OdType::I8 | OdType::U8 => 1,
            OdType::I16 | OdType::U16 => 2,
            OdType::I32 | OdType::U32 => 4,
        }
    }

    /// Size in bits (as PDO mapping entries give it).
    pub fn bits(self) -> u8 {
        (self.size() * 8) as u8
    }
}

/// Access rights.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read only (SDO writes abort 0x06010002).
    Ro,
    /// Read and write.
    Rw,
}

/// One object dictionary entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Entry {
    pub ty: OdType,
    pub access: Access,
    /// May appear in a PDO mapping.
    pub mappable: bool,
    /// Raw value, zero-extended little-endian bytes of `ty.size()`.
    pub raw: u32,
}

/// A PDO mapping entry: `index << 16 | sub << 8 | bits`.
pub const fn map_entry(index: u16, sub: u8, bits: u8) -> u32 {
    (index as u32) << 16 | (sub as u32) << 8 | bits as u32
}

/// Split a PDO mapping entry into (index, sub, bits).
pub fn split_map_entry(e: u32) -> (u16, u8, u8) {
    ((e >> 16) as u16, (e >> 8) as u8, e as u8)
}

/// A typed object store keyed by (index, sub-index).
#[derive(Debug, Clone, Default)]
pub struct ObjectDictionary {
    entries: BTreeMap<(u16, u8), Entry>,
}

impl ObjectDictionary {
    /// An empty dictionary.
    pub fn new() -> Self {
        Self::default()
    }

    /// Define (or redefine) an entry.
    pub fn define(&mut self, index: u16, sub: u8, ty: OdType, access: Access, mappable: bool, raw: u32) {
        let raw = mask(ty, raw);
        self.entries.insert((index, sub), Entry { ty, access, mappable, raw });
    }

    /// Remove every sub-index of `index` (a device without that object).
    pub fn remove(&mut self, index: u16) {
        self.entries.retain(|&(i, _), _| i != index);
    }

    /// The entry, if defined.
    pub fn entry(&self, index: u16, sub: u8) -> Option<&Entry> {
        self.entries.get(&(index, sub))
    }

    /// Whether any sub-index of `index` exists.
    pub fn has_index(&self, index: u16) -> bool {
        self.entries.range((index, 0)..=(index, 255)).next().is_some()
    }

    /// Raw value (0 when undefined: callers define what they read).
    pub fn get(&self, index: u16, sub: u8) -> u32 {
        self.entries.get(&(index, sub)).map_or(0, |e| e.raw)
    }

    /// Signed value, sign-extended from the entry's width.
    pub fn get_signed(&self, index: u16, sub: u8) -> i32 {
        match self.entries.get(&(index, sub)) {
            Some(e) => match e.ty {
                OdType::I8 => e.raw as u8 as i8 as i32,
                OdType::I16 => e.raw as u16 as i16 as i32,
                _ => e.raw as i32,
            },
            None => 0,
        }
    }

    /// Set a value from the device side (ignores access rights; masks to width). Returns false
    /// when the entry does not exist.
    pub fn set(&mut self, index: u16, sub: u8, raw: u32) -> bool {
        match self.entries.get_mut(&(index, sub)) {
            Some(e) => {
                e.raw = mask(e.ty, raw);
                true
            }
            None => false,
        }
    }

    /// SDO read: the value's little-endian bytes, or an abort code.
    pub fn read(&self, index: u16, sub: u8) -> Result<([u8; 4], usize), u32> {
        let e = self.lookup(index, sub)?;
        Ok((e.raw.to_le_bytes(), e.ty.size()))
    }

    /// SDO write of `data` (must be exactly the entry's size), or an abort code. Does not run
    /// any device-specific checks; the drive does those before calling.
    pub fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), u32> {
        let e = self.lookup(index, sub)?;
        if e.access == Access::Ro {
            return Err(abort::READ_ONLY);
        }
        if data.len() != e.ty.size() {
            return Err(if data.len() > e.ty.size() { abort::LENGTH_TOO_HIGH } else { abort::LENGTH_TOO_LOW });
        }
        let mut b = [0u8; 4];
        b[..data.len()].copy_from_slice(data);
        self.set(index, sub, u32::from_le_bytes(b));
        Ok(())
    }

    fn lookup(&self, index: u16, sub: u8) -> Result<&Entry, u32> {
        match self.entries.get(&(index, sub)) {
            Some(e) => Ok(e),
            None if self.has_index(index) => Err(abort::NO_SUBINDEX),
            None => Err(abort::NO_OBJECT),
        }
    }
}

fn mask(ty: OdType, raw: u32) -> u32 {
    match ty.size() {
        1 => raw & 0xFF,
        2 => raw & 0xFFFF,
        _ => raw,
    }
}
