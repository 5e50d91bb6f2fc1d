//! `cohort bench …`: evidence a user can regenerate on their own target. The report that
//! collects it, and the lock-step profile, are developer tools (`tools/`, `cohort-tools`).

pub mod chain;
pub mod hold;
pub mod ipc;
pub mod jitter;
