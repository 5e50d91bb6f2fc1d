//! Physics of the Cohort collective (docs/model.md): the ground truth every controller is judged
//! against. Pure library: plain values in, plain values out; no processes, clocks or IPC.

pub mod arm2r;
pub mod collective;
pub mod geometry;
pub mod hosted;
pub mod obstacle;
pub mod params;
pub mod sensors;
pub mod unicycle;
pub mod wall;
pub mod wmm;

pub use params::{ArmParams, LinkParams, ParamError, WmmParams};
