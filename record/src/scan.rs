//! Reads an MCAP file front to back in bounded memory: from the file in pieces (never all of
//! it), every chunk's CRC checked before any of its messages is used, no record or chunk
//! longer than [`RECORD_LIMIT`] (a corrupt length field is an error, not an allocation). The
//! end of a file a run did not finish is told apart from damage: the first is a cut, the
//! second an error.

use crate::mcap_io::RecordError;
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::BTreeMap;
use std::io::Read;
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
    let mut file = std::fs::File::open(path).map_err(io)?;
    let mut magic = [0u8; 8];
    let got = file.read(&mut magic).map_err(io)?;
    if magic[..got] != mcap::MAGIC[..got] || got < mcap::MAGIC.len() {
        return Err(RecordError::McapFile { path: path.to_path_buf(), message: "not an MCAP file (no MCAP magic at its start)".into() });
    }
    let options =
        LinearReaderOptions::default().with_skip_start_magic(true).with_prevalidate_chunk_crcs(true).with_record_length_limit(RECORD_LIMIT);
    let mut reader = LinearReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        let event = match event {
            Ok(e) => e,
            // Cut short: the last chunk or record never reached the disk.
            Err(mcap::McapError::UnexpectedEof | mcap::McapError::UnexpectedEoc) => {
                return Ok(Some(format!(
                    "{}: not finished (it ends in the middle of a record); read up to its last complete chunk",
                    path.display()
                )))
            }
            Err(e) => return Err(damaged(e)),
        };
        match event {
            LinearReadEvent::ReadRequest(n) => {
                let buf = reader.insert(n.min(RECORD_LIMIT));
                let k = file.read(buf).map_err(io)?;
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

/// Channels and their schemas as met, for readers that need both with each message.
#[derive(Default)]
pub struct Channels {
    pub schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    pub channels: BTreeMap<u16, mcap::records::Channel>,
}

impl Channels {
    /// Keeps a schema or channel item; `false` for any other.
    pub fn keep(&mut self, item: &Item<'_>) -> bool {
        match item {
            Item::Schema { id, name, encoding, data } => {
                self.schemas.insert(*id, (name.to_string(), encoding.to_string(), data.to_vec()));
                true
            }
            Item::Channel(c) => {
                self.channels.insert(c.id, (*c).clone());
                true
            }
            _ => false,
        }
    }
}
