//! Reads an MCAP file front to back in bounded memory: from the file in pieces (never all of
//! it), every chunk's CRC checked before any of its messages is used, no record or chunk
//! longer than [`RECORD_LIMIT`] (a corrupt length field is an error, not an allocation). The
//! end of a file a run did not finish is told apart from damage: the first is a cut, the
//! second an error.

use crate::mcap_io::RecordError;
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::io::{Read, Seek};
use std::path::Path;

/// The longest record or chunk (compressed or not) read: ours are about 1 MiB.
pub const RECORD_LIMIT: usize = 64 << 20;

/// One thing met in the file, in file order.
pub enum Item<'a> {
    Header { profile: &'a str },
    Metadata(&'a mcap::records::Metadata),
    Schema { id: u16, name: &'a str, encoding: &'a str, data: &'a [u8] },
    Channel(&'a mcap::records::Channel),
    Message { header: &'a mcap::records::MessageHeader, data: &'a [u8] },
}

/// Hands every item of `path` to `on`, in order. `Ok(Some(why))`: the file ends early (a run
/// that did not finish); what came before it was handed on whole.
pub fn scan(path: &Path, on: &mut dyn FnMut(Item<'_>) -> Result<(), RecordError>) -> Result<Option<String>, RecordError> {
    let io = |source| RecordError::Io { path: path.to_path_buf(), source };
    let damaged = |e: mcap::McapError| RecordError::McapFile { path: path.to_path_buf(), message: format!("damaged: {e}") };
    let mut file = crate::open::open_record_file(path).map_err(io)?;
    let mut magic = [0u8; 8];
    let got = file.read(&mut magic).map_err(io)?;
    if magic[..got] != mcap::MAGIC[..got] || got < mcap::MAGIC.len() {
        return Err(RecordError::McapFile { path: path.to_path_buf(), message: "not an MCAP file (no MCAP magic at its start)".into() });
    }
    // Back to the start: the data section's CRC covers the magic too.
    file.seek(std::io::SeekFrom::Start(0)).map_err(io)?;
    let options = LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_record_length_limit(RECORD_LIMIT);
    let mut reader = LinearReader::new_with_options(options);
    // Whether the whole file has been handed to the reader: only an error after that is a cut
    // end; one with bytes still to come is damage (a chunk's length field, say).
    let mut at_end = false;
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            // Cut short: the last chunk or record never reached the disk.
            Err(mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc) if at_end || tail_is_cut(path).map_err(io)? => {
                return Ok(Some(format!(
                    "{}: not finished (it ends before its data section does); read up to its last complete chunk",
                    path.display()
                )))
            }
            Err(e) => return Err(damaged(e)),
        };
        match event {
            LinearReadEvent::ReadRequest(n) => {
                let buf = reader.insert(n.min(RECORD_LIMIT));
                let k = file.read(buf).map_err(io)?;
                at_end |= k == 0;
                reader.notify_read(k);
            }
            LinearReadEvent::Record { data, opcode } => match mcap::parse_record(opcode, data).map_err(damaged)? {
                Record::Header(h) => on(Item::Header { profile: &h.profile })?,
                Record::Metadata(m) => on(Item::Metadata(&m))?,
                Record::Schema { header, data } => {
                    on(Item::Schema { id: header.id, name: &header.name, encoding: &header.encoding, data: &data })?
                }
                Record::Channel(c) => on(Item::Channel(&c))?,
                Record::Message { header, data } => on(Item::Message { header: &header, data: &data })?,
                // The data section is whole (a summary may follow).
                Record::DataEnd(_) | Record::Footer(_) => return Ok(None),
                _ => {}
            },
        }
    }
    Ok(Some(format!("{}: not finished (no summary); read up to its last complete chunk", path.display())))
}

/// Whether the file's top-level records are whole up to one that runs past its end (the
/// chunk a killed writer was writing) or up to its very end: a cut, not damage. Every whole
/// chunk on the way must have a length that agrees with its own fields, and every record a
/// known opcode; anything else is damage.
fn tail_is_cut(path: &Path) -> std::io::Result<bool> {
    let mut f = crate::open::open_record_file(path)?;
    let len = f.metadata()?.len();
    let mut pos = mcap::MAGIC.len() as u64;
    let mut head = [0u8; 9];
    loop {
        if pos == len {
            return Ok(true);
        }
        f.seek(std::io::SeekFrom::Start(pos))?;
        if pos + 9 > len || f.read_exact(&mut head).is_err() {
            return Ok(true);
        }
        let (op, body) = (head[0], u64::from_le_bytes(head[1..9].try_into().expect("8 bytes")));
        if !(0x01..=0x10).contains(&op) {
            return Ok(false);
        }
        let end = (pos + 9).saturating_add(body);
        if end > len {
            return Ok(true);
        }
        if op == 0x06 {
            // The chunk a killed writer had begun: its length not filled in yet.
            if body == 0 || body == u64::MAX {
                return Ok(true);
            }
            // start, end, uncompressed size (u64 each), CRC (u32), compression (u32 length and
            // the name), compressed size (u64), then the compressed records.
            let mut fixed = [0u8; 32];
            let mut size = [0u8; 8];
            let whole = f.read_exact(&mut fixed).is_ok() && {
                let name_len = u64::from(u32::from_le_bytes(fixed[28..32].try_into().expect("4 bytes")));
                f.seek(std::io::SeekFrom::Current(name_len as i64)).is_ok()
                    && f.read_exact(&mut size).is_ok()
                    && 32 + name_len + 8 + u64::from_le_bytes(size) == body
            };
            if !whole {
                return Ok(false);
            }
        }
        pos = end;
    }
}
