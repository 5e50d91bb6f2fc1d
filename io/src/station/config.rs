//! How the IO process reaches one bus's devices: plain values, filled from the scenario.

use super::mapping::JointMap;
use crate::cia402::MasterConfig;
use crate::netft::NetFtConfig;
use std::net::SocketAddr;
use std::time::Duration;

/// Which CAN transport carries the drives' frames.
#[derive(Debug, Clone, PartialEq)]
pub enum TransportConfig {
    /// A Linux CAN interface (`can0`), brought up with `ip link set can0 up type can bitrate …`.
    SocketCan { interface: String },
    /// cannelloni CAN-over-UDP: our socket and the peer's (a gateway, or simulated drives).
    Cannelloni { local: SocketAddr, remote: SocketAddr },
}

/// One robot on the bus: its drives' joint conventions, one per drive in joint order (a WMM:
/// wheel R, wheel L, joint 1, joint 2), and its wrist sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotConfig {
    pub joints: Vec<JointMap>,
    pub force: Option<ForceSensorConfig>,
}

/// The wrist force sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceSensorConfig {
    /// Address, calibration (already resolved), silence timeout.
    pub client: NetFtConfig,
    /// Software tare at start-up over this many healthy records (0: none): the sensor must
    /// be free of contact then.
    pub tare: u32,
}

/// Everything the station of one bus needs.
#[derive(Debug, Clone, PartialEq)]
pub struct StationConfig {
    pub transport: TransportConfig,
    /// Every drive on the bus, robot by robot (`DriveConfig::robot` 0, 1, …): node ids,
    /// counts per revolution, heartbeat and PDO supervision.
    pub master: MasterConfig,
    /// The robots on the bus, in the order of their `DriveConfig::robot`.
    pub robots: Vec<RobotConfig>,
    /// How long, after SYNC, to wait for the drives' answers before using what is there.
    pub answer_timeout: Duration,
}
