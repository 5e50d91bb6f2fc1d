//! A run's record: the column table every tool reads, and its sinks (CSV, MCAP of typed ROS 2
//! messages and Foxglove's scene), streamed from a lock-free ring by a writer thread, and served
//! live over the Foxglove WebSocket protocol. Knows nothing of controllers, scenarios or
//! processes.

pub mod cdr;
pub mod foxglove;
mod live;
mod mcap_io;
mod open;
mod repair;
mod ring;
mod scan;
mod schema;
mod stream;
mod table;

pub use live::{LiveChannel, LiveError, LiveServer, LiveStats};
pub use mcap_io::{now_ns, read_mcap, stream_rows, DerivedChannel, LiveSpec, McapRows, RecordError, RecordLayout, RowVisitor};
pub use open::{open_regular, OpenError};
pub use repair::{repair_mcap, Repair};
pub use ring::{row_ring, RowConsumer, RowProducer};
pub use schema::{layout, ChannelLayout, Column, SchemaError};
pub use stream::{RecordStream, StreamOptions, StreamReport};
pub use table::Record;
