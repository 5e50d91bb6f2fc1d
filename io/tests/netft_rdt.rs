//! RDT wire format: test vectors (docs/protocols.md, Test vectors), decoding errors, status
//! classes, wrap-safe sequence arithmetic and the sequence tracker, round trips over generated
//! records, and the fuzz entry points on generated garbage.

use cohort_io::netft::rdt::{classify_seq, decode_datagram, seq_delta, SeqOrder, RECORD_LEN, STATUS_LATCHED_MONITOR, STATUS_SATURATION};
use cohort_io::netft::sequence::{SeqCounts, RESYNC_AFTER, SEQ_WINDOW};
use cohort_io::netft::sim::SplitMix64;
use cohort_io::netft::{
    fuzz_parse_calibration, fuzz_parse_record, Command, Record, RecordError, Request, RequestError, SeqEvent, SequenceTracker, Status,
};

#[test]
fn request_vectors_are_byte_exact() {
    assert_eq!(Request::of(Command::StartRealtime).encode(), [0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0]);
    assert_eq!(Request::of(Command::Stop).encode(), [0x12, 0x34, 0x00, 0x00, 0, 0, 0, 0]);
    assert_eq!(Request::of(Command::SetBias).encode(), [0x12, 0x34, 0x00, 0x42, 0, 0, 0, 0]);
    assert_eq!(Request::of(Command::StartBuffered).encode(), [0x12, 0x34, 0x00, 0x03, 0, 0, 0, 0]);
    assert_eq!(Request::of(Command::StartMultiUnit).encode(), [0x12, 0x34, 0x00, 0x04, 0, 0, 0, 0]);
    assert_eq!(Request::of(Command::ResetLatch).encode(), [0x12, 0x34, 0x00, 0x41, 0, 0, 0, 0]);
    // Thesis (7.3): real-time, one sample.
    assert_eq!(Request::new(Command::StartRealtime, 1).encode(), [0x12, 0x34, 0x00, 0x02, 0, 0, 0, 1]);
    assert_eq!(Request::new(Command::StartBuffered, 0x0102_0304).encode(), [0x12, 0x34, 0, 3, 1, 2, 3, 4]);
}

#[test]
fn request_decoding_validates() {
    let start = [0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0];
    assert_eq!(Request::decode(&start), Ok(Request::of(Command::StartRealtime)));
    assert_eq!(Request::decode(&start[..7]), Err(RequestError::WrongLength(7)));
    assert_eq!(Request::decode(&[0x12, 0x34, 0, 2, 0, 0, 0, 0, 0]), Err(RequestError::WrongLength(9)));
    assert_eq!(Request::decode(&[0x34, 0x12, 0, 2, 0, 0, 0, 0]), Err(RequestError::BadHeader(0x3412)));
    assert_eq!(Request::decode(&[0x12, 0x34, 0, 1, 0, 0, 0, 0]), Err(RequestError::UnknownCommand(1)));
    for c in Command::ALL {
        assert_eq!(Command::from_code(c.code()), Some(c));
        let r = Request::new(c, 77);
        assert_eq!(Request::decode(&r.encode()), Ok(r));
    }
    assert!(Command::StartRealtime.is_start() && Command::StartBuffered.is_start());
    assert!(Command::StartMultiUnit.is_start() && !Command::Stop.is_start() && !Command::SetBias.is_start());
}

#[test]
fn record_layout_is_big_endian_36_bytes() {
    let r = Record {
        rdt_sequence: 0x0102_0304,
        ft_sequence: 0x0506_0708,
        status: 0x8001_0000,
        counts: [1, -1, 1_000_000, -1_000_000, i32::MAX, i32::MIN],
    };
    let b = r.encode();
    assert_eq!(b.len(), RECORD_LEN);
    assert_eq!(&b[0..12], &[1, 2, 3, 4, 5, 6, 7, 8, 0x80, 0x01, 0, 0]);
    assert_eq!(&b[12..16], &[0, 0, 0, 1]);
    assert_eq!(&b[16..20], &[0xff, 0xff, 0xff, 0xff]);
    assert_eq!(&b[20..24], &[0x00, 0x0f, 0x42, 0x40]);
    assert_eq!(&b[24..28], &[0xff, 0xf0, 0xbd, 0xc0]);
    assert_eq!(&b[28..32], &[0x7f, 0xff, 0xff, 0xff]);
    assert_eq!(&b[32..36], &[0x80, 0, 0, 0]);
    assert_eq!(Record::decode(&b), Ok(r));
}

