//! Timing: a silent sensor is faulted within the configured 5 ms (measured against the
//! injected silence start), recovery after the silence, and the output rate. A binary of its
//! own so that other tests' threads do not compete with these measurements.

use cohort_io::netft::{CountsPerUnit, FaultReason, Faults, Health, NetFtClient, NetFtConfig, Silence, SimConfig, SimNetFt};
use std::thread::sleep;
use std::time::{Duration, Instant};

const MS: Duration = Duration::from_millis(1);

fn cal() -> CountsPerUnit {
    CountsPerUnit::si(1_000_000.0, 1_000_000.0).unwrap()
}

fn sim(rate_hz: u32, faults: Faults) -> SimNetFt {
    let mut c = SimConfig::loopback(cal());
    c.http_bind = None;
    c.calinfo_bind = None;
    c.rate_hz = rate_hz;
    c.faults = faults;
    SimNetFt::start(c).unwrap()
}

struct SilenceRun {
    /// Fault time minus the instant the simulator went silent.
    after_silence: Duration,
    /// Fault time minus the `now` of the poll that received the last record.
    after_last_record: Duration,
    /// The poll before the faulting one, minus the last record's arrival: must be under the
    /// timeout (the fault came at the first poll that could raise it).
    previous_poll_after_last_record: Duration,
    /// Silence faults seen before the injected silence (scheduling gaps ≥ 5 ms on this machine).
    early_gaps: u32,
}

/// Streams at 1 kHz; the simulator goes silent after its 60th datagram for `length`. Polls every
/// 100 µs with the default timing (5 ms timeout, start re-sent every 20 ms). `None` if this
/// thread was not scheduled at all between the timeout and the silence's end (a busy machine):
/// the run shows nothing then. A fault not raised although it polled in that window fails.
fn silence_run(length: Duration) -> Option<(SilenceRun, NetFtClient, SimNetFt)> {
    let sim = sim(1000, Faults { silence: Some(Silence { after_datagrams: 60, duration: length }), ..Faults::default() });
    let mut config = NetFtConfig::new(sim.rdt_addr(), cal());
    // Not a timing setting: only keeps a stalled test thread from losing records in the kernel.
    config.recv_buffer_bytes = Some(4 << 20);
    let mut c = NetFtClient::new(config).unwrap();
    assert_eq!(c.config().silence_timeout, 5 * MS);
    c.start(Instant::now()).unwrap();
    let begin = Instant::now();
    let mut early_gaps = 0;
    let mut was_silent = false;
    let mut previous = begin;
    loop {
        assert!(begin.elapsed() < Duration::from_secs(2), "no silence within 2 s");
        let now = Instant::now();
        c.poll(now);
        let silent = matches!(c.health(now), Health::Fault(FaultReason::Silent { .. }));
        if let Some(started) = sim.stats().silence_started_at.filter(|t| *t <= now) {
            let last = c.latest().unwrap().received_at;
            if silent && now < started + length {
                let run = SilenceRun {
                    after_silence: now.duration_since(started),
                    after_last_record: now.duration_since(last),
                    previous_poll_after_last_record: previous.saturating_duration_since(last),
                    early_gaps,
                };
                return Some((run, c, sim));
            }
            if now >= started + length {
                // Past the silence without a fault: only acceptable if no poll fell between
                // the timeout and the silence's end.
                let polled_in_window = previous >= last + 5 * MS && previous < started + length;
                assert!(!polled_in_window, "silence not detected although polled in time");
                return None;
            }
        }
        if silent && !was_silent {
            early_gaps += 1;
        }
        was_silent = silent;
        previous = now;
        sleep(Duration::from_micros(100));
    }
}

/// Up to `attempts` runs until one is valid.
fn valid_silence_run(length: Duration, attempts: u32, skipped: &mut u32) -> (SilenceRun, NetFtClient, SimNetFt) {
    for _ in 0..attempts {
        if let Some(r) = silence_run(length) {
            return r;
        }
        *skipped += 1;
    }
    panic!("this thread was never scheduled during {attempts} silences");
}

