//! A run's record: the column table every tool reads, and its sinks (CSV, MCAP). Knows nothing
//! of controllers, scenarios or processes.

mod mcap_io;
mod table;

pub use mcap_io::{read_mcap, write_mcap, RecordError};
pub use table::Record;
