//! The run's record as MCAP: one channel per group of columns (`payload`, `agent0`, …),
//! JSON-encoded messages with JSON schemas, so Foxglove and PlotJuggler open it as it is.
//! Written once after the loop, from the in-memory record, never from the control loop.

use crate::Record;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// A record that could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{0}")]
    Mcap(#[from] mcap::McapError),
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    #[error("record has no time column")]
    NoTimeColumn,
    #[error("message is not a JSON object")]
    NotAnObject,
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
fn groups(record: &Record) -> BTreeMap<String, Vec<(String, usize)>> {
    let mut g: BTreeMap<String, Vec<(String, usize)>> = BTreeMap::new();
    for (i, name) in record.names.iter().enumerate() {
        if name == "time" {
            continue;
        }
        let (group, field) = name.split_once('.').unwrap_or(("plant", name.as_str()));
        g.entry(group.to_string()).or_default().push((field.to_string(), i));
    }
    g
}

pub fn write_mcap(path: &Path, scenario_id: &str, record: &Record) -> Result<(), RecordError> {
    let file = std::fs::File::create(path).map_err(io(path))?;
    let mut w = mcap::Writer::new(BufWriter::new(file))?;
    let time = record.column("time").ok_or(RecordError::NoTimeColumn)?;
    let mut channels = Vec::new();
    for (group, fields) in groups(record) {
        let mut props = serde_json::Map::new();
        props.insert("time".into(), serde_json::json!({"type": "number", "description": "simulated time, s"}));
        for (f, _) in &fields {
            props.insert(f.clone(), serde_json::json!({"type": "number"}));
        }
        let schema = serde_json::json!({"type": "object", "title": format!("cohort.{group}"), "properties": props});
        let sid = w.add_schema(&format!("cohort.{group}"), "jsonschema", schema.to_string().as_bytes())?;
        let mut meta = BTreeMap::new();
        meta.insert("scenario".to_string(), scenario_id.to_string());
        let cid = w.add_channel(sid, &format!("/{group}"), "json", &meta)?;
        channels.push((cid, fields));
    }
    for (row, &t) in time.iter().enumerate() {
        let stamp = (t * 1e9).round().max(0.0) as u64;
        for (cid, fields) in &channels {
            let mut obj = serde_json::Map::new();
            obj.insert("time".into(), serde_json::json!(t));
            for (f, col) in fields {
                let v = record.columns[*col][row];
                obj.insert(f.clone(), if v.is_finite() { serde_json::json!(v) } else { serde_json::Value::Null });
            }
            let data = serde_json::Value::Object(obj).to_string();
            let header = mcap::records::MessageHeader { channel_id: *cid, sequence: row as u32, log_time: stamp, publish_time: stamp };
            w.write_to_known_channel(&header, data.as_bytes())?;
        }
    }
    w.finish()?;
    Ok(())
}

/// Reads a record back from an MCAP file written by [`write_mcap`].
pub fn read_mcap(path: &Path) -> Result<Record, RecordError> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    let mut columns: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut time: Vec<f64> = Vec::new();
    let mut seen_time = std::collections::BTreeSet::new();
    for m in mcap::MessageStream::new(&bytes)? {
        let m = m?;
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
    let mut r = Record { names: vec!["time".into()], columns: vec![time] };
    for (k, v) in columns {
        r.names.push(k);
        r.columns.push(v);
    }
    Ok(r)
}
