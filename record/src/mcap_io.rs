//! The run's record as MCAP: one channel per group of columns (`/payload`, `/agent0`, …), each
//! a ROS 2 message (`ros2msg` schema, CDR body, every value a `float64` with its unit in the
//! schema), so Foxglove, PlotJuggler and ROS 2 tools decode it as it is; channels derived from
//! the rows in the writer thread (the 3D scene) beside them; zstd-compressed chunks; `log_time`
//! on the wall clock (the run's start plus the tick's time). [`McapRows`] encodes rows one by
//! one; [`read_mcap`] reads a finished file, or what a killed run had flushed.

use crate::cdr::{read_f64s, CdrWriter};
use crate::live::{LiveChannel, LiveServer, LiveStats};
use crate::schema::{layout, ChannelLayout, Column, SchemaError};
use crate::Record;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// A record that could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: {message}", path.display())]
    McapFile { path: PathBuf, message: String },
    #[error("{}", describe(.0))]
    Mcap(#[from] mcap::McapError),
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    #[error("record schema: {0}")]
    Schema(#[from] SchemaError),
    #[error("channel {topic}: {message}")]
    Message { topic: String, message: String },
    #[error("{0}")]
    Live(#[from] crate::live::LiveError),
}

/// An MCAP error in words, with the operating system's own for an I/O one ("No space left on
/// device", "File too large").
fn describe(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => io.to_string(),
        e => e.to_string(),
    }
}

/// Tools report at the CLI edge, as text.
impl From<RecordError> for String {
    fn from(e: RecordError) -> String {
        e.to_string()
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RecordError + '_ {
    move |source| RecordError::Io { path: path.to_path_buf(), source }
}

/// A channel computed from the rows by the writer thread, off the control loop (the 3D
/// scene): at most one message per `interval_ns` of tick time.
pub trait DerivedChannel: Send {
    fn topic(&self) -> String;
    /// ROS 2 type name and definition (`ros2msg`).
    fn schema_name(&self) -> String;
    fn schema(&self) -> String;
    fn interval_ns(&self) -> u64;
    /// Encodes the message for `row` (columns in record order) into `buf` as CDR.
    fn encode(&mut self, row: &[f64], stamp_ns: u64, buf: &mut Vec<u8>);
}

/// What a record holds: the run's id, its columns, the channels derived from them, and the
/// wall-clock time of tick time 0.
pub struct RecordLayout {
    pub scenario_id: String,
    pub columns: Vec<Column>,
    pub derived: Vec<Box<dyn DerivedChannel>>,
    /// ns since the UNIX epoch at tick time 0: each message's `log_time` is this plus its time.
    pub start_ns: u64,
    /// Serve the same channels live over the Foxglove WebSocket protocol.
    pub live: Option<LiveSpec>,
}

/// Where and how often the live view serves the record's channels.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveSpec {
    /// `HOST:PORT` to listen on (port 0: any free one).
    pub addr: String,
    /// Messages per channel per second of tick time (the 3D scene keeps its own rate if lower).
    pub rate_hz: f64,
}

impl RecordLayout {
    /// Columns alone, starting now.
    pub fn new(scenario_id: &str, columns: Vec<Column>) -> Self {
        RecordLayout { scenario_id: scenario_id.to_string(), columns, derived: Vec::new(), start_ns: now_ns(), live: None }
    }

    pub fn names(&self) -> Vec<String> {
        self.columns.iter().map(|c| c.name.clone()).collect()
    }
}

/// The wall clock, ns since the UNIX epoch.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// Metadata key of a record channel: its columns, comma-separated, in CDR order.
const COLUMNS_KEY: &str = "cohort.columns";

/// One channel of the file being written: a record group, or a derived one.
struct Data {
    id: u16,
    columns: Vec<usize>,
}

struct Derived {
    id: u16,
    channel: Box<dyn DerivedChannel>,
    next_ns: u64,
}

/// The live view: its server and when the record channels are next due (tick time, ns).
struct Live {
    server: LiveServer,
    interval_ns: u64,
    next_ns: u64,
}

/// The next due time on a fixed grid of `every` ns from `next`, not drifting when rows come
/// at another spacing (30 Hz is 30 a second).
fn advance(next: u64, every: u64, now: u64) -> u64 {
    (next + every.max(1)).max(now.saturating_sub(every) + 1)
}

/// Encodes rows into an MCAP file, one message per channel per row.
pub struct McapRows<W: std::io::Write + std::io::Seek> {
    writer: mcap::Writer<W>,
    data: Vec<Data>,
    derived: Vec<Derived>,
    time: usize,
    start_ns: u64,
    buf: Vec<u8>,
    live: Option<Live>,
}

impl McapRows<BufWriter<std::fs::File>> {
    /// Creates `path` for a record laid out as `layout`.
    pub fn create(path: &Path, layout: RecordLayout) -> Result<Self, RecordError> {
        let file = std::fs::File::create(path).map_err(io(path))?;
        McapRows::new(BufWriter::new(file), layout).map_err(|e| match e {
            e @ RecordError::Live(_) => e,
            e => RecordError::McapFile { path: path.to_path_buf(), message: e.to_string() },
        })
    }
}

impl<W: std::io::Write + std::io::Seek> McapRows<W> {
    pub fn new(w: W, layout: RecordLayout) -> Result<Self, RecordError> {
        let channels = self::layout(&layout.columns)?;
        let time = layout.columns.iter().position(|c| c.name == "time").ok_or(SchemaError::NoTime)?;
        // Compressed chunks, compressed on this thread (no threads of the crate's own).
        let mut writer =
            mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)).compression_threads(0).profile("ros2").create(w)?;
        let mut meta = BTreeMap::from([("scenario".to_string(), layout.scenario_id.clone())]);
        meta.insert("start_time_ns".into(), layout.start_ns.to_string());
        meta.insert("columns".into(), layout.columns.len().to_string());
        writer.write_metadata(&mcap::records::Metadata { name: "cohort".into(), metadata: meta })?;
        let mut data = Vec::new();
        let mut advertised = Vec::new();
        let mut advertise = |topic: &str, schema_name: &str, schema: &str| {
            advertised.push(LiveChannel {
                topic: topic.into(),
                encoding: "cdr".into(),
                schema_name: schema_name.into(),
                schema_encoding: "ros2msg".into(),
                schema: schema.into(),
            })
        };
        for ChannelLayout { topic, schema_name, schema, columns } in channels {
            let sid = writer.add_schema(&schema_name, "ros2msg", schema.as_bytes())?;
            let names: Vec<&str> = columns.iter().map(|&c| layout.columns[c].name.as_str()).collect();
            let meta = BTreeMap::from([(COLUMNS_KEY.to_string(), names.join(","))]);
            let id = writer.add_channel(sid, &topic, "cdr", &meta)?;
            advertise(&topic, &schema_name, &schema);
            data.push(Data { id, columns });
        }
        let mut derived = Vec::new();
        for channel in layout.derived {
            let (name, schema, topic) = (channel.schema_name(), channel.schema(), channel.topic());
            let sid = writer.add_schema(&name, "ros2msg", schema.as_bytes())?;
            let id = writer.add_channel(sid, &topic, "cdr", &BTreeMap::new())?;
            advertise(&topic, &name, &schema);
            derived.push(Derived { id, channel, next_ns: 0 });
        }
        let live = match layout.live {
            Some(spec) => {
                let server = LiveServer::start(&spec.addr, &format!("Cohort {}", layout.scenario_id), advertised)?;
                let interval_ns = if spec.rate_hz > 0.0 { (1e9 / spec.rate_hz) as u64 } else { u64::MAX };
                Some(Live { server, interval_ns, next_ns: 0 })
            }
            None => None,
        };
        // The header, schemas and channels on disk now: a record killed before its first rows
        // still names its columns, and a disk that cannot take them fails the start.
        writer.flush()?;
        Ok(McapRows { writer, data, derived, time, start_ns: layout.start_ns, buf: Vec::new(), live })
    }

    /// The live view's `ws://` address, if it serves one.
    pub fn live_url(&self) -> Option<String> {
        self.live.as_ref().map(|l| l.server.url())
    }

    /// What the live view has sent and dropped so far.
    pub fn live_stats(&self) -> Option<LiveStats> {
        self.live.as_ref().map(|l| l.server.stats())
    }

    /// Writes row number `seq` (values in column order). The sequence wraps at 2³², as MCAP's
    /// does; readers order by position, never by it.
    pub fn write(&mut self, seq: u64, row: &[f64]) -> Result<(), RecordError> {
        let t = row.get(self.time).copied().unwrap_or(f64::NAN);
        let t_ns = if t.is_finite() { (t * 1e9).round().max(0.0) as u64 } else { 0 };
        let stamp = self.start_ns.saturating_add(t_ns);
        // The live view gets the same bytes, decimated to its rate.
        let live = self.live.as_mut().filter(|l| t_ns >= l.next_ns);
        let live = live.map(|l| {
            l.next_ns = advance(l.next_ns, l.interval_ns, t_ns);
            &l.server
        });
        for (k, d) in self.data.iter().enumerate() {
            let mut w = CdrWriter::new(&mut self.buf);
            for &c in &d.columns {
                w.f64(row.get(c).copied().unwrap_or(f64::NAN));
            }
            let header = mcap::records::MessageHeader { channel_id: d.id, sequence: seq as u32, log_time: stamp, publish_time: stamp };
            self.writer.write_to_known_channel(&header, &self.buf)?;
            if let Some(server) = live {
                server.publish(k, stamp, &self.buf);
            }
        }
        let first = self.data.len();
        for (k, d) in self.derived.iter_mut().enumerate() {
            if t_ns < d.next_ns {
                continue;
            }
            d.next_ns = advance(d.next_ns, d.channel.interval_ns(), t_ns);
            d.channel.encode(row, stamp, &mut self.buf);
            let header = mcap::records::MessageHeader { channel_id: d.id, sequence: seq as u32, log_time: stamp, publish_time: stamp };
            self.writer.write_to_known_channel(&header, &self.buf)?;
            if let Some(l) = &self.live {
                l.server.publish(first + k, stamp, &self.buf);
            }
        }
        Ok(())
    }

    /// Ends the current chunk and flushes it to the file: everything so far survives a kill.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.writer.flush()?;
        Ok(())
    }

    /// Writes the summary and the indexes.
    pub fn finish(mut self) -> Result<(), RecordError> {
        self.writer.finish()?;
        Ok(())
    }
}

