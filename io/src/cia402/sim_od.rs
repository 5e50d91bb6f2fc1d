//! The simulated drive's object dictionary: its default contents, the device rules an SDO
//! write must pass (CiA 301 PDO reconfiguration rules, supported modes), and the generic PDO
//! engine that packs TPDOs from, and unpacks RPDOs into, whatever mapping the master wrote.
//! One consumer heartbeat entry (0x1016 sub 0 = 1, sub 1 unused until written) and the abort
//! connection option code (0x6007, default 1 = fault) configure the drive's heartbeat
//! consumer ([`super::sim_drive`]).
//!
//! Defaults are deliberately not the CST mapping (RPDO1 = controlword only, TPDO1 =
//! statusword only, transmission type 0xFF), so a master that skips a configuration step
//! fails visibly.

use super::cob::{COB_RPDO, COB_TPDO};
use super::od::{self, map_entry, split_map_entry, Access, ObjectDictionary, OdType, PDO_INVALID};
use super::pdo::PdoLengthError;
use super::sdo::abort;

/// Identity and ratings of a simulated drive (the parts its dictionary shows).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimIdentity {
    pub node_id: u8,
    pub rated_torque_mnm: u32,
    pub max_torque_permille: u16,
    pub vendor_id: u32,
    pub product_code: u32,
}

/// Define the communication objects (0x1000..0x1FFF) with their defaults.
pub fn define_communication(od: &mut ObjectDictionary, id: &SimIdentity) {
    use Access::*;
    use OdType::*;
    let n = id.node_id as u32;
    od.define(od::DEVICE_TYPE, 0, U32, Ro, false, 0x0002_0000 | od::PROFILE_402);
    od.define(od::ERROR_REGISTER, 0, U8, Ro, true, 0);
    // One consumer entry, unused until the master writes it (no heartbeat consumed).
    od.define(od::CONSUMER_HEARTBEAT_TIME, 0, U8, Ro, false, 1);
    od.define(od::CONSUMER_HEARTBEAT_TIME, 1, U32, Rw, false, 0);
    od.define(od::HEARTBEAT_TIME, 0, U16, Rw, false, 0);
    od.define(od::IDENTITY, 0, U8, Ro, false, 4);
    od.define(od::IDENTITY, 1, U32, Ro, false, id.vendor_id);
    od.define(od::IDENTITY, 2, U32, Ro, false, id.product_code);
    od.define(od::IDENTITY, 3, U32, Ro, false, 1);
    od.define(od::IDENTITY, 4, U32, Ro, false, 1000 + n);
    for k in 0..4u16 {
        for (comm, map, cob) in [(od::RPDO_COMM, od::RPDO_MAP, COB_RPDO[k as usize]), (od::TPDO_COMM, od::TPDO_MAP, COB_TPDO[k as usize])] {
            // CiA 301 default: PDO 1..4 valid on the predefined connection set.
            od.define(comm + k, 0, U8, Ro, false, 2);
            od.define(comm + k, 1, U32, Rw, false, cob as u32 + n);
            od.define(comm + k, 2, U8, Rw, false, 0xFF);
            od.define(map + k, 0, U8, Rw, false, 0);
            for s in 1..=8 {
                od.define(map + k, s, U32, Rw, false, 0);
            }
        }
    }
    od.set(od::RPDO_MAP, 0, 1);
    od.set(od::RPDO_MAP, 1, map_entry(od::CONTROLWORD, 0, 16));
    od.set(od::TPDO_MAP, 0, 1);
    od.set(od::TPDO_MAP, 1, map_entry(od::STATUSWORD, 0, 16));
}

