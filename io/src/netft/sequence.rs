//! Per-stream accounting of `rdt_sequence`: lost, duplicate and out-of-order records, with
//! wrap-safe signed arithmetic ([`seq_delta`]) so that neither the 2³² wrap nor one reordered
//! datagram turns into billions of "lost" records.
//!
//! A 64-record window remembers which recent sequence numbers arrived, so a late record that
//! fills a gap is counted once as out of order and taken back out of `lost`, and a late copy of
//! a record already seen is a duplicate. Records older than the window are counted as out of
//! order and otherwise ignored.
//!
//! Restarted streams: the sensor numbers every new stream from 1. After [`SequenceTracker::reset`]
//! (the client calls it when it sends a start) a record numbered 1 re-bases the tracker at once,
//! even if records of the old stream arrived in between. Otherwise [`RESYNC_AFTER`] records in a
//! row that are all older than the newest mean the stream restarted behind our back (a sensor
//! reboot, a start from elsewhere, or the record numbered 1 lost): the tracker re-bases instead of
//! discarding the new stream as late or duplicate data. Legitimate reordering moves single
//! records, so it never produces such a run.
//!
//! Wild jumps: a record more than [`MAX_GAP`] ahead of the newest (a corrupted or forged
//! datagram from the sensor's address) is not a gap of millions of lost records: it is counted
//! as a resync and its values are not used. If the next record follows it, the stream really
//! jumped and the tracker re-bases there; if the old numbering goes on, it was a stray.

use super::rdt::seq_delta;

/// How many recent sequence numbers the tracker remembers.
pub const SEQ_WINDOW: u32 = 64;
/// Consecutive records older than the newest after which the tracker re-bases.
pub const RESYNC_AFTER: u32 = 4;
/// The largest forward step counted as records lost: 65 536 records, over 9 s at the
/// sensor's fastest 7 kHz (a longer outage ends in a new start, numbered from 1).
pub const MAX_GAP: u32 = 1 << 16;

/// What one sequence number was, relative to what came before.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SeqEvent {
    /// The first record since [`SequenceTracker::reset`]: the baseline.
    First,
    /// The next record.
    InOrder,
    /// A newer record after a gap of `lost` records.
    Gap { lost: u32 },
    /// A record already seen.
    Duplicate,
    /// An older record not seen before, inside the window (a reordered datagram). `refilled`:
    /// it had been counted as lost and no longer is.
    Late { refilled: bool },
    /// An older record outside the window: too old to tell; ignored.
    Stale,
    /// A record more than [`MAX_GAP`] ahead: counted as a resync, its values not used
    /// (re-based on if the next record follows it).
    Jump,
    /// The stream restarted; this record is the new baseline. (A record numbered 1 after a
    /// reset re-bases too, but as [`SeqEvent::First`]: that restart was expected.)
    Resync,
}

impl SeqEvent {
    /// The record is newer than every record before it: its values are the current ones.
    pub const fn is_newest(self) -> bool {
        matches!(self, SeqEvent::First | SeqEvent::InOrder | SeqEvent::Gap { .. } | SeqEvent::Resync)
    }

    /// The record was not seen before (newest or late); only duplicates are not.
    pub const fn is_distinct(self) -> bool {
        !matches!(self, SeqEvent::Duplicate | SeqEvent::Jump)
    }
}

/// Counts kept by a [`SequenceTracker`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SeqCounts {
    /// Records skipped by the sequence (at most [`MAX_GAP`] at a time) and not (yet) arrived
    /// late.
    pub lost: u64,
    /// Records seen twice.
    pub duplicate: u64,
    /// Records that arrived after a newer one (late or stale).
    pub out_of_order: u64,
    /// Times the tracker re-based on a restarted stream, or met a wild jump.
    pub resyncs: u64,
}

