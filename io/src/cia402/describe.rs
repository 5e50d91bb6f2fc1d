//! What the master reports, in the words a drive manual uses: object addresses as
//! `0x6007:00`, SDO abort codes and EMCY codes in hex with their CiA 301 / CiA 402 meaning, power
//! and NMT states by name, and always the node. Nothing here decides anything.

use super::cob::{Emcy, NmtState};
use super::master_types::{ConfigError, MasterEvent, NodeFailure, NodePhase};
use super::power::PowerState;
use super::sdo::abort_text;
use super::sdo_client::SdoOutcome;
use std::fmt;

/// The meaning of an emergency error code (CiA 301 §7.2.7.1 classes, the CiA 402 drive codes
/// most drives send); the class's name for a code not listed.
pub fn emcy_meaning(code: u16) -> &'static str {
    match code {
        0x0000 => "error reset or no error",
        0x1000 => "generic error",
        0x2310 => "continuous over-current",
        0x2320 => "short circuit at the outputs",
        0x2330 => "earth leakage",
        0x3110 => "mains over-voltage",
        0x3120 => "mains under-voltage",
        0x3210 => "DC link over-voltage",
        0x3220 => "DC link under-voltage",
        0x4210 => "excess temperature of the device",
        0x4310 => "excess temperature of the drive",
        0x5112 => "supply voltage of the electronics too low",
        0x5530 => "data storage (EEPROM) fault",
        0x6010 => "software reset (watchdog)",
        0x6320 => "parameter error",
        0x7121 => "motor blocked",
        0x7305 => "incremental sensor 1 fault",
        0x7310 => "speed sensor fault",
        0x7320 => "position sensor fault",
        0x8110 => "CAN overrun (objects lost)",
        0x8120 => "CAN in error passive mode",
        0x8130 => "life guard or heartbeat error (the drive lost the master)",
        0x8140 => "recovered from bus off",
        0x8150 => "CAN-ID collision",
        0x8210 => "PDO not processed: length error",
        0x8220 => "PDO length exceeded",
        0x8240 => "unexpected SYNC data length",
        0x8250 => "RPDO timeout",
        0x8611 => "following error",
        0x8612 => "reference limit",
        0xFF00..=0xFFFF => "device-specific error",
        _ => match code >> 12 {
            0x1 => "generic error",
            0x2 => "current",
            0x3 => "voltage",
            0x4 => "temperature",
            0x5 => "device hardware",
            0x6 => "device software",
            0x7 => "additional modules",
            0x8 if code >> 8 == 0x81 => "communication",
            0x8 if code >> 8 == 0x82 => "protocol error",
            0x8 => "monitoring",
            0x9 => "external error",
            0xF => "additional functions",
            _ => "unknown error class",
        },
    }
}

/// A power state as CiA 402 names it.
pub fn power_state_name(s: PowerState) -> &'static str {
    match s {
        PowerState::NotReadyToSwitchOn => "not ready to switch on",
        PowerState::SwitchOnDisabled => "switch on disabled",
        PowerState::ReadyToSwitchOn => "ready to switch on",
        PowerState::SwitchedOn => "switched on",
        PowerState::OperationEnabled => "operation enabled",
        PowerState::QuickStopActive => "quick stop active",
        PowerState::FaultReactionActive => "fault reaction active",
        PowerState::Fault => "fault",
    }
}

/// An NMT state as CiA 301 names it.
pub fn nmt_state_name(s: NmtState) -> &'static str {
    match s {
        NmtState::BootUp => "boot-up",
        NmtState::Stopped => "stopped",
        NmtState::Operational => "operational",
        NmtState::PreOperational => "pre-operational",
    }
}

impl fmt::Display for Emcy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "EMCY 0x{:04X} ({}), error register 0x{:02X}", self.code, emcy_meaning(self.code), self.register)?;
        if self.vendor != [0; 5] {
            let v = self.vendor;
            write!(f, ", vendor bytes {:02X} {:02X} {:02X} {:02X} {:02X}", v[0], v[1], v[2], v[3], v[4])?;
        }
        Ok(())
    }
}

impl fmt::Display for SdoOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            SdoOutcome::Downloaded => f.write_str("written"),
            SdoOutcome::Uploaded { data, len } => write!(f, "read 0x{:0width$X}", u32::from_le_bytes(data), width = 2 * len as usize),
            SdoOutcome::Aborted(code) => write!(f, "aborted 0x{code:08X} ({})", abort_text(code)),
            SdoOutcome::TimedOut => f.write_str("not answered (SDO timeout, every retry)"),
            SdoOutcome::Protocol => f.write_str("answered out of protocol (aborted 0x05040001)"),
        }
    }
}

