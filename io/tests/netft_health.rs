//! Health decisions with instants passed in: deterministic, no sockets, no sleeping.

use cohort_io::netft::health::DEFAULT_SILENCE_TIMEOUT;
use cohort_io::netft::{FaultReason, Health, HealthMonitor};
use std::time::{Duration, Instant};

const MS: Duration = Duration::from_millis(1);
const US: Duration = Duration::from_micros(1);

#[test]
fn default_timeout_is_5_ms() {
    assert_eq!(DEFAULT_SILENCE_TIMEOUT, 5 * MS);
    assert_eq!(HealthMonitor::default().timeout(), 5 * MS);
}

#[test]
fn no_data_is_a_fault() {
    let m = HealthMonitor::default();
    assert_eq!(m.health(Instant::now()), Health::Fault(FaultReason::NoData));
}

#[test]
fn silence_faults_exactly_at_the_timeout() {
    let t0 = Instant::now();
    let mut m = HealthMonitor::new(5 * MS);
    m.on_record(t0, 0);
    assert_eq!(m.health(t0), Health::Ok);
    assert_eq!(m.health(t0 + 4 * MS + 999 * US), Health::Ok);
    assert_eq!(m.health(t0 + 5 * MS), Health::Fault(FaultReason::Silent { elapsed: 5 * MS }));
    assert_eq!(m.health(t0 + 80 * MS), Health::Fault(FaultReason::Silent { elapsed: 80 * MS }));
    // A record clears it.
    m.on_record(t0 + 80 * MS, 0);
    assert_eq!(m.health(t0 + 81 * MS), Health::Ok);
    // `now` before the record (clocks read in another order): not silent.
    assert_eq!(m.health(t0), Health::Ok);
    assert_eq!(m.last_record_at(), Some(t0 + 80 * MS));
}

#[test]
fn status_words_map_to_health() {
    let t0 = Instant::now();
    let mut m = HealthMonitor::new(5 * MS);
    let cases = [
        (0, Health::Ok),
        (0x8001_0000, Health::Warning),
        (0x0002_0000, Health::Fault(FaultReason::Saturated { status: 0x0002_0000 })),
        (0x8002_0000, Health::Fault(FaultReason::Saturated { status: 0x8002_0000 })),
        (0x8000_0004, Health::Fault(FaultReason::Status { status: 0x8000_0004 })),
        (0x0001_0000, Health::Fault(FaultReason::Status { status: 0x0001_0000 })),
    ];
    for (word, want) in cases {
        m.on_record(t0, word);
        assert_eq!(m.health(t0 + MS), want, "{word:#x}");
        // Silence dominates a stale status.
        assert_eq!(m.health(t0 + 6 * MS), Health::Fault(FaultReason::Silent { elapsed: 6 * MS }));
    }
    assert!(Health::Fault(FaultReason::NoData).is_fault() && !Health::Warning.is_fault() && !Health::Ok.is_fault());
}

#[test]
fn configurable_timeout_and_clear() {
    let t0 = Instant::now();
    let mut m = HealthMonitor::new(200 * US);
    m.on_record(t0, 0);
    assert_eq!(m.health(t0 + 199 * US), Health::Ok);
    assert!(m.health(t0 + 200 * US).is_fault());
    m.clear();
    assert_eq!(m.health(t0), Health::Fault(FaultReason::NoData));
}
