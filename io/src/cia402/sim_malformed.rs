//! Malformed frames a simulated drive can be told to send (fault injection for the master's
//! input checks): each kind is sent once, at the drive's next step.

use super::cob;
use super::sim_drive::SimDrive;
use crate::can::CanFrame;

/// Malformed frames a drive can be told to send once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Malformed {
    /// TPDO1 with 3 bytes.
    ShortTpdo1,
    /// TPDO2 with 2 bytes.
    ShortTpdo2,
    /// Heartbeat with an unknown state byte (0x42).
    BadHeartbeatState,
    /// Heartbeat with 2 bytes.
    LongHeartbeat,
    /// EMCY with 1 byte.
    ShortEmcy,
    /// SDO response with 2 bytes.
    ShortSdo,
    /// A 29-bit frame carrying TPDO1's id (not CANopen here).
    ExtendedTpdo1,
}

impl SimDrive {
    pub(super) fn malformed_frame(&self, m: Malformed) -> CanFrame {
        let n = self.cfg.node_id as u16;
        match m {
            Malformed::ShortTpdo1 => cob::frame(cob::COB_TPDO[0] + n, &[0x27, 0x02, 0x00]),
            Malformed::ShortTpdo2 => cob::frame(cob::COB_TPDO[1] + n, &[0x00, 0x00]),
            Malformed::BadHeartbeatState => cob::frame(cob::COB_HEARTBEAT + n, &[0x42]),
            Malformed::LongHeartbeat => cob::frame(cob::COB_HEARTBEAT + n, &[0x05, 0x00]),
            Malformed::ShortEmcy => cob::frame(cob::COB_EMCY + n, &[0x10]),
            Malformed::ShortSdo => cob::frame(cob::COB_SDO_TX + n, &[0x60, 0x17]),
            Malformed::ExtendedTpdo1 => CanFrame::new_extended((cob::COB_TPDO[0] + n) as u32, &[0; 8]).expect("29-bit id"),
        }
    }
}
