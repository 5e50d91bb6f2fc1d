//! Subcommands of the `cohort` program, one module each.

pub mod model;
pub mod simulate;
