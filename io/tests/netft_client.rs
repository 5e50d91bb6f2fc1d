//! The client against the simulated sensor on loopback: streaming, units, modes, draining,
//! ownership, stop/drop, tare and bias, latch reset, retries, wrong-source datagrams and a
//! closed port. Every loop is bounded; every address is 127.0.0.1.

mod common;

use cohort_io::netft::rdt::Record;
use cohort_io::netft::{
    CalibrationSource, CountsPerUnit, FaultReason, Faults, ForceUnit, Health, NetFtClient, NetFtConfig, SimConfig, SimNetFt, StreamMode,
    TorqueUnit,
};
use common::{cal, client_with, pump, sim_with, MS};
use std::net::{Ipv4Addr, UdpSocket};
use std::thread::sleep;
use std::time::{Duration, Instant};

fn wait(limit: Duration, mut done: impl FnMut() -> bool) -> bool {
    let begin = Instant::now();
    while begin.elapsed() < limit {
        if done() {
            return true;
        }
        sleep(Duration::from_micros(200));
    }
    false
}

/// Stop, wait for the simulator to stop (its last datagram is then in our socket), drain.
fn finish(c: &mut NetFtClient, sim: &SimNetFt) {
    c.stop().unwrap();
    assert!(wait(Duration::from_secs(1), || !sim.stats().streaming), "simulator did not stop");
    c.poll(Instant::now());
    c.poll(Instant::now());
}