#[test]
fn wrong_lengths_are_errors() {
    let b = Record::default().encode();
    for n in [0, 1, 35, 37, 72] {
        let v: Vec<u8> = b.iter().copied().cycle().take(n).collect();
        assert_eq!(Record::decode(&v), Err(RecordError::WrongLength(n)));
    }
    for n in [0, 1, 35, 37, 71, 73] {
        let v = vec![0u8; n];
        assert_eq!(decode_datagram(&v).map(|r| r.count()), Err(RecordError::WrongLength(n)));
    }
    // Buffered: whole multiples decode, in order.
    let recs: Vec<Record> = (1..=5).map(|i| Record { rdt_sequence: i, ..Record::default() }).collect();
    let bytes: Vec<u8> = recs.iter().flat_map(|r| r.encode()).collect();
    let back: Vec<Record> = decode_datagram(&bytes).unwrap().collect();
    assert_eq!(back, recs);
    assert_eq!(decode_datagram(&bytes).unwrap().len(), 5);
}

#[test]
fn status_classes() {
    assert_eq!(Status::classify(0), Status::Healthy);
    assert_eq!(Status::classify(STATUS_LATCHED_MONITOR), Status::LatchedMonitor);
    assert_eq!(Status::classify(0x8001_0000), Status::LatchedMonitor);
    assert_eq!(Status::classify(STATUS_SATURATION), Status::Saturation(0x0002_0000));
    assert_eq!(Status::classify(0x8002_0000), Status::Saturation(0x8002_0000));
    // Saturation wins over the latch.
    assert_eq!(Status::classify(0x8003_0000), Status::Saturation(0x8003_0000));
    // Anything else non-zero is a fault, including the latch bit without the summary bit.
    for w in [1, 0x8000_0000, 0x8000_0002, 0x0001_0000, 0x8001_0001, 0x1000_0000] {
        assert_eq!(Status::classify(w), Status::Fault(w), "{w:#x}");
        assert!(Status::classify(w).is_fault());
    }
    assert!(!Status::Healthy.is_fault() && !Status::LatchedMonitor.is_fault());
    let r = Record { status: 0x8002_0000, ..Record::default() };
    assert_eq!(r.status_class(), Status::Saturation(0x8002_0000));
}

#[test]
fn sequence_arithmetic_is_wrap_safe() {
    assert_eq!(seq_delta(2, 1), 1);
    assert_eq!(seq_delta(0, u32::MAX), 1);
    assert_eq!(seq_delta(3, u32::MAX - 1), 5);
    assert_eq!(seq_delta(1, 2), -1);
    assert_eq!(seq_delta(u32::MAX, 0), -1);
    assert_eq!(classify_seq(11, 10), SeqOrder::Next);
    assert_eq!(classify_seq(0, u32::MAX), SeqOrder::Next);
    assert_eq!(classify_seq(14, 10), SeqOrder::Gap { lost: 3 });
    assert_eq!(classify_seq(2, u32::MAX - 1), SeqOrder::Gap { lost: 3 });
    assert_eq!(classify_seq(10, 10), SeqOrder::Duplicate);
    // The unsigned mistake would make this 4 294 967 295 lost.
    assert_eq!(classify_seq(9, 10), SeqOrder::OutOfOrder { behind: 1 });
    assert_eq!(classify_seq(u32::MAX, 0), SeqOrder::OutOfOrder { behind: 1 });
    assert_eq!(classify_seq(0x8000_0000, 0), SeqOrder::OutOfOrder { behind: 0x8000_0000 });
}

