//! The master's contract as a drive sees it on the wire: from the first NMT start to the
//! NMT command that ends the run, how long the bus went without SYNC and without the
//! master's heartbeat. Fed with every frame a drive receives and its arrival time (kernel
//! timestamps, in practice); pure.

use super::cob::{classify, parse_nmt, Cob, NmtCommand};
use crate::can::CanFrame;

/// What the tap saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WireReport {
    /// Arrival of the first NMT start, and of the NMT command that ended the run (pre-operational,
    /// stop or reset after the start), ns.
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    /// SYNC frames and master heartbeats between the two.
    pub syncs: u64,
    pub heartbeats: u64,
    /// Longest time without SYNC, and without a master heartbeat, between the two (ns).
    pub sync_gap_max_ns: u64,
    pub heartbeat_gap_max_ns: u64,
    /// Where each longest gap ended, ns after the start.
    pub sync_gap_at_ns: u64,
    pub heartbeat_gap_at_ns: u64,
    /// Frames without a timestamp (not measured).
    pub unstamped: u64,
}

/// See the module documentation. `drives`: the node ids on this side of the bus; a
/// heartbeat from any other node is the master's.
#[derive(Debug, Clone, Default)]
pub struct WireMonitor {
    drives: Vec<u8>,
    /// Drives sent an NMT command other than start since the first start.
    released: Vec<u8>,
    last_sync: Option<u64>,
    last_heartbeat: Option<u64>,
    report: WireReport,
}

impl WireMonitor {
    pub fn new(drives: &[u8]) -> Self {
        Self { drives: drives.to_vec(), ..Self::default() }
    }

    fn measuring(&self) -> bool {
        self.report.start_ns.is_some() && self.report.end_ns.is_none()
    }

    /// A frame from the master arrived at `t_ns` (`None`: no timestamp).
    pub fn on_frame(&mut self, t_ns: Option<u64>, f: &CanFrame) {
        let Some(t) = t_ns else {
            self.report.unstamped += 1;
            return;
        };
        let Some(id) = f.std_id() else { return };
        match classify(id) {
            Cob::Nmt => {
                let Some((cmd, node)) = parse_nmt(f.data()) else { return };
                if node != 0 && !self.drives.contains(&node) {
                    return;
                }
                match cmd {
                    NmtCommand::Start if self.report.start_ns.is_none() => {
                        self.report.start_ns = Some(t);
                        self.last_sync = Some(t);
                        self.last_heartbeat = Some(t);
                    }
                    NmtCommand::Start => {}
                    // The end: every drive told to leave operational (one command to all, or
                    // one each); a single drive re-configured during the run is not the end.
                    _ if self.measuring() => {
                        if node == 0 {
                            self.released = self.drives.clone();
                        } else if !self.released.contains(&node) {
                            self.released.push(node);
                        }
                        if self.drives.iter().all(|d| self.released.contains(d)) {
                            self.gaps_until(t);
                            self.report.end_ns = Some(t);
                        }
                    }
                    _ => {}
                }
            }
            Cob::Sync if self.measuring() => {
                self.sync_gap(t);
                self.last_sync = Some(t);
                self.report.syncs += 1;
            }
            Cob::Heartbeat(n) if self.measuring() && !self.drives.contains(&n) => {
                self.heartbeat_gap(t);
                self.last_heartbeat = Some(t);
                self.report.heartbeats += 1;
            }
            _ => {}
        }
    }

    fn sync_gap(&mut self, t: u64) {
        let (gap, start) = (t.saturating_sub(self.last_sync.unwrap_or(t)), self.report.start_ns.unwrap_or(t));
        if gap > self.report.sync_gap_max_ns {
            self.report.sync_gap_max_ns = gap;
            self.report.sync_gap_at_ns = t.saturating_sub(start);
        }
    }

    fn heartbeat_gap(&mut self, t: u64) {
        let (gap, start) = (t.saturating_sub(self.last_heartbeat.unwrap_or(t)), self.report.start_ns.unwrap_or(t));
        if gap > self.report.heartbeat_gap_max_ns {
            self.report.heartbeat_gap_max_ns = gap;
            self.report.heartbeat_gap_at_ns = t.saturating_sub(start);
        }
    }

    /// The gaps up to `t` count too (a master that went silent before the end).
    fn gaps_until(&mut self, t: u64) {
        self.sync_gap(t);
        self.heartbeat_gap(t);
    }

    /// What was seen; a run that has not ended yet is measured up to `now_ns`.
    pub fn report(&self, now_ns: u64) -> WireReport {
        let mut m = self.clone();
        if m.measuring() {
            m.gaps_until(now_ns);
        }
        m.report
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cia402::cob::{heartbeat_frame, nmt_frame, sync_frame, NmtState};

    #[test]
    fn gaps_are_measured_from_the_start_to_the_end_only() {
        let ms = 1_000_000u64;
        let mut w = WireMonitor::new(&[1, 2]);
        // Before the start nothing counts, however long the silence.
        w.on_frame(Some(0), &sync_frame());
        w.on_frame(Some(500 * ms), &nmt_frame(NmtCommand::Start, 1));
        for k in 1..=100u64 {
            // One SYNC a ms, with one gap of 7 ms before the 50th.
            let t = 500 * ms + (k * ms) + if k >= 50 { 6 * ms } else { 0 };
            w.on_frame(Some(t), &sync_frame());
            if k % 10 == 0 {
                w.on_frame(Some(t), &heartbeat_frame(127, NmtState::Operational));
            }
            // The drives' own heartbeats are not the master's.
            w.on_frame(Some(t), &heartbeat_frame(2, NmtState::Operational));
        }
        // Node 1 alone is not the end; node 2 too is.
        w.on_frame(Some(619 * ms), &nmt_frame(NmtCommand::PreOperational, 1));
        assert_eq!(w.report(619 * ms).end_ns, None);
        w.on_frame(Some(620 * ms), &nmt_frame(NmtCommand::PreOperational, 2));
        // After the end nothing counts either.
        w.on_frame(Some(900 * ms), &sync_frame());
        let r = w.report(1000 * ms);
        assert_eq!((r.start_ns, r.end_ns, r.syncs, r.heartbeats), (Some(500 * ms), Some(620 * ms), 100, 10));
        assert_eq!((r.sync_gap_max_ns, r.sync_gap_at_ns), (14 * ms, 120 * ms), "the last SYNC at 606 ms to the end at 620 ms");
        assert_eq!(
            (r.heartbeat_gap_max_ns, r.heartbeat_gap_at_ns),
            (16 * ms, 56 * ms),
            "heartbeats every 10 ms, one of them 16 ms after the last (the 7 ms gap)"
        );
    }
}