/// Reads a record back from an MCAP file written by [`McapRows`]. A file a run did not
/// finish (it was killed, or the disk filled) is read up to its last complete chunk; then the
/// second value says so.
pub fn read_mcap(path: &Path) -> Result<(Record, Option<String>), RecordError> {
    read(path).map_err(|e| match e {
        e @ (RecordError::Io { .. } | RecordError::McapFile { .. }) => e,
        e => RecordError::McapFile { path: path.to_path_buf(), message: e.to_string() },
    })
}

/// A record channel's columns, from its metadata.
fn channel_columns(c: &mcap::Channel) -> Option<Vec<String>> {
    c.metadata.get(COLUMNS_KEY).map(|s| s.split(',').map(String::from).collect())
}

fn read(path: &Path) -> Result<(Record, Option<String>), RecordError> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    // Columns in order of their channel, then their place in it; `time` from the first.
    let mut names: Vec<String> = vec!["time".into()];
    let mut columns: Vec<Vec<f64>> = vec![Vec::new()];
    let mut channels: BTreeMap<u16, Vec<usize>> = BTreeMap::new();
    let mut first: Option<u16> = None;
    let mut values = Vec::new();
    let mut truncated = None;
    for m in mcap::MessageStream::new(&bytes)? {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                truncated = Some(format!("{}: not finished ({e}); read up to its last complete chunk", path.display()));
                break;
            }
        };
        if let std::collections::btree_map::Entry::Vacant(slot) = channels.entry(m.channel.id) {
            let Some(cols) = channel_columns(&m.channel) else { continue };
            let mut at = Vec::new();
            for name in cols {
                if name == "time" {
                    at.push(0);
                    continue;
                }
                names.push(name);
                columns.push(Vec::new());
                at.push(columns.len() - 1);
            }
            first.get_or_insert(m.channel.id);
            slot.insert(at);
        }
        let at = &channels[&m.channel.id];
        let bad = |message: String| RecordError::Message { topic: m.channel.topic.clone(), message };
        read_f64s(&m.data, &mut values).map_err(|e| bad(e.to_string()))?;
        if values.len() != at.len() {
            return Err(bad(format!("{} values, its schema has {}", values.len(), at.len())));
        }
        for (&c, &v) in at.iter().zip(&values) {
            if c != 0 || first == Some(m.channel.id) {
                columns[c].push(v);
            }
        }
    }
    // Only whole rows: every column as long as the shortest.
    let rows = columns.iter().map(Vec::len).min().unwrap_or(0);
    for c in &mut columns {
        c.truncate(rows);
    }
    Ok((Record { names, columns }, truncated))
}
