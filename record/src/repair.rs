//! Finishing a record a run could not finish (it was killed, the machine lost power, the disk
//! filled): every message up to the last complete chunk is copied, with its channel, schema,
//! times and sequence, into a file with a summary and indexes, which then replaces the
//! unfinished one. What was past the last complete chunk is gone either way.

use crate::mcap_io::RecordError;
use crate::scan::Item;
use std::collections::BTreeMap;
use std::path::Path;

/// What [`repair_mcap`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Repair {
    /// The file had its summary: nothing to do.
    AlreadyFinished,
    /// Rewritten with a summary: this many messages kept; why the original ended where it did.
    Finished { messages: u64, channels: usize, cut: Option<String> },
}

/// Finishes `path` in place (through a temporary file beside it, synced, then renamed over
/// it). A damaged file (a bad chunk CRC, an impossible length) and one a run is still writing
/// are refused and left as they were.
pub fn repair_mcap(path: &Path) -> Result<Repair, RecordError> {
    let io = |source| RecordError::Io { path: path.to_path_buf(), source };
    let refuse = |message: String| RecordError::McapFile { path: path.to_path_buf(), message };
    let original = crate::open::open_record_file(path).map_err(io)?;
    // The run's writer holds this lock until it has finished the file.
    match original.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            return Err(refuse("a run is still writing it; repair it once that run has ended".into()))
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
    }
    if finished(path) {
        return Ok(Repair::AlreadyFinished);
    }
    let tmp = path.with_extension("mcap.repairing");
    let result = rewrite(path, &tmp);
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

/// Whether the file ends with a summary and its footer (read from its end only).
fn finished(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    // A footer record (opcode 0x02, 8-byte length, 20 bytes of fields) and the magic.
    let mut tail = [0u8; 37];
    crate::open::open_record_file(path)
        .and_then(|mut f| {
            if f.metadata()?.len() < 8 + 37 {
                return Err(std::io::ErrorKind::UnexpectedEof.into());
            }
            f.seek(SeekFrom::End(-37))?;
            f.read_exact(&mut tail)
        })
        .is_ok_and(|()| tail[0] == 0x02 && tail[29..] == *mcap::MAGIC)
}

fn rewrite(path: &Path, tmp: &Path) -> Result<Repair, RecordError> {
    let tmp_io = |source| RecordError::Io { path: tmp.to_path_buf(), source };
    let file = std::fs::File::create(tmp).map_err(tmp_io)?;
    let mut w: Option<mcap::Writer<std::io::BufWriter<std::fs::File>>> = None;
    let writer = |profile: &str| {
        mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .profile(profile)
            .create(std::io::BufWriter::new(file.try_clone()?))
    };
    // Schemas as met (id → name, encoding, text), and old channel id → new.
    let mut schemas: BTreeMap<u16, (String, String, Vec<u8>)> = BTreeMap::new();
    let mut ids: BTreeMap<u16, u16> = BTreeMap::new();
    let mut messages = 0u64;
    let cut = crate::scan::scan(path, &mut |item| {
        if let Item::Header { profile } = item {
            w = Some(writer(profile)?);
            return Ok(());
        }
        let w = match &mut w {
            Some(w) => w,
            None => {
                w = Some(writer("")?);
                w.as_mut().expect("just set")
            }
        };
        match item {
            Item::Schema { id, name, encoding, data } => {
                schemas.insert(id, (name.to_string(), encoding.to_string(), data.to_vec()));
            }
            // Every channel in file order, with its schema, messages kept or not: a record
            // killed before its first rows still names its columns.
            Item::Channel(c) => {
                if let std::collections::btree_map::Entry::Vacant(slot) = ids.entry(c.id) {
                    let sid = match schemas.get(&c.schema_id) {
                        Some((name, encoding, data)) => w.add_schema(name, encoding, data)?,
                        None => 0,
                    };
                    slot.insert(w.add_channel(sid, &c.topic, &c.message_encoding, &c.metadata)?);
                }
            }
            Item::Metadata(m) => w.write_metadata(m)?,
            Item::Message { header, data } => {
                let id = *ids.get(&header.channel_id).ok_or_else(|| RecordError::Message {
                    topic: format!("channel {}", header.channel_id),
                    message: "a message before its channel".into(),
                })?;
                let h = mcap::records::MessageHeader { channel_id: id, ..*header };
                w.write_to_known_channel(&h, data)?;
                messages += 1;
            }
            Item::Header { .. } => {}
        }
        Ok(())
    })?;
    // Not even a header: nothing to keep, and the original is left as it was.
    let Some(mut w) = w else {
        return Err(RecordError::McapFile {
            path: path.to_path_buf(),
            message: "holds no MCAP header: nothing to repair, left as it was".into(),
        });
    };
    w.finish()?;
    file.sync_all().map_err(tmp_io)?;
    Ok(Repair::Finished { messages, channels: ids.len(), cut })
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
        // Killed: no summary, the last chunk never written (and the writer's lock gone with
        // its process: a copy of the file stands for that).
        std::mem::forget(w);
        let killed = dir.join("killed.mcap");
        std::fs::copy(&path, &killed).unwrap();
        assert!(repair_mcap(&path).unwrap_err().to_string().contains("still writing"), "a record being written is refused");
        let path = killed;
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
