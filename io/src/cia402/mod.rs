//! CANopen CiA 402 drives in cyclic synchronous torque (docs/protocols.md, CiA 402): the
//! protocol pieces (COB-IDs, NMT, SYNC, EMCY, heartbeat, SDO expedited, the CST PDO layouts,
//! the power state machine), a master, a simulated drive, and an in-process bus joining them.
//! Master and drive are pure state machines, `step(now, frames in) -> frames out`: testable
//! without sockets and without clocks, and carried over any [`crate::can::CanTransport`] by
//! [`link::exchange`].

pub mod cob;
pub mod describe;
pub mod fuzz;
pub mod heartbeat;
pub mod link;
pub mod master;
mod master_end;
mod master_rx;
mod master_startup;
pub mod master_types;
pub mod od;
pub mod pdo;
pub mod power;
pub mod sdo;
pub mod sdo_client;
pub mod sim_bus;
mod sim_consumer;
pub mod sim_drive;
pub mod sim_io;
mod sim_malformed;
pub mod sim_od;
mod sim_sdo;
pub mod wire;

pub use describe::{emcy_meaning, nmt_state_name, power_state_name};
pub use fuzz::{fuzz_pdo, fuzz_sdo};
pub use master::{emcy_is_fault, to_permille, Master};
pub use master_end::{EndStage, END_STAGE_TIMEOUT};
pub use master_types::{
    ConfigError, DriveConfig, Feedback, MasterConfig, MasterCounters, MasterEvent, NodeFailure, NodePhase, NodeStatus, StopFlags,
};
pub use power::{PowerGoal, PowerState};
pub use sim_bus::SimBus;
pub use sim_drive::{Malformed, SimDrive, SimDriveConfig};
pub use sim_io::DriveIo;
pub use wire::{WireMonitor, WireReport};
