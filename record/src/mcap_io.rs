//! The run's record as MCAP: one channel per group of columns (`payload`, `agent0`, …),
//! JSON-encoded messages with JSON schemas, so Foxglove and PlotJuggler open it as it is;
//! zstd-compressed chunks. [`McapRows`] encodes rows one by one (the streaming writer's and
//! [`write_mcap`]'s one encoder); [`read_mcap`] reads a finished file, or what a run that was
//! killed had flushed.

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
    #[error("record has no time column")]
    NoTimeColumn,
    #[error("message is not a JSON object")]
    NotAnObject,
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

/// Column `a.b.c` belongs to group `a` with field `b.c`; `time` goes into every message.
fn groups(names: &[String]) -> BTreeMap<String, Vec<(String, usize)>> {
    let mut g: BTreeMap<String, Vec<(String, usize)>> = BTreeMap::new();
    for (i, name) in names.iter().enumerate() {
        if name == "time" {
            continue;
        }
        let (group, field) = name.split_once('.').unwrap_or(("plant", name.as_str()));
        g.entry(group.to_string()).or_default().push((field.to_string(), i));
    }
    g
}

/// Encodes rows into an MCAP file, one message per group of columns per row.
pub struct McapRows<W: std::io::Write + std::io::Seek> {
    writer: mcap::Writer<W>,
    channels: Vec<(u16, Vec<(String, usize)>)>,
    time: usize,
    text: Vec<u8>,
}

impl McapRows<BufWriter<std::fs::File>> {
    /// Creates `path` for a record with columns `names` (one of them `time`).
    pub fn create(path: &Path, scenario_id: &str, names: &[String]) -> Result<Self, RecordError> {
        let file = std::fs::File::create(path).map_err(io(path))?;
        McapRows::new(BufWriter::new(file), scenario_id, names)
            .map_err(|e| RecordError::McapFile { path: path.to_path_buf(), message: e.to_string() })
    }
}

impl<W: std::io::Write + std::io::Seek> McapRows<W> {
    pub fn new(w: W, scenario_id: &str, names: &[String]) -> Result<Self, RecordError> {
        let time = names.iter().position(|n| n == "time").ok_or(RecordError::NoTimeColumn)?;
        // Compressed chunks, compressed on this thread (no threads of the crate's own).
        let mut writer = mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)).compression_threads(0).create(w)?;
        let mut channels = Vec::new();
        for (group, fields) in groups(names) {
            let mut props = serde_json::Map::new();
            props.insert("time".into(), serde_json::json!({"type": "number", "description": "simulated time, s"}));
            for (f, _) in &fields {
                props.insert(f.clone(), serde_json::json!({"type": "number"}));
            }
            let schema = serde_json::json!({"type": "object", "title": format!("cohort.{group}"), "properties": props});
            let sid = writer.add_schema(&format!("cohort.{group}"), "jsonschema", schema.to_string().as_bytes())?;
            let mut meta = BTreeMap::new();
            meta.insert("scenario".to_string(), scenario_id.to_string());
            let cid = writer.add_channel(sid, &format!("/{group}"), "json", &meta)?;
            channels.push((cid, fields));
        }
        // The header, schemas and channels on disk now: a record killed before its first rows
        // still names its columns, and a disk that cannot take them fails the start.
        writer.flush()?;
        Ok(McapRows { writer, channels, time, text: Vec::new() })
    }

    /// Writes row number `seq` (values in column order).
    pub fn write(&mut self, seq: u32, row: &[f64]) -> Result<(), RecordError> {
        use std::io::Write as _;
        let t = row.get(self.time).copied().unwrap_or(f64::NAN);
        let stamp = if t.is_finite() { (t * 1e9).round().max(0.0) as u64 } else { 0 };
        for (cid, fields) in &self.channels {
            // JSON written in place: serde_json's numbers (a non-finite one is null), no
            // allocation per value.
            self.text.clear();
            self.text.extend_from_slice(b"{\"time\":");
            serde_json::to_writer(&mut self.text, &t)?;
            for (f, col) in fields {
                let _ = write!(self.text, ",\"{f}\":");
                serde_json::to_writer(&mut self.text, &row.get(*col).copied().unwrap_or(f64::NAN))?;
            }
            self.text.push(b'}');
            let header = mcap::records::MessageHeader { channel_id: *cid, sequence: seq, log_time: stamp, publish_time: stamp };
            self.writer.write_to_known_channel(&header, &self.text)?;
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

pub fn write_mcap(path: &Path, scenario_id: &str, record: &Record) -> Result<(), RecordError> {
    let named = |e: RecordError| RecordError::McapFile { path: path.to_path_buf(), message: e.to_string() };
    let mut w = McapRows::create(path, scenario_id, &record.names)?;
    let mut row = vec![0.0; record.names.len()];
    for r in 0..record.rows() {
        for (v, c) in row.iter_mut().zip(&record.columns) {
            *v = c[r];
        }
        w.write(r as u32, &row).map_err(named)?;
    }
    w.finish().map_err(named)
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

fn read(path: &Path) -> Result<(Record, Option<String>), RecordError> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    let mut columns: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut time: Vec<f64> = Vec::new();
    let mut seen_time = std::collections::BTreeSet::new();
    let mut truncated = None;
    for m in mcap::MessageStream::new(&bytes)? {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                truncated = Some(format!("{}: not finished ({e}); read up to its last complete chunk", path.display()));
                break;
            }
        };
        let group = m.channel.topic.trim_start_matches('/').to_string();
        let v: serde_json::Value = serde_json::from_slice(&m.data)?;
        let obj = v.as_object().ok_or(RecordError::NotAnObject)?;
        let t = obj.get("time").and_then(|t| t.as_f64()).unwrap_or(f64::NAN);
        if seen_time.insert(m.sequence) {
            time.push(t);
        }
        for (k, val) in obj {
            if k == "time" {
                continue;
            }
            let name = if group == "plant" { k.clone() } else { format!("{group}.{k}") };
            columns.entry(name).or_default().push(val.as_f64().unwrap_or(f64::NAN));
        }
    }
    // Only whole rows: every column as long as the time column.
    let rows = columns.values().map(Vec::len).chain([time.len()]).min().unwrap_or(0);
    time.truncate(rows);
    let mut r = Record { names: vec!["time".into()], columns: vec![time] };
    for (k, mut v) in columns {
        v.truncate(rows);
        r.names.push(k);
        r.columns.push(v);
    }
    Ok((r, truncated))
}
