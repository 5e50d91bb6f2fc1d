//! Subcommands of the `cohort` program, one module each.

pub mod model;
pub mod role;
pub mod simulate;
