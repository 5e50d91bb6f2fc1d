//! The CST PDO mapping (docs/protocols.md, CST PDO mapping), as fixed layouts for the master,
//! and the SDO job list that configures it on a drive. All synchronous (transmission type 1),
//! little-endian:
//!
//! - RPDO1 (0x200 + n): controlword u16 @0, target torque i16 @2 (4 bytes)
//! - TPDO1 (0x180 + n): statusword u16 @0, position actual i32 @2, torque actual i16 @6 (8)
//! - TPDO2 (0x280 + n): velocity actual i32 @0, mode display i8 @4 (5 bytes)
//!
//! Decoders refuse frames shorter than the mapping (CiA 301 EMCY 0x8210 territory) and accept
//! longer ones, ignoring the extra bytes (drives disagree on padding; be tolerant).

use super::cob::{frame, COB_RPDO, COB_TPDO};
use super::od::{self, map_entry, PDO_INVALID, TRANSMISSION_SYNC};
use super::sdo_client::SdoJob;
use crate::can::CanFrame;

/// RPDO1 mapping entries.
pub const RPDO1_MAP: [u32; 2] = [map_entry(od::CONTROLWORD, 0, 16), map_entry(od::TARGET_TORQUE, 0, 16)];
/// TPDO1 mapping entries.
pub const TPDO1_MAP: [u32; 3] =
    [map_entry(od::STATUSWORD, 0, 16), map_entry(od::POSITION_ACTUAL, 0, 32), map_entry(od::TORQUE_ACTUAL, 0, 16)];
/// TPDO2 mapping entries.
pub const TPDO2_MAP: [u32; 2] = [map_entry(od::VELOCITY_ACTUAL, 0, 32), map_entry(od::MODES_DISPLAY, 0, 8)];

/// Why a PDO payload was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PdoLengthError {
    pub expected: usize,
    pub got: usize,
}

fn need(data: &[u8], n: usize) -> Result<(), PdoLengthError> {
    if data.len() < n {
        Err(PdoLengthError { expected: n, got: data.len() })
    } else {
        Ok(())
    }
}

/// RPDO1: master → drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rpdo1 {
    pub controlword: u16,
    /// Per mille of rated torque.
    pub target_torque: i16,
}

/// Bits of one classic CAN data frame with an 11-bit identifier and `dlc` data bytes, with
/// worst-case bit stuffing (one stuff bit per 4 bits of the stuffed part, SOF to CRC).
pub const fn can_frame_bits(dlc: usize) -> usize {
    47 + 8 * dlc + (34 + 8 * dlc - 1) / 4
}

/// Bits on the bus per control period for `drives` drives in the CST mapping, worst case: one
/// SYNC, and per drive RPDO1, TPDO1 and TPDO2 (heartbeats, a byte every 10 ms per node, left
/// out). At 1 kHz four drives need 1.4 Mbit/s: more than a classic 1 Mbit/s bus carries.
pub const fn cyclic_bits_per_period(drives: usize) -> usize {
    can_frame_bits(0) + drives * (can_frame_bits(Rpdo1::LEN) + can_frame_bits(Tpdo1::LEN) + can_frame_bits(Tpdo2::LEN))
}

impl Rpdo1 {
    /// Payload length.
    pub const LEN: usize = 4;

    /// The 4 payload bytes.
    pub fn encode(&self) -> [u8; 4] {
        let c = self.controlword.to_le_bytes();
        let t = self.target_torque.to_le_bytes();
        [c[0], c[1], t[0], t[1]]
    }

    /// The frame to `node`.
    pub fn to_frame(&self, node: u8) -> CanFrame {
        frame(COB_RPDO[0] + node as u16, &self.encode())
    }

    /// Decode a payload.
    pub fn decode(data: &[u8]) -> Result<Self, PdoLengthError> {
        need(data, Self::LEN)?;
        Ok(Self { controlword: u16::from_le_bytes([data[0], data[1]]), target_torque: i16::from_le_bytes([data[2], data[3]]) })
    }
}

/// TPDO1: drive → master.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Tpdo1 {
    pub statusword: u16,
    /// Counts.
    pub position: i32,
    /// Per mille of rated torque.
    pub torque: i16,
}

impl Tpdo1 {
    /// Payload length.
    pub const LEN: usize = 8;

    /// The 8 payload bytes.
    pub fn encode(&self) -> [u8; 8] {
        let s = self.statusword.to_le_bytes();
        let p = self.position.to_le_bytes();
        let t = self.torque.to_le_bytes();
        [s[0], s[1], p[0], p[1], p[2], p[3], t[0], t[1]]
    }

