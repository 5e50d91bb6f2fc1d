//! The simulated drive's heartbeat consumer (CiA 301 0x1016) and its reaction to a lost
//! master (CiA 402 abort connection option code 0x6007).
//!
//! 0x1016 sub 1 names one producer (bits 16..=23, the master's node id) and a time in ms
//! (bits 0..=15); node id 0 or above 127, or time 0, means unused (the default: nothing is
//! consumed). The consumer runs in pre-operational and operational (CiA 301 has it in every
//! state after boot-up; in stopped a drive sends no EMCY, so it is left out here): its timer
//! starts when 0x1016 is written or the NMT state changes (a simplification: CiA 301 starts
//! it at the producer's first heartbeat), and restarts at every heartbeat from the producer, so a master that
//! never sends one is caught too — and a master that ends a run without switching the
//! consumer off (0x1016:01 = 0) leaves drives that raise EMCY 0x8130 once it is gone. More
//! than the consumer time without one is a loss, acted on once:
//!
//! - 0x6007 = 3: the quick stop command (operation enabled → quick stop active);
//! - 2: the disable voltage command (→ switch-on disabled);
//! - 1: a drive fault (fault reaction active → fault; 0x603F = 0x8130);
//! - 0: no action.
//!
//! Either way torque goes to 0 where the state says so, the error register gets its
//! communication bit (0x11), and one EMCY 0x8130 (heartbeat error) is sent. Until a heartbeat
//! from the producer arrives again, enable operation is refused (options 1..=3): the drive
//! stays out of operation enabled whatever RPDOs still come. When heartbeats come back the
//! loss is over (the error register is cleared and EMCY 0x0000 sent, unless the drive is in
//! fault: then the fault reset does it); the drive does not re-enable by itself, the master
//! brings it back through the power state machine (from quick stop active: disable voltage,
//! then shutdown, switch on, enable operation; from fault: a fault-reset edge first).

use super::cob::{emcy_code, parse_heartbeat, NmtState};
use super::heartbeat::HeartbeatMonitor;
use super::od::{self, abort_connection};
use super::sim_drive::SimDrive;
use crate::can::CanFrame;
use std::time::Duration;

/// Error register bits set by a consumer loss: generic (bit 0) and communication (bit 4).
const REGISTER_COMMUNICATION: u32 = 0x11;

/// The consumer's state.
#[derive(Debug, Clone, Default)]
pub(super) struct Consumer {
    /// Armed while NMT operational with a used 0x1016 entry.
    monitor: Option<HeartbeatMonitor>,
    /// Timed out, and no heartbeat from the producer since.
    lost: bool,
}

impl SimDrive {
    /// The used 0x1016 sub 1 entry: (producer node id, ms).
    fn consumer_entry(&self) -> Option<(u8, u16)> {
        od::split_consumer_heartbeat(self.od.get(od::CONSUMER_HEARTBEAT_TIME, 1))
    }

    /// The abort connection option code (0x6007).
    fn abort_option(&self) -> i16 {
        self.od.get_signed(od::ABORT_CONNECTION, 0) as i16
    }

    /// (Re)start the consumer's timer at `now`, or stop it when the entry is unused: on NMT
    /// state changes and when 0x1016 is written.
    pub(super) fn consumer_arm(&mut self, now: Duration) {
        self.consumer.monitor = match (self.nmt, self.consumer_entry()) {
            (NmtState::Operational | NmtState::PreOperational, Some((_, ms))) => {
                let mut m = HeartbeatMonitor::new(Duration::from_millis(ms as u64));
                m.arm(now);
                Some(m)
            }
            _ => None,
        };
    }

    /// A heartbeat frame from node `node` was seen on the bus.
    pub(super) fn consumer_heartbeat(&mut self, now: Duration, node: u8, data: &[u8], out: &mut Vec<CanFrame>) {
        let Some((producer, _)) = self.consumer_entry() else { return };
        let Some(state) = parse_heartbeat(data).filter(|_| node == producer) else { return };
        if let Some(m) = &mut self.consumer.monitor {
            m.on_heartbeat(now, state);
        }
        if std::mem::take(&mut self.consumer.lost) && !self.power.state().is_fault() {
            self.od.set(od::ERROR_REGISTER, 0, 0);
            self.emcy(emcy_code::NO_ERROR, 0, out);
        }
    }

    /// Check the timer at `now`; on a new loss apply 0x6007 and send EMCY 0x8130.
    pub(super) fn consumer_check(&mut self, now: Duration, out: &mut Vec<CanFrame>) {
        let Some(m) = &mut self.consumer.monitor else { return };
        if !m.check(now).1 {
            return;
        }
        self.consumer.lost = true;
        self.counters.consumer_timeouts += 1;
        match self.abort_option() {
            abort_connection::FAULT => {
                // Fault reaction, 0x603F / 0x1001, EMCY 0x8130, torque 0.
                self.raise_fault(emcy_code::HEARTBEAT, out);
                self.refresh();
                return;
            }
            abort_connection::DISABLE_VOLTAGE => self.power.disable_voltage(),
            abort_connection::QUICK_STOP => self.power.quick_stop(),
            _ => {}
        }
        let register = self.od.get(od::ERROR_REGISTER, 0) | REGISTER_COMMUNICATION;
        self.od.set(od::ERROR_REGISTER, 0, register);
        self.emcy(emcy_code::HEARTBEAT, register as u8, out);
        self.apply_torque();
        self.refresh();
    }

    /// Enable operation is refused: the master's heartbeat is lost and 0x6007 asks for a
    /// reaction.
    pub(super) fn consumer_interlock(&self) -> bool {
        self.consumer.lost && self.consumer_entry().is_some() && self.abort_option() != abort_connection::NO_ACTION
    }

    /// The master's heartbeat timed out and has not come back.
    pub fn master_heartbeat_lost(&self) -> bool {
        self.consumer.lost
    }
}