fn feed(t: &mut SequenceTracker, seqs: &[u32]) -> Vec<SeqEvent> {
    seqs.iter().map(|&s| t.observe(s)).collect()
}

#[test]
fn tracker_classifies_gaps_duplicates_and_reordering() {
    let mut t = SequenceTracker::new();
    let ev = feed(&mut t, &[5, 6, 8, 7, 7, 9, 9, 12, 10]);
    use SeqEvent::*;
    assert_eq!(
        ev,
        [First, InOrder, Gap { lost: 1 }, Late { refilled: true }, Duplicate, InOrder, Duplicate, Gap { lost: 2 }, Late { refilled: true }]
    );
    // 11 never came: one lost; 7 and 10 came late; 7 and 9 twice.
    assert_eq!(t.counts(), SeqCounts { lost: 1, duplicate: 2, out_of_order: 2, resyncs: 0 });
    assert_eq!(t.baseline(), Some(5));
    assert_eq!(t.last(), Some(12));
    // Before the baseline: late but was never counted lost.
    assert_eq!(t.observe(4), Late { refilled: false });
    assert_eq!(t.observe(4), Duplicate);
    assert_eq!(t.counts().lost, 1);
}

#[test]
fn tracker_across_the_wrap() {
    let mut t = SequenceTracker::new();
    let start = u32::MAX - 3;
    let seqs: Vec<u32> = (0..10).map(|i| start.wrapping_add(i)).collect();
    let ev = feed(&mut t, &seqs);
    assert!(ev[1..].iter().all(|e| *e == SeqEvent::InOrder), "{ev:?}");
    // A swap straddling the wrap.
    let mut t = SequenceTracker::new();
    feed(&mut t, &[u32::MAX - 1, 0, u32::MAX, 1]);
    assert_eq!(t.counts(), SeqCounts { lost: 0, duplicate: 0, out_of_order: 1, resyncs: 0 });
}

#[test]
fn tracker_stale_then_resync_on_a_restarted_stream() {
    let mut t = SequenceTracker::new();
    for s in 1000..1100 {
        t.observe(s);
    }
    // One very late datagram: stale, ignored, no loss.
    assert_eq!(t.observe(10), SeqEvent::Stale);
    assert_eq!(t.observe(1100), SeqEvent::InOrder);
    // The sensor restarted its stream at 1 behind our back.
    let ev = feed(&mut t, &[1, 2, 3, 4, 5, 6]);
    let n = RESYNC_AFTER as usize;
    assert!(ev[..n - 1].iter().all(|e| *e == SeqEvent::Stale), "{ev:?}");
    assert_eq!(ev[n - 1], SeqEvent::Resync);
    assert!(ev[n..].iter().all(|e| *e == SeqEvent::InOrder), "{ev:?}");
    let c = t.counts();
    assert_eq!((c.lost, c.duplicate, c.resyncs), (0, 0, 1));
    assert_eq!(c.out_of_order, 1 + u64::from(RESYNC_AFTER) - 1);
    assert_eq!(t.baseline(), Some(RESYNC_AFTER));
    // Reset: the next record is a baseline, counts stay.
    t.reset();
    assert_eq!(t.observe(777), SeqEvent::First);
    assert_eq!(t.counts(), c);
}

#[test]
fn tracker_rebases_on_the_stream_its_start_asked_for() {
    // Old-stream records still in flight after our start, then the new stream from 1.
    let mut t = SequenceTracker::new();
    for s in 1..=30 {
        t.observe(s);
    }
    t.reset();
    assert_eq!(feed(&mut t, &[31, 32]), [SeqEvent::First, SeqEvent::InOrder]);
    assert_eq!(t.observe(1), SeqEvent::First);
    assert_eq!(feed(&mut t, &[2, 3, 4]), [SeqEvent::InOrder; 3]);
    assert_eq!(t.counts(), SeqCounts::default());
    assert_eq!(t.baseline(), Some(1));
    // Only once: a later 1 (after the wrap, say) is ordinary arithmetic.
    assert_eq!(t.observe(1), SeqEvent::Duplicate);
}

