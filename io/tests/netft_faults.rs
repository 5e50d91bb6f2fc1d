//! Fault injection: the client against the simulated sensor with loss (a fixed pattern and a
//! seeded rate), reordering, duplicates, malformed datagrams and status faults (silence: see
//! netft_timing.rs).
//! Counters are compared exactly with what the simulator says it did. Loopback only; every
//! loop bounded.

mod common;

use cohort_io::netft::rdt::seq_delta;
use cohort_io::netft::{FaultReason, Faults, Health, NetFtClient, SimConfig, SimNetFt, SimStats};
use common::{cal, client_with, pump, sim_with, MS};
use std::thread::sleep;
use std::time::{Duration, Instant};

/// 2 kHz: fast, yet far from what the loopback receive buffer holds between two polls.
fn sim(faults: Faults) -> SimNetFt {
    sim_with(|c| {
        c.rate_hz = 2000;
        c.faults = faults;
    })
}

/// The shared lenient client: counts depend only on the injected faults.
fn client(sim: &SimNetFt) -> NetFtClient {
    client_with(sim, |_| {})
}

/// Stream until `records` arrived, stop, wait for the simulator to stop, drain.
fn run(c: &mut NetFtClient, sim: &SimNetFt, records: u64) -> SimStats {
    c.start(Instant::now()).unwrap();
    assert!(pump(c, Duration::from_secs(1), |c| c.counters().received >= records), "{:?}", c.counters());
    c.stop().unwrap();
    let begin = Instant::now();
    while sim.stats().streaming {
        assert!(begin.elapsed() < Duration::from_secs(1), "simulator did not stop");
        sleep(Duration::from_micros(200));
    }
    c.poll(Instant::now());
    c.poll(Instant::now());
    sim.stats()
}

/// Dropped records strictly between the client's baseline and its newest record: the ones
/// it can know are missing.
fn expected_lost(c: &NetFtClient, s: &SimStats) -> u64 {
    let first = c.sequence_baseline().unwrap();
    let last = c.latest().unwrap().rdt_sequence;
    s.dropped_sequences.iter().filter(|&&q| seq_delta(q, first) > 0 && seq_delta(last, q) > 0).count() as u64
}

#[test]
fn known_loss_pattern_is_counted_exactly() {
    let sim = sim(Faults { drop_every: 7, ..Faults::default() });
    let mut c = client(&sim);
    let s = run(&mut c, &sim, 300);
    let n = c.counters();
    let last = u64::from(c.latest().unwrap().rdt_sequence);
    assert_eq!(c.sequence_baseline(), Some(1));
    assert_eq!(n.lost, last / 7, "every 7th of 1..={last}");
    assert_eq!(n.lost, expected_lost(&c, &s));
    assert_eq!(n.received, last - last / 7);
    assert_eq!(n.received, s.records_sent);
    assert_eq!((n.duplicate, n.out_of_order, n.malformed, n.resyncs), (0, 0, 0, 0));
}

#[test]
fn random_loss_matches_the_simulator_log() {
    let sim = sim(Faults { loss_rate: 0.2, seed: 99, ..Faults::default() });
    let mut c = client(&sim);
    let s = run(&mut c, &sim, 300);
    let n = c.counters();
    assert!(s.dropped > 30, "{}", s.dropped);
    assert_eq!(n.lost, expected_lost(&c, &s));
    let span = u64::from(c.latest().unwrap().rdt_sequence - c.sequence_baseline().unwrap()) + 1;
    assert_eq!(n.received + n.lost, span);
    assert_eq!((n.duplicate, n.out_of_order), (0, 0));
}

#[test]
fn reordering_is_out_of_order_not_loss() {
    let sim = sim(Faults { reorder_every: 5, ..Faults::default() });
    let mut c = client(&sim);
    let s = run(&mut c, &sim, 300);
    let n = c.counters();
    assert!(s.reordered >= 50, "{}", s.reordered);
    assert_eq!(n.out_of_order, s.reordered);
    assert_eq!(n.lost, 0, "a reordered datagram is not a loss (let alone 4 294 967 295)");
    assert_eq!(n.lost, expected_lost(&c, &s));
    assert_eq!((n.duplicate, n.resyncs), (0, 0));
    assert_eq!(n.received, s.records_sent);
    // Never went backwards: the newest held is at least the last one the simulator sent
    // (which, reordered, may be an older one).
    assert!(seq_delta(c.latest().unwrap().rdt_sequence, s.last_sent_seq.unwrap()) >= 0);
}

