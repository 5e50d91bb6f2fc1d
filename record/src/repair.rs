//! Finishing a record a run could not finish (it was killed, the machine lost power, the disk
//! filled): every message up to the last complete chunk is copied, with its channel, schema,
//! times and sequence, into a file with a summary and indexes, which then replaces the
//! unfinished one. What was past the last complete chunk is gone either way.

use crate::mcap_io::RecordError;
use mcap::read::{LinearReader, Options};
use mcap::records::Record;
use std::path::Path;

/// What [`repair_mcap`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Repair {
    /// The file had its summary: nothing to do.
    AlreadyFinished,
    /// Rewritten with a summary: this many messages kept; why the original ended where it did.
    Finished { messages: u64, channels: usize, cut: Option<String> },
}

/// Finishes `path` in place (through a temporary file beside it, renamed over it).
pub fn repair_mcap(path: &Path) -> Result<Repair, RecordError> {
    let named = |e: RecordError| match e {
        e @ (RecordError::Io { .. } | RecordError::McapFile { .. }) => e,
        e => RecordError::McapFile { path: path.to_path_buf(), message: e.to_string() },
    };
    let io = |source| RecordError::Io { path: path.to_path_buf(), source };
    let bytes = std::fs::read(path).map_err(io)?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecordError::McapFile {
            path: path.to_path_buf(),
            message: "not an MCAP file (no MCAP magic at its start); left as it was".into(),
        });
    }
    if matches!(mcap::Summary::read(&bytes), Ok(Some(_))) {
        return Ok(Repair::AlreadyFinished);
    }
    let tmp = path.with_extension("mcap.repairing");
    let result = rewrite(&bytes, &tmp).map_err(named);
    match result {
        Ok(r) => {
            std::fs::rename(&tmp, path).map_err(io)?;
            Ok(r)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

fn rewrite(bytes: &[u8], tmp: &Path) -> Result<Repair, RecordError> {
    // The header's profile and the run's metadata: outside the chunks, read record by record.
    let mut profile = String::new();
    let mut metadata = Vec::new();
    for r in LinearReader::new_with_options(bytes, Options::IgnoreEndMagic.into())? {
        match r {
            Ok(Record::Header(h)) => profile = h.profile,
            Ok(Record::Metadata(m)) => metadata.push(m),
            Ok(_) => {}
            Err(_) => break,
        }
    }
    let file = std::fs::File::create(tmp).map_err(|source| RecordError::Io { path: tmp.to_path_buf(), source })?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile(profile)
        .create(std::io::BufWriter::new(file))?;
    for m in &metadata {
        w.write_metadata(m)?;
    }
    let (mut messages, mut channels, mut cut) = (0u64, std::collections::BTreeSet::new(), None);
    for m in mcap::MessageStream::new(bytes)? {
        match m {
            Ok(m) => {
                channels.insert(m.channel.id);
                w.write(&m)?;
                messages += 1;
            }
            Err(e) => {
                cut = Some(e.to_string());
                break;
            }
        }
    }
    w.finish()?;
    Ok(Repair::Finished { messages, channels: channels.len(), cut })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{read_mcap, Column, McapRows, RecordLayout};

    #[test]
    fn an_unfinished_record_is_finished_with_everything_it_had() {
        let dir = std::env::temp_dir().join(format!("cohort-repair-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("record.mcap");
        let columns = ["time", "payload.x", "agent0.command[0]"].iter().map(|s| Column::new(*s, "")).collect();
        let mut w = McapRows::create(&path, RecordLayout::new("T", columns)).unwrap();
        for k in 0..1000u32 {
            w.write(u64::from(k), &[f64::from(k) * 1e-3, 1.0, f64::from(k)]).unwrap();
        }
        w.flush().unwrap();
        for k in 1000..1200u32 {
            w.write(u64::from(k), &[f64::from(k) * 1e-3, 1.0, f64::from(k)]).unwrap();
        }
        std::mem::forget(w); // killed: no summary, the last chunk never written
        let (before, unfinished) = read_mcap(&path).unwrap();
        assert!(unfinished.is_some() && !matches!(mcap::Summary::read(&std::fs::read(&path).unwrap()), Ok(Some(_))));
        let r = repair_mcap(&path).unwrap();
        assert!(matches!(r, Repair::Finished { messages: 2000, channels: 2, .. }), "{r:?}");
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary now");
        assert_eq!(summary.stats.unwrap().message_count, 2000);
        let (after, unfinished) = read_mcap(&path).unwrap();
        assert_eq!((after, unfinished), (before, None), "the same rows, now finished");
        assert_eq!(repair_mcap(&path).unwrap(), Repair::AlreadyFinished);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_file_that_is_not_mcap_is_named() {
        let dir = std::env::temp_dir().join(format!("cohort-repair-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("record.mcap");
        std::fs::write(&path, b"not an mcap file at all").unwrap();
        let e = repair_mcap(&path).unwrap_err().to_string();
        assert!(e.contains("record.mcap") && e.contains("not an MCAP file"), "{e}");
        assert_eq!(std::fs::read(&path).unwrap(), b"not an mcap file at all", "left as it was");
        assert!(!dir.join("record.mcap.repairing").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
