//! The tick protocol, in one place: the scheduler's [`TickLedger`] (what a tick applies, who
//! is late, held or faulted) and a role's [`Intake`] (which answers it uses), over
//! [`AgentSet`]s. Pure types, unit-tested rule by rule; the loops only wire them to IPC.

mod agent_set;
mod intake;
mod ledger;

pub use agent_set::AgentSet;
pub use intake::{Applied, Intake};
pub use ledger::{AgentCounts, DeadlineReport, Fault, FaultCause, HoldPolicy, Readmit, TickLedger, TooManyAgents, Verdict};
