//! The flight recorder: rows go from the control loop into a [`row_ring`] and a writer thread
//! streams them to `record.mcap` (zstd chunks, one at least every `flush_every`) and
//! `record.csv`, so memory does not grow with the run and a run that is killed keeps all but
//! its last chunk. A disk that fails is reported once, with the path; the loop never waits.

use crate::mcap_io::{McapRows, RecordError, RecordLayout};
use crate::ring::{row_ring, RowConsumer, RowProducer};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How the writer runs.
#[derive(Debug, Clone, Copy)]
pub struct StreamOptions {
    /// Rows the ring holds: how far the disk may fall behind the loop.
    pub ring_rows: usize,
    /// At most this long between two flushed chunks (what a kill can lose).
    pub flush_every: Duration,
    /// How long the writer sleeps when the ring is empty.
    pub idle: Duration,
    /// A full ring makes [`RecordStream::push`] wait for room instead of dropping the row
    /// (lock-step runs, which have no deadline and must lose nothing).
    pub lossless: bool,
    /// A chunk also ends once its rows hold this many bytes of values (before compression): the
    /// writer's memory is bounded by the row's size, not the run's speed.
    pub chunk_bytes: usize,
}

impl Default for StreamOptions {
    fn default() -> Self {
        StreamOptions {
            ring_rows: 8192,
            flush_every: Duration::from_millis(500),
            idle: Duration::from_millis(2),
            lossless: false,
            chunk_bytes: 1 << 20,
        }
    }
}

/// What the writer did, when it ends.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StreamReport {
    /// Rows written to both files.
    pub rows: u64,
    /// Rows the loop could not queue (the ring was full: the disk fell behind).
    pub dropped: u64,
    /// Rows taken from the ring but not written (after a write error).
    pub lost: u64,
    /// The first write error, naming the file.
    pub error: Option<String>,
    /// Chunks flushed.
    pub flushes: u64,
    /// Lossless streams: pushes that had to wait for the writer (the disk set the pace).
    pub waits: u64,
    /// The live view's clients at the end, messages sent and dropped (if it served one).
    pub live: Option<crate::LiveStats>,
}

impl StreamReport {
    /// The line a run prints when its record is not whole (`None`: it is).
    pub fn incomplete(&self) -> Option<String> {
        (self.dropped + self.lost > 0 || self.error.is_some()).then(|| {
            format!(
                "record incomplete: {} rows written, {} dropped (the disk fell behind), {} lost{}",
                self.rows,
                self.dropped,
                self.lost,
                self.error.as_deref().map_or(String::new(), |e| format!(" after an error: {e}"))
            )
        })
    }
}

/// A record being streamed to `dir`.
pub struct RecordStream {
    producer: RowProducer,
    writer: Option<std::thread::JoinHandle<StreamReport>>,
    lossless: bool,
    /// Pushes that had to wait for room (lossless), counted instead of dropped.
    waits: u64,
    live_url: Option<String>,
    failed: Arc<AtomicBool>,
}

impl RecordStream {
    /// Creates `dir/record.mcap` and `dir/record.csv` laid out as `layout` (errors here name
    /// the file) and starts the writer thread.
    pub fn start(dir: &Path, layout: RecordLayout, opts: StreamOptions) -> Result<RecordStream, RecordError> {
        let mcap_path = dir.join("record.mcap");
        let csv_path = dir.join("record.csv");
        let names = layout.names();
        let mcap = McapRows::create(&mcap_path, layout)?;
        let live_url = mcap.live_url();
        let file = {
            use std::os::unix::fs::OpenOptionsExt;
            std::fs::OpenOptions::new().write(true).create(true).truncate(true).custom_flags(libc::O_NOFOLLOW).open(&csv_path)
        }
        .map_err(|source| RecordError::Io { path: csv_path.clone(), source })?;
        let mut csv = std::io::BufWriter::new(file);
        writeln!(csv, "{}", names.join(",")).map_err(|source| RecordError::Io { path: csv_path.clone(), source })?;
        let (producer, consumer) = row_ring(names.len(), opts.ring_rows);
        let failed = Arc::new(AtomicBool::new(false));
        let writer = std::thread::Builder::new()
            .name("record-writer".into())
            .spawn({
                let failed = failed.clone();
                move || Writer { consumer, failed, mcap: Some(mcap), csv: Some(csv), mcap_path, csv_path, opts }.run()
            })
            .map_err(|source| RecordError::Io { path: dir.to_path_buf(), source })?;
        Ok(RecordStream { producer, writer: Some(writer), lossless: opts.lossless, waits: 0, live_url, failed })
    }

    /// Whether the writer has met a write error (one atomic load: the loop may ask each tick).
    pub fn failed(&self) -> bool {
        self.failed.load(Ordering::Relaxed)
    }

