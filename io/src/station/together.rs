//! Several robots' stations stepped as one bus master would: every period, each station's
//! SYNC and RPDOs go out, so no robot's drives see a gap while another robot is brought up
//! or ended (one after another, the first robot's drives would wait out the others').

use super::devices::{Station, StationError};
use std::time::{Duration, Instant};

/// Brings every station up together, one period at a time; a station that is up keeps
/// exchanging zero-torque periods (its SYNC and heartbeat go on) until all are up. On a
/// failure: the index of the station and why.
pub fn bring_up_together(stations: &mut [&mut Station], period: Duration, timeout: Duration) -> Result<(), (usize, StationError)> {
    let begin = Instant::now();
    for s in stations.iter_mut() {
        s.begin_bring_up(begin);
    }
    let mut up = vec![false; stations.len()];
    loop {
        let now = Instant::now();
        for (i, s) in stations.iter_mut().enumerate() {
            if up[i] {
                s.keep_alive(now);
            } else {
                up[i] = s.bring_up_period(now, period, begin, timeout).map_err(|e| (i, e))?;
            }
        }
        if up.iter().all(|&u| u) {
            return Ok(());
        }
        std::thread::sleep((now + period).saturating_duration_since(Instant::now()));
    }
}

/// Ends every station together ([`Station::shut_down`]), one period at a time, until each
/// one's orderly end is over (bounded by the master's stage timeouts).
pub fn end_together(stations: &mut [&mut Station], period: Duration) {
    for s in stations.iter_mut() {
        s.begin_end();
    }
    let begin = Instant::now();
    let limit = crate::cia402::END_STAGE_TIMEOUT * 5;
    loop {
        let now = Instant::now();
        let mut all = true;
        for s in stations.iter_mut() {
            all &= s.end_period(now, period);
        }
        if all || begin.elapsed() > limit {
            break;
        }
        std::thread::sleep((now + period).saturating_duration_since(Instant::now()));
    }
    for s in stations.iter_mut() {
        s.finish_end();
    }
}
