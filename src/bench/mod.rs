//! `cohort bench …`: evidence a user can regenerate on their own target (issue 6).

pub mod chain;
pub mod ipc;
pub mod jitter;
pub mod plot;
pub mod profile;
pub mod report;