#[test]
fn tracker_detects_a_restart_inside_the_window() {
    // No reset (the start came from elsewhere): the new stream's numbers were all seen.
    let mut t = SequenceTracker::new();
    for s in 1..=30 {
        t.observe(s);
    }
    let ev = feed(&mut t, &[1, 2, 3, 4, 5]);
    assert_eq!(ev, [SeqEvent::Duplicate, SeqEvent::Duplicate, SeqEvent::Duplicate, SeqEvent::Resync, SeqEvent::InOrder]);
    assert_eq!(t.counts(), SeqCounts { lost: 0, duplicate: 3, out_of_order: 0, resyncs: 1 });
    // A single late record and its copy do not make a run.
    let mut t = SequenceTracker::new();
    assert_eq!(feed(&mut t, &[1, 2, 4, 3, 3, 5]).iter().filter(|e| **e == SeqEvent::Resync).count(), 0);
}

#[test]
fn tracker_window_edge() {
    let mut t = SequenceTracker::new();
    t.observe(0);
    t.observe(SEQ_WINDOW + 1); // gap of SEQ_WINDOW
    assert_eq!(t.counts().lost, u64::from(SEQ_WINDOW));
    // Inside the window: refilled; at the window's edge and beyond: stale.
    assert_eq!(t.observe(2), SeqEvent::Late { refilled: true });
    assert_eq!(t.observe(1), SeqEvent::Stale);
    assert_eq!(t.counts().lost, u64::from(SEQ_WINDOW) - 1);
}

/// Generated loss / duplication / local reordering: the tracker's counts equal the truth.
#[test]
fn tracker_counts_match_generated_streams() {
    let mut rng = SplitMix64(42);
    for round in 0..200 {
        let n = 50 + (rng.next_u64() % 400) as u32;
        let start = if round % 3 == 0 { u32::MAX - 100 } else { rng.next_u64() as u32 };
        // Truth: which offsets are delivered, and how often.
        let mut stream: Vec<u32> = Vec::new();
        let mut delivered = vec![false; n as usize];
        let mut dups = 0u64;
        for i in 0..n {
            if i > 0 && i + 1 < n && rng.next_u64().is_multiple_of(10) {
                continue; // lost (never the first or last)
            }
            delivered[i as usize] = true;
            stream.push(i);
            if rng.next_u64().is_multiple_of(20) {
                stream.push(i);
                dups += 1;
            }
        }
        // Swap some neighbours (never moving the first element).
        let mut swaps = 0u64;
        let mut j = 1;
        while j + 1 < stream.len() {
            if stream[j] != stream[j + 1] && rng.next_u64().is_multiple_of(8) {
                stream.swap(j, j + 1);
                swaps += 1;
                j += 2;
            } else {
                j += 1;
            }
        }
        // Truth for reordering: first arrivals older than something already arrived.
        let mut seen = vec![false; n as usize];
        let (mut late, mut max) = (0u64, 0u32);
        for &i in &stream {
            if !seen[i as usize] && i < max {
                late += 1;
            }
            seen[i as usize] = true;
            max = max.max(i);
        }
        assert!(late <= swaps);
        let mut t = SequenceTracker::new();
        let mut newest = 0u32;
        for &i in &stream {
            if t.observe(start.wrapping_add(i)).is_newest() {
                newest = i;
            }
        }
        assert_eq!(newest, n - 1);
        let lost = delivered.iter().filter(|d| !**d).count() as u64;
        let c = t.counts();
        assert_eq!(c.lost, lost, "round {round}");
        assert_eq!(c.duplicate, dups, "round {round}");
        assert_eq!(c.out_of_order, late, "round {round}");
        assert_eq!(c.resyncs, 0);
    }
}