fn close6(a: [f64; 6], b: [f64; 6], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn streams_forces_in_newtons() {
    let sim = sim_with(|_| {});
    let want = [1.5, -2.0, 10.25, 0.125, -0.5, 3.0];
    sim.set_force(want);
    let mut c = client_with(&sim, |_| {});
    let r = c.wait_for_data(Duration::from_secs(1)).unwrap();
    assert_eq!(r.wrench, want);
    assert_eq!(r.counts, [1_500_000, -2_000_000, 10_250_000, 125_000, -500_000, 3_000_000]);
    assert_eq!(c.health(r.received_at), Health::Ok);
    let next = [0.0, 0.0, -7.0, 0.0, 0.0, 0.0];
    sim.set_force(next);
    assert!(pump(&mut c, Duration::from_secs(1), |c| c.latest().unwrap().wrench == next));
    finish(&mut c, &sim);
    let n = c.counters();
    let s = sim.stats();
    assert_eq!(n.received, s.records_sent);
    assert_eq!(n.datagrams, s.datagrams_sent);
    assert_eq!((n.lost, n.duplicate, n.out_of_order, n.malformed, n.foreign), (0, 0, 0, 0, 0));
    assert_eq!((n.warnings, n.faults, n.resyncs, n.starts_sent), (0, 0, 0, 1));
    assert_eq!(c.latest().unwrap().rdt_sequence, s.last_sent_seq.unwrap());
    assert_eq!(c.sequence_baseline(), Some(1));
    assert!(c.latest().unwrap().ft_sequence > 0);
}

#[test]
fn non_si_calibration_read_from_the_sensor() {
    let sensor_cal = CountsPerUnit::new(1000.0, 2000.0, ForceUnit::Lbf, TorqueUnit::LbfInch).unwrap();
    let mut config = SimConfig::loopback(sensor_cal);
    config.calinfo_bind = None;
    let sim = SimNetFt::start(config).unwrap();
    let fetched = CalibrationSource::Http(sim.http_addr().unwrap()).resolve(Duration::from_millis(500)).unwrap();
    assert_eq!(fetched, sensor_cal);
    // 10 lbf and 5 lbf·in, in SI.
    let want = [44.482_216_152_605, 0.0, 0.0, 0.564_924_145_138_083_5, 0.0, 0.0];
    sim.set_force(want);
    let mut c = client_with(&sim, |c| c.calibration = fetched);
    let r = c.wait_for_data(Duration::from_secs(1)).unwrap();
    assert_eq!(r.counts[0], 10_000);
    assert_eq!(r.counts[3], 10_000);
    assert!(close6(r.wrench, want, 1e-9), "{:?}", r.wrench);
}

#[test]
fn buffered_and_multi_unit_modes() {
    let sim = sim_with(|c| c.buffered_records = 5);
    let mut c = client_with(&sim, |c| c.mode = StreamMode::Buffered);
    c.wait_for_data(Duration::from_secs(1)).unwrap();
    assert!(pump(&mut c, Duration::from_secs(1), |c| c.counters().received >= 100));
    finish(&mut c, &sim);
    let (n, s) = (c.counters(), sim.stats());
    assert_eq!(n.received, 5 * n.datagrams);
    assert_eq!((n.received, n.datagrams), (s.records_sent, s.datagrams_sent));
    assert_eq!((n.lost, n.duplicate, n.out_of_order, n.malformed), (0, 0, 0, 0));
    assert_eq!(c.latest().unwrap().rdt_sequence, s.last_sent_seq.unwrap());

    let mut m = client_with(&sim, |c| c.mode = StreamMode::MultiUnit);
    m.wait_for_data(Duration::from_secs(1)).unwrap();
    assert!(pump(&mut m, Duration::from_secs(1), |c| c.counters().received >= 20));
    assert_eq!(m.counters().received, m.counters().datagrams, "multi-unit streams one record per datagram");
}

#[test]
fn sample_count_limits_the_stream_and_is_not_restarted() {
    let sim = sim_with(|c| c.rate_hz = 2000);
    let mut c = client_with(&sim, |c| {
        c.sample_count = 25;
        c.start_retry = 20 * MS;
        c.silence_timeout = 5 * MS;
    });
    c.wait_for_data(Duration::from_secs(1)).unwrap();
    assert!(wait(Duration::from_secs(1), || !sim.stats().streaming));
    // 60 ms after the end: more than the retry interval, yet no new start.
    pump(&mut c, 60 * MS, |_| false);
    let n = c.counters();
    assert_eq!((n.received, n.starts_sent, n.lost), (25, 1, 0));
    assert_eq!(c.latest().unwrap().rdt_sequence, 25);
    assert_eq!(sim.stats().starts, 1);
    assert!(matches!(c.health(Instant::now()), Health::Fault(FaultReason::Silent { .. })));
}

#[test]
fn slow_consumer_gets_the_newest_record() {
    let sim = sim_with(|c| c.rate_hz = 2000);
    let mut c = client_with(&sim, |_| {});
    c.wait_for_data(Duration::from_secs(1)).unwrap();
    let before = c.counters().received;
    sleep(50 * MS); // a consumer far slower than the sensor
    let sent = sim.stats().last_sent_seq.unwrap();
    let r = c.poll(Instant::now()).expect("records were waiting");
    assert!(r.rdt_sequence >= sent, "got {} while {} had been sent", r.rdt_sequence, sent);
    let drained = c.counters().received - before;
    assert!(drained >= 50, "one poll drained only {drained} records");
    // Nothing stale is left queued: the next poll sees only records sent after that newest.
    let after = c.counters().received;
    if let Some(r2) = c.poll(Instant::now()) {
        assert!(u64::from(r2.rdt_sequence - r.rdt_sequence) == c.counters().received - after);
    }
    assert_eq!((c.counters().lost, c.counters().out_of_order), (0, 0));
}

#[test]
fn stop_and_drop_stop_the_stream() {
    let sim = sim_with(|_| {});
    let mut c = client_with(&sim, |_| {});
    c.wait_for_data(Duration::from_secs(1)).unwrap();
    assert!(c.is_streaming());
    c.stop().unwrap();
    assert!(!c.is_streaming());
    assert!(wait(Duration::from_secs(1), || !sim.stats().streaming));
    assert_eq!(sim.stats().stops, 1);
    {
        let mut d = client_with(&sim, |_| {});
        d.wait_for_data(Duration::from_secs(1)).unwrap();
    } // dropped while streaming
    assert!(wait(Duration::from_secs(1), || !sim.stats().streaming), "drop did not send stop");
    assert_eq!(sim.stats().stops, 2);
    // A client never started sends nothing on drop.
    drop(client_with(&sim, |_| {}));
    sleep(5 * MS);
    assert_eq!(sim.stats().requests, 4);
}

#[test]
fn the_last_start_owns_the_stream() {
    let sim = sim_with(|_| {});
    let mut a = client_with(&sim, |c| c.silence_timeout = 5 * MS);
    let mut b = client_with(&sim, |_| {});
    a.wait_for_data(Duration::from_secs(1)).unwrap();
    assert_eq!(sim.stats().owner, Some(a.local_addr().unwrap()));
    b.wait_for_data(Duration::from_secs(1)).unwrap();
    assert_eq!(sim.stats().owner, Some(b.local_addr().unwrap()));
    // A no longer receives: its health goes to a silence fault (A has no restart within 5 s).
    assert!(pump(&mut a, Duration::from_secs(1), |a| a.health(Instant::now()).is_fault()));
    let a_then = a.counters().received;
    pump(&mut b, 20 * MS, |_| false);
    a.poll(Instant::now());
    assert_eq!(a.counters().received, a_then);
    assert!(b.counters().received > 10);
}

#[test]
fn software_tare_and_sensor_bias() {
    let sim = sim_with(|_| {});
    let load = [3.0, -1.0, 20.0, 0.5, 0.25, -0.75];
    sim.set_force(load);
    let mut c = client_with(&sim, |_| {});
    c.wait_for_data(Duration::from_secs(1)).unwrap();
    c.tare(20);
    assert!(c.tare_pending());
    assert!(pump(&mut c, Duration::from_secs(1), |c| !c.tare_pending()));
    assert_eq!(c.bias(), load);
    assert_eq!(c.latest().unwrap().wrench, [0.0; 6], "the record completing the tare is tared");
    sim.set_force([3.0, -1.0, 25.0, 0.5, 0.25, -0.75]);
    assert!(pump(&mut c, Duration::from_secs(1), |c| c.latest().unwrap().wrench[2] == 5.0));
    assert_eq!(c.latest().unwrap().counts[2], 25_000_000, "counts stay raw");
    c.tare(0);
    assert_eq!(c.bias(), [0.0; 6]);
    // The sensor's own bias (0x0042): it subtracts the current load from its counts.
    c.send_bias().unwrap();
    assert!(pump(&mut c, Duration::from_secs(1), |c| c.latest().unwrap().counts == [0; 6]));
    assert_eq!(sim.stats().biases, 1);
    sim.set_force([3.0, -1.0, 26.0, 0.5, 0.25, -0.75]);
    assert!(pump(&mut c, Duration::from_secs(1), |c| c.latest().unwrap().wrench == [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]));
}

#[test]
fn latched_monitor_is_a_warning_until_reset() {
    let sim = sim_with(|_| {});
    let mut c = client_with(&sim, |_| {});
    c.wait_for_data(Duration::from_secs(1)).unwrap();
    sim.trip_monitor();
    assert!(pump(&mut c, Duration::from_secs(1), |c| c.health(Instant::now()) == Health::Warning));
    assert_eq!(c.latest().unwrap().status, 0x8001_0000);
    assert!(c.counters().warnings > 0);
    c.reset_latch().unwrap();
    assert!(pump(&mut c, Duration::from_secs(1), |c| c.health(Instant::now()) == Health::Ok));
    assert_eq!(sim.stats().latch_resets, 1);
    assert_eq!(c.counters().faults, 0);
}

#[test]
fn lost_starts_are_retried_until_data_flows() {
    let sim = sim_with(|c| c.faults = Faults { ignore_starts: 2, ..Faults::default() });
    let mut c = client_with(&sim, |c| c.start_retry = 20 * MS);
    let begin = Instant::now();
    c.wait_for_data(Duration::from_secs(1)).unwrap();
    let took = begin.elapsed();
    eprintln!("data after {took:?} with the first 2 starts lost (retry every 20 ms)");
    assert!(took >= 40 * MS, "{took:?}");
    assert_eq!(c.counters().starts_sent, 3);
    let s = sim.stats();
    assert_eq!((s.starts, s.starts_ignored), (3, 2));
    // Data flows: no further starts.
    pump(&mut c, 60 * MS, |_| false);
    assert_eq!(c.counters().starts_sent, 3);
}

#[test]
fn datagrams_from_other_addresses_are_ignored_and_counted() {
    let sim = sim_with(|_| {});
    sim.set_force([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let mut c = client_with(&sim, |_| {});
    let intruder = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    let to = c.local_addr().unwrap();
    let fake = Record { rdt_sequence: 1, status: 0, counts: [9_000_000; 6], ..Record::default() }.encode();
    // Before the sensor streams: well-formed records from elsewhere do not count as data.
    for _ in 0..10 {
        intruder.send_to(&fake, to).unwrap();
    }
    intruder.send_to(b"junk", to).unwrap();
    c.poll(Instant::now());
    assert_eq!(c.counters().foreign, 11);
    assert_eq!(c.counters().received, 0);
    assert!(c.latest().is_none());
    assert_eq!(c.health(Instant::now()), Health::Fault(FaultReason::NoData));
    // While streaming: still ignored, and the sequence accounting is untouched.
    c.wait_for_data(Duration::from_secs(1)).unwrap();
    for i in 0..20u32 {
        let r = Record { rdt_sequence: 0x8000_0000 + i, counts: [9_000_000; 6], ..Record::default() };
        intruder.send_to(&r.encode(), to).unwrap();
    }
    assert!(pump(&mut c, Duration::from_secs(1), |c| c.counters().foreign == 31));
    finish(&mut c, &sim);
    let n = c.counters();
    assert_eq!((n.foreign, n.lost, n.out_of_order, n.malformed), (31, 0, 0, 0));
    assert_eq!(n.received, sim.stats().records_sent);
    assert_eq!(c.latest().unwrap().wrench[0], 1.0);
}

#[test]
fn a_closed_port_does_not_crash_the_client() {
    // A port with nothing behind it: every start draws an ICMP port unreachable.
    let closed = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).unwrap().local_addr().unwrap();
    let mut c = NetFtClient::new(NetFtConfig::new(closed, cal())).unwrap();
    c.start(Instant::now()).unwrap();
    pump(&mut c, 100 * MS, |_| false);
    let n = c.counters();
    assert!(n.starts_sent >= 3, "{n:?}");
    assert_eq!(n.received, 0);
    assert_eq!(c.health(Instant::now()), Health::Fault(FaultReason::NoData));
    assert!(c.wait_for_data(10 * MS).is_err());
    eprintln!("closed port: {} starts, {} socket errors, no crash", n.starts_sent, n.socket_errors);

    // The sensor vanishes mid-stream.
    let sim = sim_with(|_| {});
    let mut c = client_with(&sim, |c| {
        c.silence_timeout = 5 * MS;
        c.start_retry = 10 * MS;
    });
    c.wait_for_data(Duration::from_secs(1)).unwrap();
    drop(sim);
    assert!(pump(&mut c, Duration::from_secs(1), |c| c.health(Instant::now()).is_fault()));
    let starts = c.counters().starts_sent;
    pump(&mut c, 50 * MS, |_| false);
    assert!(c.counters().starts_sent > starts, "restart attempts continue");
    assert!(matches!(c.health(Instant::now()), Health::Fault(FaultReason::Silent { .. })));
}

#[test]
fn restart_on_silence_can_be_switched_off() {
    let silence = cohort_io::netft::Silence { after_datagrams: 20, duration: 200 * MS };
    let sim = sim_with(|c| c.faults = Faults { silence: Some(silence), ..Faults::default() });
    let mut c = client_with(&sim, |c| {
        c.silence_timeout = 5 * MS;
        c.start_retry = 10 * MS;
        c.restart_on_silence = false;
    });
    c.wait_for_data(Duration::from_secs(1)).unwrap();
    assert!(pump(&mut c, Duration::from_secs(1), |c| sim.stats().silence_started_at.is_some() && c.health(Instant::now()).is_fault()));
    pump(&mut c, 60 * MS, |_| false);
    assert_eq!(c.counters().starts_sent, 1, "no restart while silent");
    assert!(matches!(c.health(Instant::now()), Health::Fault(FaultReason::Silent { .. })));
}
