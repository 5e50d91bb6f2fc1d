//! What the IO process does for one CAN bus and the robots on it: their drives (CiA 402 over
//! a CAN transport) and each robot's wrist force sensor (Net F/T over UDP), read as joint
//! states and a sensor-frame force (the robot's codec, [`crate::robot`], makes them the
//! readings the plant would publish), and their joint torques turned into drive frames.
//!
//! One period of [`Station`]: [`Station::command`] per robot, [`Station::send`] (SYNC and the
//! RPDOs), then [`Station::collect`] (waits, until a deadline, for the TPDOs answering that
//! SYNC, reads the newest force records) → a [`StationSample`] per robot. Device faults are
//! flags in the sample; the robot's drives are quick-stopped by the master on any of them.

mod config;
mod devices;
mod mapping;
mod slot;
mod together;
mod wait;

pub use config::{ForceSensorConfig, RobotConfig, StationConfig, TransportConfig};
pub use devices::{DriveEnd, Station, StationCounters, StationError};
pub use mapping::{JointMap, SensorMount};
pub use slot::{StationSample, MAX_JOINTS, REENABLE_GRACE, REENABLE_SYNCS};
pub use together::{bring_up_together, end_together};
pub use wait::wait_readable;

/// Sample flag: a drive reported a fault (EMCY or statusword), or a node failed.
pub const FAULT_DRIVE: u32 = 1;
/// Sample flag: a drive's heartbeat was lost.
pub const FAULT_HEARTBEAT: u32 = 2;
/// Sample flag: a drive's TPDOs stopped arriving.
pub const FAULT_PDO: u32 = 4;
/// Sample flag: the force sensor is silent or reports a fault.
pub const FAULT_FORCE: u32 = 8;
/// Sample flag: the drives are not (all) in operation enabled.
pub const FAULT_NOT_ENABLED: u32 = 16;
/// Sample flag: a torque command was refused as non-finite.
pub const FAULT_TORQUE: u32 = 32;

/// Names of the flags set in `flags`, for reports.
pub fn fault_names(flags: u32) -> Vec<&'static str> {
    [
        (FAULT_DRIVE, "drive fault"),
        (FAULT_HEARTBEAT, "heartbeat lost"),
        (FAULT_PDO, "PDOs stale"),
        (FAULT_FORCE, "force sensor fault"),
        (FAULT_NOT_ENABLED, "drives not enabled"),
        (FAULT_TORQUE, "non-finite torque refused"),
    ]
    .into_iter()
    .filter(|(f, _)| flags & f != 0)
    .map(|(_, n)| n)
    .collect()
}