#[test]
fn duplicates_are_counted() {
    let sim = sim(Faults { duplicate_every: 4, ..Faults::default() });
    let mut c = client(&sim);
    let s = run(&mut c, &sim, 300);
    let n = c.counters();
    assert!(s.duplicated >= 60, "{s:?}");
    assert_eq!(n.duplicate, s.duplicated);
    assert_eq!(n.received, s.records_sent + s.duplicated);
    assert_eq!((n.lost, n.out_of_order), (0, 0));
}

#[test]
fn malformed_datagrams_are_counted_and_skipped() {
    let sim = sim(Faults { malformed_every: 3, ..Faults::default() });
    let mut c = client(&sim);
    let s = run(&mut c, &sim, 300);
    let n = c.counters();
    assert!(s.malformed >= 90);
    assert_eq!(n.malformed, s.malformed);
    assert_eq!(n.datagrams, s.datagrams_sent + s.malformed);
    assert_eq!(n.received, s.records_sent);
    assert_eq!((n.lost, n.out_of_order, n.duplicate), (0, 0, 0));
}

#[test]
fn everything_at_once_at_7_khz() {
    let mut config = SimConfig::loopback(cal());
    config.rate_hz = 7000;
    config.http_bind = None;
    config.calinfo_bind = None;
    config.faults = Faults { loss_rate: 0.05, seed: 5, reorder_every: 11, duplicate_every: 13, malformed_every: 17, ..Faults::default() };
    let sim = SimNetFt::start(config).unwrap();
    let mut c = client(&sim);
    let s = run(&mut c, &sim, 1400);
    let n = c.counters();
    let ctx = format!("sim {s:?}\nclient {n:?}");
    assert_eq!(n.lost, expected_lost(&c, &s), "{ctx}");
    assert_eq!(n.malformed, s.malformed, "{ctx}");
    assert_eq!(n.duplicate, s.duplicated, "{ctx}");
    // Each reordered datagram arrives once, after a newer one (also when the datagram it was
    // held for was dropped: it then goes out behind the next one sent).
    assert_eq!(n.out_of_order, s.reordered, "{ctx}");
    assert_eq!(n.received, s.records_sent + s.duplicated, "{ctx}");
    assert_eq!(n.resyncs, 0, "{ctx}");
    assert_eq!(c.health(c.latest().unwrap().received_at), Health::Ok);
    eprintln!(
        "7 kHz, every fault: sim sent {} dropped {} reordered {} duplicated {} malformed {}; client {n:?}",
        s.records_sent, s.dropped, s.reordered, s.duplicated, s.malformed
    );
}

#[test]
fn status_words_reach_health_and_counters() {
    let cases = [
        (0x0002_0000, Health::Fault(FaultReason::Saturated { status: 0x0002_0000 })),
        (0x8000_0002, Health::Fault(FaultReason::Status { status: 0x8000_0002 })),
        (0x8001_0000, Health::Warning),
    ];
    for (status, want) in cases {
        let sim = sim(Faults { status, ..Faults::default() });
        let mut c = client(&sim);
        let r = c.wait_for_data(Duration::from_secs(1)).unwrap();
        assert_eq!(r.status, status);
        assert_eq!(c.health(r.received_at), want, "{status:#x}");
        pump(&mut c, 10 * MS, |_| false);
        let n = c.counters();
        if want == Health::Warning {
            assert_eq!((n.warnings, n.faults), (n.received, 0));
        } else {
            assert_eq!((n.faults, n.warnings), (n.received, 0));
        }
        // Cleared at the sensor: healthy again.
        sim.set_faults(Faults::default());
        assert!(pump(&mut c, Duration::from_secs(1), |c| c.health(Instant::now()) == Health::Ok));
    }
}