/// A full dictionary with defaults.
pub fn build(id: &SimIdentity) -> ObjectDictionary {
    use Access::*;
    use OdType::*;
    let mut od = ObjectDictionary::new();
    define_communication(&mut od, id);
    od.define(od::ABORT_CONNECTION, 0, I16, Rw, false, od::abort_connection::FAULT as u16 as u32);
    od.define(od::ERROR_CODE, 0, U16, Ro, true, 0);
    od.define(od::CONTROLWORD, 0, U16, Rw, true, 0);
    od.define(od::STATUSWORD, 0, U16, Ro, true, 0);
    od.define(od::MODES_OF_OPERATION, 0, I8, Rw, true, 0);
    od.define(od::MODES_DISPLAY, 0, I8, Ro, true, 0);
    od.define(od::POSITION_ACTUAL, 0, I32, Ro, true, 0);
    od.define(od::VELOCITY_ACTUAL, 0, I32, Ro, true, 0);
    od.define(od::TARGET_TORQUE, 0, I16, Rw, true, 0);
    od.define(od::MAX_TORQUE, 0, U16, Rw, true, id.max_torque_permille as u32);
    od.define(od::RATED_TORQUE, 0, U32, Ro, false, id.rated_torque_mnm);
    od.define(od::TORQUE_ACTUAL, 0, I16, Ro, true, 0);
    od.define(od::SUPPORTED_MODES, 0, U32, Ro, false, 1 << 9);
    od
}

/// Which PDO a communication / mapping index belongs to: (is_rpdo, k 0..4, is_mapping).
fn pdo_of(index: u16) -> Option<(bool, u16, bool)> {
    match index {
        0x1400..=0x1403 => Some((true, index - 0x1400, false)),
        0x1600..=0x1603 => Some((true, index - 0x1600, true)),
        0x1800..=0x1803 => Some((false, index - 0x1800, false)),
        0x1A00..=0x1A03 => Some((false, index - 0x1A00, true)),
        _ => None,
    }
}

fn comm_index(rpdo: bool, k: u16) -> u16 {
    if rpdo {
        od::RPDO_COMM + k
    } else {
        od::TPDO_COMM + k
    }
}

/// Whether a mapping entry may go in a PDO of this direction.
fn check_entry(od: &ObjectDictionary, rpdo: bool, entry: u32) -> Result<u8, u32> {
    let (index, sub, bits) = split_map_entry(entry);
    let e = od.entry(index, sub).ok_or(abort::NOT_MAPPABLE)?;
    if !e.mappable || e.ty.bits() != bits || (rpdo && e.access != Access::Rw) {
        return Err(abort::NOT_MAPPABLE);
    }
    Ok(bits)
}

/// An SDO write with the device's rules: existence, access and length first, then the
/// CiA 301 PDO rules (mapping only while the PDO is invalid and its count is 0; COB-ID not
/// changed while valid; transmission types 241..=251 reserved), the modes supported (0, 10),
/// the abort connection codes supported (0..=3) and the consumer heartbeat entry's reserved
/// bits (24..=31, must be 0).
pub fn sdo_write(od: &mut ObjectDictionary, index: u16, sub: u8, data: &[u8]) -> Result<(), u32> {
    let e = match od.entry(index, sub) {
        Some(e) => *e,
        None if od.has_index(index) => return Err(abort::NO_SUBINDEX),
        None => return Err(abort::NO_OBJECT),
    };
    if e.access == Access::Ro {
        return Err(abort::READ_ONLY);
    }
    if data.len() != e.ty.size() {
        return Err(if data.len() > e.ty.size() { abort::LENGTH_TOO_HIGH } else { abort::LENGTH_TOO_LOW });
    }
    let mut b = [0u8; 4];
    b[..data.len()].copy_from_slice(data);
    let v = u32::from_le_bytes(b);
    if let Some((rpdo, k, mapping)) = pdo_of(index) {
        let comm = comm_index(rpdo, k);
        let valid = od.get(comm, 1) & PDO_INVALID == 0;
        match (mapping, sub) {
            (false, 1) => {
                // Bit 29 (29-bit COB-ID) is not supported; bit 30 (RTR allowed / not) is
                // ignored, masters disagree on it.
                if v & 0x2000_0000 != 0 || (v & PDO_INVALID == 0 && v & 0x7FF == 0) {
                    return Err(abort::VALUE_RANGE);
                }
                if valid && v & PDO_INVALID == 0 && (v & 0x7FF) != (od.get(comm, 1) & 0x7FF) {
                    return Err(abort::VALUE_RANGE);
                }
            }
            (false, 2) if (241..=251).contains(&v) => return Err(abort::VALUE_RANGE),
            (true, _) if valid => return Err(abort::DEVICE_STATE),
            (true, 0) => {
                if v > 8 {
                    return Err(abort::VALUE_RANGE);
                }
                let mut bits = 0u32;
                for s in 1..=v as u8 {
                    bits += check_entry(od, rpdo, od.get(index, s))? as u32;
                }
                if bits > 64 {
                    return Err(abort::PDO_TOO_LONG);
                }
            }
            (true, _) => {
                if od.get(index, 0) != 0 {
                    return Err(abort::DEVICE_STATE);
                }
                check_entry(od, rpdo, v)?;
            }
            _ => {}
        }
    }
    if index == od::MODES_OF_OPERATION && !matches!(v as u8 as i8, 0 | od::MODE_CST) {
        return Err(abort::VALUE_RANGE);
    }
    if index == od::ABORT_CONNECTION && !(0..=3).contains(&(v as u16 as i16)) {
        return Err(abort::VALUE_RANGE);
    }
    if index == od::CONSUMER_HEARTBEAT_TIME && v >> 24 != 0 {
        return Err(abort::VALUE_RANGE);
    }
    od.write(index, sub, data)
}

