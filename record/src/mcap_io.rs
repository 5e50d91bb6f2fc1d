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
    /// Where the rows went could not take them (a closed pipe, a full disk).
    #[error("{0}")]
    Output(std::io::Error),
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
    /// When the live view is next due a message of it (at the slower of its rates).
    live_next_ns: u64,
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
    let every = every.max(1);
    let next = next.saturating_add(every);
    // After a gap (rows recorded one in N), from now on, without a burst to catch up.
    if next <= now {
        now.saturating_add(every)
    } else {
        next
    }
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
        // Opened without truncating, then locked, then emptied: a record another run is still
        // writing is refused, not cut. The lock is held while this run writes: `cohort repair`
        // refuses a record that is still growing.
        // Never through a link (made in the run folder after it was checked): ELOOP instead.
        use std::os::unix::fs::OpenOptionsExt;
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .custom_flags(libc::O_NOFOLLOW)
            .open(path)
            .map_err(io(path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(RecordError::McapFile { path: path.to_path_buf(), message: "another process is writing it".into() })
            }
            // A file system without locks: the record is written all the same.
            Err(std::fs::TryLockError::Error(e)) => log::warn!("{}: not locked ({e})", path.display()),
        }
        if file.metadata().is_ok_and(|m| m.is_file()) {
            file.set_len(0).map_err(io(path))?;
        }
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
        // Chunks end only when the stream flushes (after the CSV): never behind the CSV, and
        // every row counted as written is in a chunk on disk.
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .chunk_size(None)
            .profile("ros2")
            .create(w)?;
        let mut meta = BTreeMap::from([("scenario".to_string(), layout.scenario_id.clone())]);
        meta.insert("start_time_ns".into(), layout.start_ns.to_string());
        // The columns in row order (the CSV's), so readers give rows in it.
        meta.insert("columns".into(), layout.names().join(","));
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
            derived.push(Derived { id, channel, next_ns: 0, live_next_ns: 0 });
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
                if t_ns >= d.live_next_ns {
                    d.live_next_ns = advance(d.live_next_ns, l.interval_ns.max(d.channel.interval_ns()), t_ns);
                    l.server.publish(first + k, stamp, &self.buf);
                }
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

/// What [`stream_rows`] hands its rows to.
pub trait RowVisitor {
    /// The columns, once, before the first row.
    fn names(&mut self, names: &[String]) -> std::io::Result<()>;
    fn row(&mut self, row: &[f64]) -> std::io::Result<()>;
}

/// Collects every row into a [`Record`].
struct Collect(Record);

impl RowVisitor for Collect {
    fn names(&mut self, names: &[String]) -> std::io::Result<()> {
        self.0 = Record { names: names.to_vec(), columns: vec![Vec::new(); names.len()] };
        Ok(())
    }

    fn row(&mut self, row: &[f64]) -> std::io::Result<()> {
        for (c, v) in self.0.columns.iter_mut().zip(row) {
            c.push(*v);
        }
        Ok(())
    }
}

fn read(path: &Path) -> Result<(Record, Option<String>), RecordError> {
    let mut c = Collect(Record::default());
    let cut = stream_rows(path, &mut c)?;
    Ok((c.0, cut))
}

/// Reads a record row by row without holding it (read from the file in pieces; one row at a
/// time is assembled), in the order the run wrote its columns (the `cohort` metadata record;
/// without one, `time` and then each channel's columns). Only whole rows are handed on. A file
/// a run did not finish is read up to its last complete chunk; then the value returned says
/// so. Damage (a bad chunk CRC, an impossible length) is an error. A visitor's error stops it
/// ([`RecordError::Output`]).
pub fn stream_rows(path: &Path, visitor: &mut dyn RowVisitor) -> Result<Option<String>, RecordError> {
    let mut rows = Rows {
        visitor,
        names: vec!["time".into()],
        place: None,
        channels: Vec::new(),
        row: vec![f64::NAN],
        filled: Vec::new(),
        named: false,
        values: Vec::new(),
    };
    let cut = crate::scan::scan(path, &mut |item| rows.item(item))?;
    rows.finish_row()?;
    Ok(cut)
}

/// Assembles rows from messages: each row is one message per record channel, in file order.
struct Rows<'v> {
    visitor: &'v mut dyn RowVisitor,
    names: Vec<String>,
    /// Column name → place in the row, from the run's column list.
    place: Option<std::collections::HashMap<String, usize>>,
    /// Per record channel: its id and where each of its values goes in the row (`time`: 0).
    channels: Vec<(u16, Vec<usize>)>,
    row: Vec<f64>,
    filled: Vec<bool>,
    named: bool,
    values: Vec<f64>,
}

impl Rows<'_> {
    fn item(&mut self, item: crate::scan::Item<'_>) -> Result<(), RecordError> {
        use crate::scan::Item;
        match item {
            Item::Metadata(m) if m.name == "cohort" && self.channels.is_empty() => {
                let Some(names) = m.metadata.get("columns") else { return Ok(()) };
                let names: Vec<String> = names.split(',').map(String::from).collect();
                let place: std::collections::HashMap<String, usize> = names.iter().cloned().enumerate().map(|(i, n)| (n, i)).collect();
                if names.first().is_some_and(|n| n == "time") && place.len() == names.len() {
                    self.row = vec![f64::NAN; names.len()];
                    self.names = names;
                    self.place = Some(place);
                }
            }
            Item::Channel(c) => {
                let Some(cols) = c.metadata.get(COLUMNS_KEY) else { return Ok(()) };
                if self.channels.iter().any(|(id, _)| *id == c.id) {
                    return Ok(());
                }
                let bad = |message: String| RecordError::Message { topic: c.topic.clone(), message };
                if self.named {
                    return Err(bad("a record channel that first appears after the first row".into()));
                }
                let mut at = Vec::new();
                for name in cols.split(',') {
                    if name == "time" {
                        at.push(0);
                    } else if let Some(place) = &self.place {
                        at.push(*place.get(name).ok_or_else(|| bad(format!("column {name} is not in the record's column list")))?);
                    } else {
                        self.names.push(name.to_string());
                        self.row.push(f64::NAN);
                        at.push(self.names.len() - 1);
                    }
                }
                self.channels.push((c.id, at));
                self.filled.push(false);
            }
            Item::Message { header, data } => {
                let Some(k) = self.channels.iter().position(|(id, _)| *id == header.channel_id) else { return Ok(()) };
                if k == 0 && self.filled[0] {
                    self.finish_row()?;
                }
                let topic = || format!("channel {}", header.channel_id);
                read_f64s(data, &mut self.values).map_err(|e| RecordError::Message { topic: topic(), message: e.to_string() })?;
                let at = &self.channels[k].1;
                if self.values.len() != at.len() {
                    return Err(RecordError::Message {
                        topic: topic(),
                        message: format!("{} values, its schema has {}", self.values.len(), at.len()),
                    });
                }
                for (&c, &v) in at.iter().zip(&self.values) {
                    if c != 0 || k == 0 {
                        self.row[c] = v;
                    }
                }
                self.filled[k] = true;
            }
            _ => {}
        }
        Ok(())
    }

    /// Hands on the row being assembled if every channel gave its part (the names first, once).
    fn finish_row(&mut self) -> Result<(), RecordError> {
        if !self.named {
            self.visitor.names(&self.names).map_err(RecordError::Output)?;
            self.named = true;
        }
        if !self.filled.is_empty() && self.filled.iter().all(|f| *f) {
            self.visitor.row(&self.row).map_err(RecordError::Output)?;
        }
        self.filled.iter_mut().for_each(|f| *f = false);
        Ok(())
    }
}
