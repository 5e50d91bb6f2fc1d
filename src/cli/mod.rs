//! Subcommands of the `cohort` program, one module each.

pub mod device;
pub mod model;
pub mod replay;
pub mod role;
pub mod run_dir;
pub mod run_tools;
pub mod simulate;