#[test]
fn silence_raises_a_fault_within_the_configured_time() {
    let mut runs = Vec::new();
    let mut skipped = 0;
    for _ in 0..5 {
        let (run, c, sim) = valid_silence_run(30 * MS, 5, &mut skipped);
        // Never before the timeout: the fault is decided against the last record's arrival,
        // which is after the simulator sent it.
        assert!(run.after_last_record >= 5 * MS, "early: {:?}", run.after_last_record);
        assert!(run.after_silence >= 5 * MS, "early: {:?}", run.after_silence);
        // …and at the first poll at or past the timeout: any later is the scheduler's delay.
        assert!(run.previous_poll_after_last_record < 5 * MS, "late: {:?}", run.previous_poll_after_last_record);
        assert_eq!(c.latest().unwrap().rdt_sequence % 60, 0, "the last record before the silence");
        drop((c, sim));
        runs.push(run);
    }
    let mut after: Vec<Duration> = runs.iter().map(|r| r.after_silence).collect();
    after.sort();
    let gaps: u32 = runs.iter().map(|r| r.early_gaps).sum();
    eprintln!(
        "silence → fault, 5 runs, timeout 5 ms, poll every 100 µs: min {:?} median {:?} max {:?} \
         (scheduling gaps ≥ 5 ms before the silence: {gaps}; runs discarded, thread not scheduled \
         during the silence: {skipped})",
        after[0], after[2], after[4]
    );
    // How soon after 5 ms the fault shows depends on when this thread runs: a figure for a
    // benchmark, not a bound for a test on a shared machine. What must hold is asserted above
    // (never early, and raised at the first poll past the timeout).
}

#[test]
fn the_sensor_recovers_after_a_silence() {
    let (_, mut c, sim) = valid_silence_run(150 * MS, 3, &mut 0);
    let started = sim.stats().silence_started_at.unwrap();
    let begin = Instant::now();
    while c.health(Instant::now()) != Health::Ok {
        assert!(begin.elapsed() < Duration::from_secs(1), "no recovery");
        c.poll(Instant::now());
        sleep(Duration::from_micros(100));
    }
    let back = c.latest().unwrap().received_at;
    assert!(back.duration_since(started) >= 150 * MS, "data during the silence");
    let n = c.counters();
    let s = sim.stats();
    eprintln!("recovered {:?} after the silence began; {n:?}", back.duration_since(started));
    // Starts were re-sent while silent (every 20 ms from 20 ms on: how many depends on how
    // often this thread ran), and the silent sensor heard none. Its sequence just goes on;
    // unless a retry crossed the first records after the silence and restarted the stream at
    // 1, which the tracker expects after a start and re-bases on. Either way: nothing lost,
    // late or doubled.
    assert!(n.starts_sent >= 2, "no start re-sent during the silence: {n:?}");
    assert!(s.requests_while_silent >= 1, "{s:?}");
    assert_eq!((n.lost, n.resyncs, n.out_of_order, n.duplicate), (0, 0, 0, 0), "{n:?}\n{s:?}");
}

#[test]
fn output_rate_and_its_limits() {
    for bad in [0, 7001] {
        let mut config = SimConfig::loopback(cal());
        config.rate_hz = bad;
        assert!(SimNetFt::start(config).is_err(), "rate {bad} accepted");
    }
    let mut config = SimConfig::loopback(cal());
    config.buffered_records = 0;
    assert!(SimNetFt::start(config).is_err());
    for rate in [7000, 1] {
        let sim = sim(rate, Faults::default());
        let mut config = NetFtConfig::new(sim.rdt_addr(), cal());
        // A 1 Hz stream needs a timeout above its period (5 ms suits ≥ 200 Hz only); with it
        // the client leaves the stream alone instead of restarting it.
        config.silence_timeout = Duration::from_secs(2);
        let mut c = NetFtClient::new(config).unwrap();
        c.wait_for_data(Duration::from_secs(1)).unwrap();
        let begin = Instant::now();
        let at_begin = sim.stats().records_sent;
        // A loaded machine may answer the first start late enough for one retry: count from here.
        let starts = (c.counters().starts_sent, sim.stats().starts);
        let limit = if rate == 1 { 300 * MS } else { 200 * MS };
        while begin.elapsed() < limit {
            c.poll(Instant::now());
            sleep(Duration::from_micros(200));
        }
        let sent = sim.stats().records_sent - at_begin;
        let secs = begin.elapsed().as_secs_f64();
        let measured = sent as f64 / secs;
        eprintln!("{rate} Hz configured: {sent} records in {secs:.3} s = {measured:.0} /s");
        // Absolute deadlines: never faster than the rate, except the catch-up (at most 100
        // periods) after the simulator's thread was held up just before this window.
        assert!(sent as f64 <= f64::from(rate) * secs * 1.02 + 101.0, "{measured}");
        if rate == 1 {
            assert_eq!(sent, 0, "1 Hz: nothing within 300 ms of the first record");
            assert_eq!((c.counters().starts_sent, sim.stats().starts), starts, "not restarted");
            assert!(!c.health(Instant::now()).is_fault());
        } else {
            // A loaded machine slows the simulator's thread: only require that it streams.
            assert!(measured >= f64::from(rate) * 0.1, "{measured}");
        }
    }
}