    /// The frame from `node`.
    pub fn to_frame(&self, node: u8) -> CanFrame {
        frame(COB_TPDO[0] + node as u16, &self.encode())
    }

    /// Decode a payload.
    pub fn decode(data: &[u8]) -> Result<Self, PdoLengthError> {
        need(data, Self::LEN)?;
        Ok(Self {
            statusword: u16::from_le_bytes([data[0], data[1]]),
            position: i32::from_le_bytes([data[2], data[3], data[4], data[5]]),
            torque: i16::from_le_bytes([data[6], data[7]]),
        })
    }
}

/// TPDO2: drive → master.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Tpdo2 {
    /// Counts per second.
    pub velocity: i32,
    pub mode_display: i8,
}

impl Tpdo2 {
    /// Payload length.
    pub const LEN: usize = 5;

    /// The 5 payload bytes.
    pub fn encode(&self) -> [u8; 5] {
        let v = self.velocity.to_le_bytes();
        [v[0], v[1], v[2], v[3], self.mode_display as u8]
    }

    /// The frame from `node`.
    pub fn to_frame(&self, node: u8) -> CanFrame {
        frame(COB_TPDO[1] + node as u16, &self.encode())
    }

    /// Decode a payload.
    pub fn decode(data: &[u8]) -> Result<Self, PdoLengthError> {
        need(data, Self::LEN)?;
        Ok(Self { velocity: i32::from_le_bytes([data[0], data[1], data[2], data[3]]), mode_display: data[4] as i8 })
    }
}

/// Jobs that map one PDO (CiA 301 procedure): disable it (COB-ID bit 31), zero the entry
/// count, write the entries, set the count, set transmission type 1, enable it.
fn map_pdo(comm: u16, map: u16, cob: u16, entries: &[u32]) -> Vec<SdoJob> {
    let mut jobs = vec![SdoJob::write_u32(comm, 1, PDO_INVALID | cob as u32), SdoJob::write_u8(map, 0, 0)];
    for (i, e) in entries.iter().enumerate() {
        jobs.push(SdoJob::write_u32(map, i as u8 + 1, *e));
    }
    jobs.push(SdoJob::write_u8(map, 0, entries.len() as u8));
    jobs.push(SdoJob::write_u8(comm, 2, TRANSMISSION_SYNC));
    jobs.push(SdoJob::write_u32(comm, 1, cob as u32));
    jobs
}

/// SDO jobs that put the CST mapping on `node`: RPDO1, TPDO1, TPDO2.
pub fn cst_mapping_jobs(node: u8) -> Vec<SdoJob> {
    let n = node as u16;
    let mut jobs = map_pdo(od::RPDO_COMM, od::RPDO_MAP, COB_RPDO[0] + n, &RPDO1_MAP);
    jobs.extend(map_pdo(od::TPDO_COMM, od::TPDO_MAP, COB_TPDO[0] + n, &TPDO1_MAP));
    jobs.extend(map_pdo(od::TPDO_COMM + 1, od::TPDO_MAP + 1, COB_TPDO[1] + n, &TPDO2_MAP));
    jobs
}

/// SDO jobs that disable the PDOs the CST mapping does not use (RPDO2..4, TPDO3..4), so a
/// drive's defaults do not load the bus. A drive may lack some; aborts here are harmless.
pub fn disable_unused_jobs(node: u8) -> Vec<SdoJob> {
    let n = node as u16;
    let mut jobs = Vec::new();
    for (k, base) in COB_RPDO.iter().enumerate().skip(1) {
        jobs.push(SdoJob::write_u32(od::RPDO_COMM + k as u16, 1, PDO_INVALID | (base + n) as u32));
    }
    for (k, base) in COB_TPDO.iter().enumerate().skip(2) {
        jobs.push(SdoJob::write_u32(od::TPDO_COMM + k as u16, 1, PDO_INVALID | (base + n) as u32));
    }
    jobs
}

#[cfg(test)]
mod bus_load_tests {
    use super::*;

    /// The textbook worst cases: 135 bits for 8 data bytes, 55 for none (CAN 2.0A).
    #[test]
    fn frame_bits_are_the_standard_worst_case() {
        assert_eq!((can_frame_bits(8), can_frame_bits(0)), (135, 55));
        // SYNC + 4 × (95 + 135 + 105).
        assert_eq!(cyclic_bits_per_period(4), 55 + 4 * 335);
    }
}