fn random_record(rng: &mut SplitMix64) -> Record {
    let mut counts = [0i32; 6];
    for c in &mut counts {
        *c = rng.next_u64() as i32;
    }
    let status = match rng.next_u64() % 4 {
        0 => 0,
        1 => STATUS_LATCHED_MONITOR,
        2 => STATUS_SATURATION,
        _ => rng.next_u64() as u32,
    };
    Record { rdt_sequence: rng.next_u64() as u32, ft_sequence: rng.next_u64() as u32, status, counts }
}

#[test]
fn records_round_trip() {
    let mut rng = SplitMix64(7);
    for _ in 0..20_000 {
        let r = random_record(&mut rng);
        let b = r.encode();
        assert_eq!(Record::decode(&b), Ok(r));
        assert_eq!(Record::decode(&b).unwrap().encode(), b);
    }
    // Datagrams of 1..=40 records.
    for _ in 0..500 {
        let n = 1 + (rng.next_u64() % 40) as usize;
        let recs: Vec<Record> = (0..n).map(|_| random_record(&mut rng)).collect();
        let bytes: Vec<u8> = recs.iter().flat_map(|r| r.encode()).collect();
        assert_eq!(decode_datagram(&bytes).unwrap().collect::<Vec<_>>(), recs);
    }
}

#[test]
fn requests_round_trip() {
    let mut rng = SplitMix64(9);
    for _ in 0..5_000 {
        let c = Command::ALL[(rng.next_u64() % 6) as usize];
        let r = Request::new(c, rng.next_u64() as u32);
        assert_eq!(Request::decode(&r.encode()), Ok(r));
    }
}

#[test]
fn fuzz_entry_points_survive_garbage() {
    let mut rng = SplitMix64(1234);
    let interesting = [0usize, 1, 7, 8, 9, 20, 23, 24, 25, 35, 36, 37, 72, 73, 200];
    for i in 0..20_000 {
        let n = if i % 2 == 0 { interesting[i % interesting.len()] } else { (rng.next_u64() % 400) as usize };
        let mut data: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
        if n >= 2 && i % 5 == 0 {
            data[0] = 0x12;
            data[1] = 0x34;
        }
        fuzz_parse_record(&data);
        fuzz_parse_calibration(&data);
    }
    for text in ["<cfgcpf>", "<cfgcpf>1</cfgcpf", "<cfgcpf/>", "</cfgcpf>", "<cfgcpf>é</cfgcpf>", "<<<>>>", "<cfgcpfé>"] {
        fuzz_parse_calibration(text.as_bytes());
    }
}

#[test]
fn a_wild_sequence_jump_is_one_resync_not_millions_lost() {
    use cohort_io::netft::sequence::MAX_GAP;
    // One stray datagram numbered 466 million ahead, then the stream goes on: one resync, no
    // loss, and the stray's values are not taken.
    let mut t = SequenceTracker::new();
    feed(&mut t, &[100, 101, 102]);
    assert_eq!(t.observe(102 + 466_288_640), SeqEvent::Jump);
    assert!(!SeqEvent::Jump.is_distinct() && !SeqEvent::Jump.is_newest());
    assert_eq!(feed(&mut t, &[103, 104, 105]), [SeqEvent::InOrder; 3]);
    assert_eq!(t.counts(), SeqCounts { lost: 0, duplicate: 0, out_of_order: 0, resyncs: 1 });
    assert_eq!(t.last(), Some(105));
    // A stream that really jumped: the next record follows the jump, and the tracker goes on
    // from there (counted once).
    let mut t = SequenceTracker::new();
    feed(&mut t, &[7, 8]);
    let far = 8 + MAX_GAP + 1;
    assert_eq!(feed(&mut t, &[far, far + 1, far + 2]), [SeqEvent::Jump, SeqEvent::Resync, SeqEvent::InOrder]);
    assert_eq!(t.counts(), SeqCounts { lost: 0, duplicate: 0, out_of_order: 0, resyncs: 1 });
    // A gap up to MAX_GAP is still a gap of lost records.
    let mut t = SequenceTracker::new();
    feed(&mut t, &[1]);
    assert_eq!(t.observe(1 + MAX_GAP), SeqEvent::Gap { lost: MAX_GAP - 1 });
}
