//! The Cohort runtime: pacing, real-time set-up, timing statistics, messages and the
//! iceoryx2 plumbing shared by every process of a run.

pub mod cleanup;
pub mod clock;
pub mod ipc;
pub mod messages;
pub mod realtime;
pub mod record;
pub mod stats;