    /// The live view's `ws://` address, if the record is served live.
    pub fn live_url(&self) -> Option<&str> {
        self.live_url.as_deref()
    }

    /// Queues one row without allocating. `false`: dropped (the ring was full). Never blocks,
    /// unless the stream is lossless: then it waits for the writer to make room.
    pub fn push(&mut self, row: &[f64]) -> bool {
        if !self.lossless {
            return self.producer.push(row);
        }
        let mut waited = false;
        while !self.producer.push_or_keep(row) {
            if self.writer.as_ref().is_none_or(|w| w.is_finished()) {
                // The writer is gone: nothing will make room. Counted as dropped.
                self.producer.count_dropped();
                return false;
            }
            waited = true;
            std::thread::sleep(Duration::from_micros(200));
        }
        self.waits += u64::from(waited);
        true
    }

    /// No more rows: waits for the writer to write what is queued and finish both files.
    pub fn finish(mut self) -> StreamReport {
        self.producer.close();
        let dropped = self.producer.dropped();
        let mut report = self
            .writer
            .take()
            .and_then(|w| w.join().ok())
            .unwrap_or_else(|| StreamReport { error: Some("the record writer panicked".into()), ..StreamReport::default() });
        report.dropped = dropped;
        report.waits = self.waits;
        report
    }
}

struct Writer {
    consumer: RowConsumer,
    /// Set at the first write error, for a loop that stops the run on it.
    failed: Arc<AtomicBool>,
    mcap: Option<McapRows<std::io::BufWriter<std::fs::File>>>,
    csv: Option<std::io::BufWriter<std::fs::File>>,
    mcap_path: PathBuf,
    csv_path: PathBuf,
    opts: StreamOptions,
}

impl Writer {
    fn run(mut self) -> StreamReport {
        let mut report = StreamReport::default();
        let mut row = vec![0.0; self.consumer.width()];
        let mut line = String::new();
        let mut last_flush = Instant::now();
        // Rows written since the last flush that reached the disk: counted as written only
        // once a flush succeeds (a failed one loses them, and says so).
        let mut pending = 0u64;
        let mut seq = 0u64;
        // Rows per chunk from the row's size (its values and a message header per channel).
        let chunk_rows = (self.opts.chunk_bytes / (8 * self.consumer.width() + 256)).max(16) as u64;
        let every = self.opts.flush_every;
        let due = move |last: Instant, pending: u64| last.elapsed() >= every || pending >= chunk_rows;
        loop {
            let mut got = false;
            while self.consumer.pop(&mut row) {
                got = true;
                seq += 1;
                if report.error.is_some() {
                    report.lost += 1;
                    continue;
                }
                match self.write(seq - 1, &row, &mut line) {
                    Ok(()) => pending += 1,
                    Err(e) => {
                        report.error = Some(e);
                        self.failed.store(true, Ordering::Relaxed);
                        report.lost += pending + 1;
                        pending = 0;
                    }
                }
                if due(last_flush, pending) {
                    break;
                }
            }
            // One chunk per `flush_every` or per `chunk_bytes`, busy or idle: never a chunk per
            // pass.
            if due(last_flush, pending) {
                if pending > 0 && report.error.is_none() {
                    match self.flush() {
                        Ok(()) => {
                            report.rows += pending;
                            report.flushes += 1;
                        }
                        Err(e) => {
                            report.error = Some(e);
                            self.failed.store(true, Ordering::Relaxed);
                            report.lost += pending;
                        }
                    }
                    pending = 0;
                }
                last_flush = Instant::now();
            }
            if self.consumer.finished() {
                break;
            }
            if !got {
                std::thread::sleep(self.opts.idle);
            }
        }
        // Finish both files whatever happened: what was written stays readable.
        let closed = self.close(&mut report);
        match (report.error.is_none(), closed) {
            (true, Ok(())) => report.rows += pending,
            (true, Err(e)) => {
                report.error = Some(e);
                self.failed.store(true, Ordering::Relaxed);
                report.lost += pending;
            }
            (false, _) => {}
        }
        report
    }

    fn write(&mut self, seq: u64, row: &[f64], line: &mut String) -> Result<(), String> {
        use std::fmt::Write as _;
        if let Some(m) = &mut self.mcap {
            m.write(seq, row).map_err(|e| format!("{}: {e}", self.mcap_path.display()))?;
        }
        line.clear();
        for (k, v) in row.iter().enumerate() {
            if k > 0 {
                line.push(',');
            }
            let _ = write!(line, "{v:?}");
        }
        line.push('\n');
        if let Some(c) = &mut self.csv {
            c.write_all(line.as_bytes()).map_err(|e| format!("{}: {e}", self.csv_path.display()))?;
        }
        Ok(())
    }

