//! What the Net F/T loopback tests share: one calibration, a loopback simulator without the
//! TCP endpoints, a lenient client and a polling loop.
#![allow(dead_code)] // each test crate uses its own subset

use cohort_io::netft::{CountsPerUnit, NetFtClient, NetFtConfig, SimConfig, SimNetFt};
use std::thread::sleep;
use std::time::{Duration, Instant};

pub const MS: Duration = Duration::from_millis(1);

pub fn cal() -> CountsPerUnit {
    CountsPerUnit::si(1_000_000.0, 1_000_000.0).unwrap()
}

/// A loopback simulator without the web and READCALINFO servers, adjusted by `f`.
pub fn sim_with(f: impl FnOnce(&mut SimConfig)) -> SimNetFt {
    let mut c = SimConfig::loopback(cal());
    c.http_bind = None;
    c.calinfo_bind = None;
    f(&mut c);
    SimNetFt::start(c).unwrap()
}

/// A client with a lenient silence timeout, no spontaneous restarts and a large receive
/// buffer, so scheduling hiccups on a loaded machine cannot disturb the counts under test.
pub fn client_with(sim: &SimNetFt, f: impl FnOnce(&mut NetFtConfig)) -> NetFtClient {
    let mut c = NetFtConfig::new(sim.rdt_addr(), cal());
    c.silence_timeout = 500 * MS;
    c.start_retry = Duration::from_secs(5);
    c.recv_buffer_bytes = Some(4 << 20);
    f(&mut c);
    NetFtClient::new(c).unwrap()
}

/// Polls every 200 µs until `done` or `limit`; true if done.
pub fn pump(c: &mut NetFtClient, limit: Duration, mut done: impl FnMut(&NetFtClient) -> bool) -> bool {
    let begin = Instant::now();
    while begin.elapsed() < limit {
        c.poll(Instant::now());
        if done(c) {
            return true;
        }
        sleep(Duration::from_micros(200));
    }
    false
}
