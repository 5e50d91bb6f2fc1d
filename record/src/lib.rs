//! A run's record: the column table every tool reads, and its sinks (CSV, MCAP), written at
//! once or streamed from a lock-free ring by a writer thread. Knows nothing of controllers,
//! scenarios or processes.

mod mcap_io;
mod ring;
mod stream;
mod table;

pub use mcap_io::{read_mcap, write_mcap, McapRows, RecordError};
pub use ring::{row_ring, RowConsumer, RowProducer};
pub use stream::{RecordStream, StreamOptions, StreamReport};
pub use table::Record;
