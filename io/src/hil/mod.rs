//! Simulated devices hosted beside a plant model (hardware-in-the-loop): drives that serve a
//! CAN transport from their own thread, as real drives answer a bus whenever frames arrive,
//! and a force sensor paced by the host, so that a lock-step run stays reproducible.

mod arm_devices;
mod drive_host;

pub use arm_devices::{SimArmConfig, SimArmDevices};
pub use drive_host::{DriveCommand, DriveHost};
