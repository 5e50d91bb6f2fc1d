//! Control: the controller interface, the command guard and every control law, pure code
//! (an observation in, a command out). Deterministic and allocation-free per tick; knows
//! nothing of scenarios, processes, clocks, IPC or records.

pub mod controllers;
pub mod force;
pub mod interface;
pub mod payload;
pub mod reference;
pub mod unicycle;
pub mod wmm;