impl fmt::Display for NodeFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            NodeFailure::Sdo { index, sub, outcome } => write!(f, "0x{index:04X}:{sub:02X} {outcome}"),
            NodeFailure::NotCia402(v) => {
                write!(f, "0x1000:00 device type 0x{v:08X}: profile {} is not CiA 402 (a drive reports 402 = 0x0192)", v & 0xFFFF)
            }
            NodeFailure::BadRatedTorque(v) => write!(f, "0x6076:00 rated torque {v} mN·m: a drive's is more than 0"),
            NodeFailure::RatedTorqueUnknown { code } => {
                write!(f, "0x6076:00 aborted 0x{code:08X} ({}) and no rated torque configured (set drives.rated_torque)", abort_text(code))
            }
            NodeFailure::StartTimeout => f.write_str("no TPDO within the start timeout after NMT start"),
            NodeFailure::Rebooted => f.write_str("sent a boot-up message: it reset and lost its configuration"),
            NodeFailure::LeftOperational(s) => write!(f, "left NMT operational (its heartbeat says {})", nmt_state_name(s)),
        }
    }
}

impl fmt::Display for NodePhase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NodePhase::Configuring => f.write_str("configuring (SDO, pre-operational)"),
            NodePhase::Starting => f.write_str("NMT start sent, no TPDO yet"),
            NodePhase::Operational => f.write_str("operational"),
            NodePhase::Ended => f.write_str("ended (pre-operational)"),
            NodePhase::Failed(why) => write!(f, "failed: {why}"),
        }
    }
}

impl fmt::Display for MasterEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            MasterEvent::Configured { node } => write!(f, "node {node}: configured; NMT start sent"),
            MasterEvent::Operational { node } => write!(f, "node {node}: operational (first TPDO)"),
            MasterEvent::Enabled { node } => write!(f, "node {node}: operation enabled"),
            MasterEvent::Failed { node, failure } => write!(f, "node {node}: failed: {failure}"),
            MasterEvent::Emcy { node, emcy } => write!(f, "node {node}: {emcy}"),
            MasterEvent::DriveFault { node, statusword } => {
                write!(f, "node {node}: statusword 0x{statusword:04X}: the drive is in fault")
            }
            MasterEvent::HeartbeatLost { node, at } => write!(f, "node {node}: heartbeat lost at {:.3} s", at.as_secs_f64()),
            MasterEvent::PdoStale { node, at } => write!(f, "node {node}: TPDOs stopped at {:.3} s", at.as_secs_f64()),
            MasterEvent::TorqueRefused { node } => write!(f, "node {node}: a non-finite torque was refused; quick stop"),
            MasterEvent::OptionalMissing { node, index, sub, code, instead } => {
                write!(f, "node {node}: 0x{index:04X}:{sub:02X} aborted 0x{code:08X} ({}); {instead}", abort_text(code))
            }
            MasterEvent::Ended { node, state, nmt } => write!(
                f,
                "node {node}: ended in {} / NMT {}",
                state.map_or("an unknown power state", power_state_name),
                nmt.map_or("unknown", nmt_state_name)
            ),
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::NoDrives => f.write_str("no drives"),
            ConfigError::BadNodeId(n) => write!(f, "node id {n} is not 1..=127"),
            ConfigError::DuplicateNodeId(n) => write!(f, "node id {n} is given twice"),
            ConfigError::ZeroCountsPerRev(n) => write!(f, "node {n}: counts per revolution is 0"),
            ConfigError::BadTorqueLimit(l) => write!(f, "torque limit {l} ‰ is not 0..=32767"),
            ConfigError::ZeroHeartbeatPeriod => f.write_str("the heartbeat period is 0 ms"),
            ConfigError::BadMasterNodeId(n) => write!(f, "master node id {n} is not 1..=127"),
            ConfigError::MasterNodeIdTaken(n) => write!(f, "master node id {n} is also a drive's"),
            ConfigError::BadConsumerTimeout(t) => {
                write!(f, "consumer timeout {t:?}: 0x1016 takes whole ms, 1..=65535, longer than the heartbeat period")
            }
            ConfigError::BadAbortOption(o) => write!(f, "abort connection option {o} is not 0..=3 (0x6007)"),
            ConfigError::BadRobot { node, robot } => write!(f, "node {node}: robot {robot} on a bus of fewer drives"),
            ConfigError::BadRatedTorque(n) => write!(f, "node {n}: a configured rated torque is more than 0 mN·m"),
        }
    }
}

impl std::error::Error for ConfigError {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cia402::sdo::abort;

    #[test]
    fn codes_are_hex_with_their_meaning_and_the_node() {
        let f = NodeFailure::Sdo { index: 0x6007, sub: 0, outcome: SdoOutcome::Aborted(abort::NO_OBJECT) };
        assert_eq!(f.to_string(), "0x6007:00 aborted 0x06020000 (object does not exist)");
        let e = MasterEvent::Emcy { node: 2, emcy: Emcy { code: 0x8130, register: 0x11, vendor: [0; 5] } };
        assert_eq!(e.to_string(), "node 2: EMCY 0x8130 (life guard or heartbeat error (the drive lost the master)), error register 0x11");
        assert_eq!(emcy_meaning(0x2311), "current");
        assert_eq!(emcy_meaning(0x8199), "communication");
        assert_eq!(emcy_meaning(0xFF42), "device-specific error");
        let read = SdoOutcome::Uploaded { data: [0x92, 0x01, 0x02, 0x00], len: 4 };
        assert_eq!(read.to_string(), "read 0x00020192");
        assert_eq!(MasterEvent::DriveFault { node: 7, statusword: 0x0208 }.to_string(), "node 7: statusword 0x0208: the drive is in fault");
    }
}
