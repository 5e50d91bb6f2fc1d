//! Scenarios: the file schema and its validation (`file:line: field` errors), the build of a
//! plant and its agents, the in-process closed loop, the pass criteria and the recorder.
//! Pure: no processes, clocks or IPC.

pub mod closed_loop;
pub mod criteria;
pub mod degradation;
pub mod record_schema;
pub mod recorder;
pub mod scene;
mod schema;
pub mod text_file;

pub use schema::*;
