//! Controllers of the Cohort agents (CONTROL.md): pure code, an observation in, a command out.
//! Deterministic and allocation-free per tick; the runtime hosts each in its own process.

pub mod controllers;
pub mod force;
pub mod interface;
pub mod payload;
pub mod reference;
pub mod scenario;
pub mod sim;
pub mod wmm;
pub mod unicycle;
