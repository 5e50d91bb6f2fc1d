//! Simulated devices hosted beside a plant model (hardware-in-the-loop): drives that serve a
//! CAN transport from their own thread, as real drives answer a bus whenever frames arrive,
//! and a force sensor paced by the host, so that a lock-step run stays reproducible.

mod drive_host;
mod robot_devices;
mod sim_pose;

pub use drive_host::{DriveCommand, DriveHost, HostReport};
pub use robot_devices::{SimRobotConfig, SimRobotDevices};
pub use sim_pose::SimPoseSource;
