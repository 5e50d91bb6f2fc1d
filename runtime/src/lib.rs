//! The Cohort runtime: pacing, real-time set-up, timing statistics and the iceoryx2 plumbing
//! shared by every process of a run. Knows nothing of controllers, scenarios or records.

pub mod cleanup;
pub mod clock;
pub mod ipc;
pub mod realtime;
pub mod resources;
pub mod scheduler;
pub mod stats;
pub mod supervise;
pub mod tick;
pub mod timeouts;