    /// The CSV first, then the MCAP chunk: a kill in between leaves the CSV ahead, never behind.
    fn flush(&mut self) -> Result<(), String> {
        if let Some(c) = &mut self.csv {
            c.flush().map_err(|e| format!("{}: {e}", self.csv_path.display()))?;
        }
        if let Some(m) = &mut self.mcap {
            m.flush().map_err(|e| format!("{}: {e}", self.mcap_path.display()))?;
        }
        Ok(())
    }

    fn close(&mut self, report: &mut StreamReport) -> Result<(), String> {
        if let Some(m) = self.mcap.take() {
            report.live = m.live_stats();
            m.finish().map_err(|e| format!("{}: {e}", self.mcap_path.display()))?;
        }
        if let Some(mut c) = self.csv.take() {
            c.flush().map_err(|e| format!("{}: {e}", self.csv_path.display()))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::read_mcap;

    fn names() -> RecordLayout {
        let columns = ["time", "payload.x", "agent0.command[0]"].iter().map(|s| crate::Column::new(*s, "")).collect();
        RecordLayout::new("T", columns)
    }

    #[test]
    fn a_streamed_record_reads_back_exactly() {
        let dir = std::env::temp_dir().join(format!("cohort-stream-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut s = RecordStream::start(&dir, names(), StreamOptions { ring_rows: 64, ..StreamOptions::default() }).unwrap();
        let rows: Vec<[f64; 3]> =
            (0..5000).map(|k| [k as f64 * 1e-3, (k as f64).sin(), if k == 7 { f64::NAN } else { 0.1 * k as f64 }]).collect();
        let mut queued = 0;
        for r in &rows {
            while !s.push(r) {
                std::thread::sleep(Duration::from_micros(50));
            }
            queued += 1;
        }
        let report = s.finish();
        assert_eq!((report.rows, report.lost, report.error.clone()), (queued, 0, None), "{report:?}");
        let (rec, truncated) = read_mcap(&dir.join("record.mcap")).unwrap();
        assert!(truncated.is_none());
        assert_eq!(rec.rows(), 5000);
        for (k, r) in rows.iter().enumerate() {
            assert_eq!(rec.column("time").unwrap()[k].to_bits(), r[0].to_bits());
            assert_eq!(rec.column("payload.x").unwrap()[k].to_bits(), r[1].to_bits());
            let c = rec.column("agent0.command[0]").unwrap()[k];
            assert!(c.to_bits() == r[2].to_bits() || (c.is_nan() && r[2].is_nan()));
        }
        let csv = std::fs::read_to_string(dir.join("record.csv")).unwrap();
        assert_eq!(csv.lines().count(), 5001);
        assert_eq!(csv.lines().nth(8).unwrap(), "0.007,0.6569865987187891,NaN");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_unfinished_record_reads_up_to_its_last_flushed_chunk() {
        let dir = std::env::temp_dir().join(format!("cohort-stream-cut-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.mcap");
        let mut w = McapRows::create(&path, names()).unwrap();
        for k in 0..1000u32 {
            w.write(u64::from(k), &[f64::from(k), 1.0, 2.0]).unwrap();
        }
        w.flush().unwrap();
        for k in 1000..1500u32 {
            w.write(u64::from(k), &[f64::from(k), 1.0, 2.0]).unwrap();
        }
        // Killed here: the second chunk was never written, nor the summary.
        std::mem::forget(w);
        let (rec, truncated) = read_mcap(&path).unwrap();
        assert_eq!(rec.rows(), 1000);
        assert!(truncated.is_some_and(|t| t.contains("not finished")));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A link in the run folder is never written through (the full disk itself is tested on
    /// a small tmpfs in tests/record.rs).
    #[test]
    fn a_link_named_like_the_record_is_refused_not_followed() {
        let dir = std::env::temp_dir().join(format!("cohort-stream-link-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("elsewhere");
        std::fs::write(&target, b"precious").unwrap();
        let _ = std::fs::remove_file(dir.join("record.mcap"));
        std::os::unix::fs::symlink(&target, dir.join("record.mcap")).unwrap();
        let e = RecordStream::start(&dir, names(), StreamOptions::default()).err().unwrap().to_string();
        assert!(e.contains("record.mcap") && e.contains("symbolic links"), "{e}");
        assert_eq!(std::fs::read(&target).unwrap(), b"precious");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_unwritable_directory_is_named_at_start() {
        let e = RecordStream::start(Path::new("/proc/no-such-dir"), names(), StreamOptions::default()).err().unwrap();
        assert!(e.to_string().contains("/proc/no-such-dir/record.mcap"), "{e}");
    }
}
