//! Payload level (thesis (4.39)–(4.44)): what the collective must do to the payload, and each
//! agent's share of it.

pub mod estimate;
pub mod grasp;
pub mod law;

pub use estimate::{estimate, PayloadEstimate, PinMeasurement};
pub use grasp::{AgentShare, GraspError, GraspMatrix};
pub use law::{PayloadDemand, PayloadLaw, PoseReference};
