//! An in-process CAN bus between one [`Master`] and simulated drives, stepped one control
//! period at a time with a virtual clock: the master steps first (SYNC + RPDOs), the drives
//! see those frames in the same period, and what the drives send reaches the master at the
//! next period. Frames can be injected either way, and every frame can be logged. The master
//! can also be left out of periods (a master process that died or stalled): the drives go on
//! alone, and what they send waits for the master's next period, as in a socket's buffer.
//! Pure: no threads, no sockets, no wall clock.

use super::master::Master;
use super::sim_drive::SimDrive;
use crate::can::CanFrame;
use std::time::Duration;

/// Which way a logged frame went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    ToDrives,
    ToMaster,
}

/// Master and drives on one simulated bus.
pub struct SimBus {
    pub master: Master,
    pub drives: Vec<SimDrive>,
    period: Duration,
    now: Duration,
    periods: u64,
    to_master: Vec<CanFrame>,
    inject_master: Vec<CanFrame>,
    inject_drives: Vec<CanFrame>,
    last_master_out: Vec<CanFrame>,
    log: Option<Vec<(Duration, Direction, CanFrame)>>,
}

impl SimBus {
    /// A bus stepped every `period`, starting at t = 0.
    pub fn new(master: Master, drives: Vec<SimDrive>, period: Duration) -> Self {
        Self {
            master,
            drives,
            period,
            now: Duration::ZERO,
            periods: 0,
            to_master: Vec::new(),
            inject_master: Vec::new(),
            inject_drives: Vec::new(),
            last_master_out: Vec::new(),
            log: None,
        }
    }

    /// Virtual time of the next period.
    pub fn now(&self) -> Duration {
        self.now
    }

    /// Periods run so far.
    pub fn periods(&self) -> u64 {
        self.periods
    }

    /// Keep every frame from now on.
    pub fn enable_log(&mut self) {
        self.log.get_or_insert_with(Vec::new);
    }

    /// Frames logged so far.
    pub fn log(&self) -> &[(Duration, Direction, CanFrame)] {
        self.log.as_deref().unwrap_or(&[])
    }

    /// Deliver `f` to the master at the next period.
    pub fn inject_to_master(&mut self, f: CanFrame) {
        self.inject_master.push(f);
    }

    /// Deliver `f` to the drives at the next period (after the master's frames).
    pub fn inject_to_drives(&mut self, f: CanFrame) {
        self.inject_drives.push(f);
    }

    /// What the master sent in the last period.
    pub fn last_master_frames(&self) -> &[CanFrame] {
        &self.last_master_out
    }

    /// Run one period.
    pub fn period(&mut self) {
        let now = self.now;
        let mut rx = std::mem::take(&mut self.to_master);
        rx.append(&mut self.inject_master);
        let mut out = std::mem::take(&mut self.last_master_out);
        out.clear();
        self.master.step_into(now, &rx, &mut out);
        let mut to_drives = out.clone();
        to_drives.append(&mut self.inject_drives);
        for d in &mut self.drives {
            d.step_into(now, &to_drives, &mut self.to_master);
        }
        if let Some(log) = &mut self.log {
            log.extend(rx.iter().map(|f| (now, Direction::ToMaster, *f)));
            log.extend(to_drives.iter().map(|f| (now, Direction::ToDrives, *f)));
        }
        self.last_master_out = out;
        self.now += self.period;
        self.periods += 1;
    }

    /// Run one period of the drives only: the master is not stepped (it died or stalls), so
    /// no SYNC, RPDO or master heartbeat goes out; injected frames still reach the drives.
    /// What the drives send is kept for the master's next period.
    pub fn period_without_master(&mut self) {
        let now = self.now;
        let to_drives = std::mem::take(&mut self.inject_drives);
        for d in &mut self.drives {
            d.step_into(now, &to_drives, &mut self.to_master);
        }
        if let Some(log) = &mut self.log {
            log.extend(to_drives.iter().map(|f| (now, Direction::ToDrives, *f)));
        }
        self.last_master_out.clear();
        self.now += self.period;
        self.periods += 1;
    }

    /// Run `n` periods of the drives only ([`SimBus::period_without_master`]).
    pub fn run_without_master(&mut self, n: usize) {
        for _ in 0..n {
            self.period_without_master();
        }
    }

    /// Frames the drives sent that the master has not been given yet (it gets them at its
    /// next period).
    pub fn pending_to_master(&self) -> &[CanFrame] {
        &self.to_master
    }

    /// Run `n` periods.
    pub fn run(&mut self, n: usize) {
        for _ in 0..n {
            self.period();
        }
    }

    /// Run until `done(self)` holds, at most `max` periods; returns the periods it took.
    pub fn run_until(&mut self, max: usize, mut done: impl FnMut(&SimBus) -> bool) -> Option<usize> {
        for k in 0..max {
            if done(self) {
                return Some(k);
            }
            self.period();
        }
        done(self).then_some(max)
    }
}
