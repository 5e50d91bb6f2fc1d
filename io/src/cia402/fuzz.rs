//! Fuzz-ready entry points: arbitrary bytes in, never a panic out (a panic is a bug found).
//! Each also checks the invariants that must hold for any input: what parses re-encodes to
//! the same value, servers answer only with well-formed frames, applied torque stays within
//! the drive's limit.

use super::cob::{self, COB_RPDO, COB_SDO_RX, COB_SDO_TX, COB_TPDO};
use super::master::Master;
use super::master_types::{MasterConfig, NodePhase};
use super::pdo::{Rpdo1, Tpdo1, Tpdo2};
use super::sdo::{SdoRequest, SdoResponse};
use super::sdo_client::{SdoClient, SdoJob};
use super::sim_bus::SimBus;
use super::sim_drive::{SimDrive, SimDriveConfig};
use crate::can::CanFrame;
use std::time::Duration;

fn payload(data: &[u8]) -> &[u8] {
    &data[..data.len().min(8)]
}

/// SDO: request and response parsers (round trip), the simulated drive's server (answers
/// are 8-byte responses that parse), and the client with a transfer in flight.
pub fn fuzz_sdo(data: &[u8]) {
    if let Ok(r) = SdoRequest::parse(data) {
        assert_eq!(SdoRequest::parse(&r.encode()), Ok(r));
    }
    if let Ok(r) = SdoResponse::parse(data) {
        assert_eq!(SdoResponse::parse(&r.encode()), Ok(r));
    }
    let mut drive = SimDrive::new(SimDriveConfig::new(1));
    let req = CanFrame::new(COB_SDO_RX + 1, payload(data)).expect("≤ 8 bytes");
    for f in drive.step(Duration::ZERO, &[req]) {
        if f.std_id() == Some(COB_SDO_TX + 1) {
            assert_eq!(f.len(), 8);
            assert!(SdoResponse::parse(f.data()).is_ok());
        }
    }
    let mut client = SdoClient::new(1, Duration::from_millis(10), 1);
    let (index, sub) = match data {
        [_, a, b, c, ..] => (u16::from_le_bytes([*a, *b]), *c),
        _ => (0x6041, 0),
    };
    let job = if data.first().is_some_and(|b| b & 1 == 0) { SdoJob::read(index, sub) } else { SdoJob::write_u16(index, sub, 7) };
    client.push(job);
    let mut out = Vec::new();
    client.poll(Duration::ZERO, &mut out);
    let _ = client.on_response(payload(data), &mut out);
    client.poll(Duration::from_millis(100), &mut out);
    assert!(out.iter().all(|f| f.len() == 8));
}

/// PDO: layout round trips, then the bytes as RPDO1 into an operational simulated drive and
/// as TPDO1 / TPDO2 into an operational master (both started through a real start-up).
pub fn fuzz_pdo(data: &[u8]) {
    if let Ok(p) = Rpdo1::decode(data) {
        assert_eq!(Rpdo1::decode(&p.encode()), Ok(p));
    }
    if let Ok(p) = Tpdo1::decode(data) {
        assert_eq!(Tpdo1::decode(&p.encode()), Ok(p));
    }
    if let Ok(p) = Tpdo2::decode(data) {
        assert_eq!(Tpdo2::decode(&p.encode()), Ok(p));
    }
    let master = Master::new(MasterConfig::new(&[1])).expect("valid config");
    let mut bus = SimBus::new(master, vec![SimDrive::new(SimDriveConfig::new(1))], Duration::from_millis(1));
    let up = bus.run_until(200, |b| b.master.node(0).is_some_and(|n| n.phase == NodePhase::Operational));
    assert!(up.is_some(), "start-up against the simulated drive");
    let p = payload(data);
    let pick = data.first().copied().unwrap_or(0);
    let cob = match pick % 3 {
        0 => COB_RPDO[0] + 1,
        1 => COB_TPDO[0] + 1,
        _ => COB_TPDO[1] + 1,
    };
    let f = CanFrame::new(cob, p).expect("≤ 8 bytes");
    if cob == COB_RPDO[0] + 1 {
        bus.inject_to_drives(f);
        bus.inject_to_drives(cob::sync_frame());
    } else {
        bus.inject_to_master(f);
    }
    bus.run(3);
    let max = SimDriveConfig::new(1).max_torque_permille as i16;
    assert!(bus.drives[0].applied_permille().unsigned_abs() <= max as u16);
    let n = bus.master.node(0).expect("node 0");
    assert!(n.last_target_permille.unsigned_abs() <= 1000);
}
