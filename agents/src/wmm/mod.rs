//! Controllers for wheeled mobile manipulators: the operational-space split and the
//! cooperative payload-transport agent (thesis §4.4, §6.1).

pub mod cooperative;
pub mod motion;
pub mod operational;

pub use operational::OperationalSpace;