/// Classifies `rdt_sequence` numbers one by one and counts. Allocation-free, O(1).
#[derive(Debug, Clone, Default)]
pub struct SequenceTracker {
    last: Option<u32>,
    /// Bit i: sequence `last − i` arrived.
    seen: u64,
    /// Bit i: sequence `last − i` is accounted for (at or after the baseline).
    known: u64,
    /// Consecutive records older than the newest.
    backward_run: u32,
    /// A start was sent: a record numbered 1 begins the new stream.
    expect_new_stream: bool,
    first: Option<u32>,
    /// A wild jump's sequence number, until the next record says whether it was one.
    jump_to: Option<u32>,
    counts: SeqCounts,
}

/// Bits 0..n set (n ≥ 64: all).
fn low_bits(n: u32) -> u64 {
    if n >= 64 {
        u64::MAX
    } else {
        (1u64 << n) - 1
    }
}

fn shl(x: u64, n: u32) -> u64 {
    if n >= 64 {
        0
    } else {
        x << n
    }
}

impl SequenceTracker {
    pub fn new() -> SequenceTracker {
        SequenceTracker::default()
    }

    /// Forget the baseline (the next record is [`SeqEvent::First`]) and expect a new stream
    /// numbered from 1; counts are kept. Call it when sending a start.
    pub fn reset(&mut self) {
        self.last = None;
        self.seen = 0;
        self.known = 0;
        self.backward_run = 0;
        self.expect_new_stream = true;
        self.first = None;
        self.jump_to = None;
    }

    /// The newest sequence number seen since the last reset.
    pub fn last(&self) -> Option<u32> {
        self.last
    }

    /// The baseline: the sequence number of the first record since the last reset or resync.
    pub fn baseline(&self) -> Option<u32> {
        self.first
    }

    pub fn counts(&self) -> SeqCounts {
        self.counts
    }

    fn rebase(&mut self, seq: u32) {
        self.last = Some(seq);
        self.seen = 1;
        self.known = 1;
        self.backward_run = 0;
        self.first = Some(seq);
        self.jump_to = None;
    }

    /// Classify `seq` and update the counts.
    pub fn observe(&mut self, seq: u32) -> SeqEvent {
        let Some(last) = self.last else {
            self.expect_new_stream &= seq != 1;
            self.rebase(seq);
            return SeqEvent::First;
        };
        let d = seq_delta(seq, last);
        if self.expect_new_stream && seq == 1 {
            // The stream our start asked for begins (old records came first).
            self.expect_new_stream = false;
            if d != 1 {
                self.rebase(seq);
                return SeqEvent::First;
            }
        }
        if let Some(j) = self.jump_to.take() {
            if (1..=RESYNC_AFTER as i32).contains(&seq_delta(seq, j)) {
                // The jump was real: the stream goes on from there (already counted).
                self.rebase(seq);
                return SeqEvent::Resync;
            }
        }
        if d > 0 && d as u32 > MAX_GAP {
            self.counts.resyncs += 1;
            self.jump_to = Some(seq);
            return SeqEvent::Jump;
        }
        if d > 0 {
            let d = d as u32;
            self.seen = shl(self.seen, d) | 1;
            self.known = shl(self.known, d) | low_bits(d);
            self.last = Some(seq);
            self.backward_run = 0;
            if d == 1 {
                return SeqEvent::InOrder;
            }
            self.counts.lost += u64::from(d - 1);
            return SeqEvent::Gap { lost: d - 1 };
        }
        if d == 0 {
            self.counts.duplicate += 1;
            return SeqEvent::Duplicate;
        }
        self.backward_run += 1;
        if self.backward_run >= RESYNC_AFTER {
            self.counts.resyncs += 1;
            self.rebase(seq);
            return SeqEvent::Resync;
        }
        let behind = d.unsigned_abs();
        if behind >= SEQ_WINDOW {
            self.counts.out_of_order += 1;
            return SeqEvent::Stale;
        }
        let bit = 1u64 << behind;
        if self.seen & bit != 0 {
            self.counts.duplicate += 1;
            return SeqEvent::Duplicate;
        }
        self.seen |= bit;
        self.counts.out_of_order += 1;
        let refilled = self.known & bit != 0;
        if refilled {
            self.counts.lost = self.counts.lost.saturating_sub(1);
        }
        self.known |= bit;
        SeqEvent::Late { refilled }
    }
}
