//! How the IO process reaches one robot's devices: plain values, filled from the scenario.

use super::mapping::{JointMap, SensorMount};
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

/// The drives of one robot, one per joint, in joint order.
#[derive(Debug, Clone, PartialEq)]
pub struct DrivesConfig {
    pub transport: TransportConfig,
    /// Node ids, counts per revolution, heartbeat and PDO supervision.
    pub master: MasterConfig,
    pub joints: Vec<JointMap>,
}

/// The wrist force sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceSensorConfig {
    /// Address, calibration (already resolved), silence timeout.
    pub client: NetFtConfig,
    pub mount: SensorMount,
    /// Software tare at start-up over this many healthy records (0: none): the sensor must
    /// be free of contact then.
    pub tare: u32,
}

/// Everything the station needs.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmStationConfig {
    pub drives: DrivesConfig,
    pub force: Option<ForceSensorConfig>,
    /// How long, after SYNC, to wait for the drives' answers before using what is there.
    pub answer_timeout: Duration,
}