/// Bytes mapped into PDO `map` (0x1600+k or 0x1A00+k).
pub fn mapped_len(od: &ObjectDictionary, map: u16) -> usize {
    (1..=od.get(map, 0).min(8) as u8).map(|s| (split_map_entry(od.get(map, s)).2 / 8) as usize).sum()
}

/// Pack TPDO `k` (0..4) from the current values; returns (bytes, len).
pub fn pack_tpdo(od: &ObjectDictionary, k: u16) -> ([u8; 8], usize) {
    let map = od::TPDO_MAP + k;
    let mut out = [0u8; 8];
    let mut pos = 0;
    for s in 1..=od.get(map, 0).min(8) as u8 {
        let (index, sub, bits) = split_map_entry(od.get(map, s));
        let n = (bits / 8) as usize;
        if pos + n > 8 {
            break;
        }
        out[pos..pos + n].copy_from_slice(&od.get(index, sub).to_le_bytes()[..n]);
        pos += n;
    }
    (out, pos)
}

/// Unpack RPDO `k` (0..4) into the dictionary. An error when `data` is shorter than the
/// mapping (nothing is written then); extra bytes are ignored.
pub fn unpack_rpdo(od: &mut ObjectDictionary, k: u16, data: &[u8]) -> Result<(), PdoLengthError> {
    let map = od::RPDO_MAP + k;
    let expected = mapped_len(od, map);
    if data.len() < expected {
        return Err(PdoLengthError { expected, got: data.len() });
    }
    let mut pos = 0;
    for s in 1..=od.get(map, 0).min(8) as u8 {
        let (index, sub, bits) = split_map_entry(od.get(map, s));
        let n = (bits / 8) as usize;
        let mut b = [0u8; 4];
        b[..n].copy_from_slice(&data[pos..pos + n]);
        od.set(index, sub, u32::from_le_bytes(b));
        pos += n;
    }
    Ok(())
}

/// The configured COB-ID of a valid PDO (`rpdo`, k 0..4), `None` when invalid.
pub fn pdo_cob(od: &ObjectDictionary, rpdo: bool, k: u16) -> Option<u16> {
    let v = od.get(comm_index(rpdo, k), 1);
    (v & PDO_INVALID == 0).then_some((v & 0x7FF) as u16)
}

/// Transmission type of PDO (`rpdo`, k).
pub fn pdo_type(od: &ObjectDictionary, rpdo: bool, k: u16) -> u8 {
    od.get(comm_index(rpdo, k), 2) as u8
}
