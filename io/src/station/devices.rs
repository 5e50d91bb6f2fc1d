//! One CAN bus's devices, seen from the IO process: a CiA 402 master over a CAN transport for
//! every drive on the bus and, per robot on it, its drives' joint conventions and its wrist
//! Net F/T client. A bus carries one robot (the usual case: each robot its own bus) or
//! several; a robot's faults, and the runtime holding it safe, stop its own drives only. What
//! the joints and the force mean for the robot's kind is its codec's
//! ([`crate::robot::RobotCodec`]).

use super::config::{StationConfig, TransportConfig};
use super::slot::{answered, silent, Slot, SlotCounters, StationSample, MAX_JOINTS};
use super::wait::wait_readable;
use crate::can::{CanFrame, CanTransport, CannelloniUdp, SocketCanTransport, TransportCounters};
use crate::cia402::{Master, MasterCounters, MasterEvent, NodePhase};
use crate::netft::{Counters as NetFtCounters, NetFtClient};
use std::time::{Duration, Instant};

/// What the station counted for one robot (the master's and the transport's counters are the
/// bus's, shared by its robots).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StationCounters {
    pub periods: u64,
    /// Periods whose drive answers were not all in by the deadline, not counting drives
    /// already latched silent (their fault is reported once, not every period after).
    pub late_answers: u64,
    /// Periods without a new force record.
    pub force_missing: u64,
    pub master: MasterCounters,
    pub can: TransportCounters,
    pub netft: NetFtCounters,
}

/// The devices of one bus. See the module documentation.
pub struct Station {
    master: Master,
    transport: Box<dyn CanTransport + Send>,
    slots: Vec<Slot>,
    samples: Vec<StationSample>,
    answer_timeout: Duration,
    epoch: Instant,
    rx: Vec<CanFrame>,
    tx: Vec<CanFrame>,
    sync_at: Duration,
    strict: bool,
    /// Start-up is over: faults latch.
    armed: bool,
    /// `false` while the station runs a period of its own (not counted).
    counting: bool,
    /// Counters and strictness kept aside while the orderly end runs.
    saved: Option<(Vec<SlotCounters>, bool)>,
}

/// Why a bus's devices could not be opened or brought up.
#[derive(Debug, thiserror::Error)]
pub enum StationError {
    #[error("robot {robot}: {joints} joints need one drive each (at most {MAX_JOINTS}); got {drives} drives")]
    DriveCount { robot: usize, joints: usize, drives: usize },
    #[error("drives: {0}")]
    Master(crate::cia402::ConfigError),
    #[error("{interface}: {source}")]
    SocketCan { interface: String, source: crate::can::TransportError },
    #[error("cannelloni {local} → {remote}: {source}")]
    Cannelloni { local: std::net::SocketAddr, remote: std::net::SocketAddr, source: std::io::Error },
    #[error("Net F/T {sensor}: {source}")]
    NetFt { sensor: std::net::SocketAddr, source: std::io::Error },
    #[error("drives failed during start-up: {0}")]
    NodeFailed(String),
    #[error("devices not up within {timeout_s:.1} s ({states}; {force})")]
    NotUp { timeout_s: f64, states: String, force: &'static str },
}

/// Frames read per drain at most.
pub const MAX_FRAMES_PER_READ: usize = 256;

impl Station {
    /// Opens the transport and the sensor sockets; nothing is sent yet. The master's drives
    /// are the robots', robot by robot ([`crate::cia402::DriveConfig::robot`] 0, 1, …), each
    /// robot with one joint per drive.
    pub fn open(cfg: &StationConfig) -> Result<Station, StationError> {
        let mut slots = Vec::with_capacity(cfg.robots.len());
        let mut next = 0;
        for (robot, r) in cfg.robots.iter().enumerate() {
            let drives = cfg.master.drives[next..].iter().take_while(|d| d.robot == robot).count();
            if drives != r.joints.len() || drives == 0 || drives > MAX_JOINTS {
                return Err(StationError::DriveCount { robot, joints: r.joints.len(), drives });
            }
            let force = match &r.force {
                Some(f) => Some(NetFtClient::new(f.client).map_err(|source| StationError::NetFt { sensor: f.client.sensor, source })?),
                None => None,
            };
            slots.push(Slot::new(next..next + drives, r.joints.clone(), force, r.force.as_ref().map_or(0, |f| f.tare)));
            next += drives;
        }
        if next != cfg.master.drives.len() || slots.is_empty() {
            let robot = cfg.master.drives.get(next).map_or(slots.len(), |d| d.robot);
            return Err(StationError::DriveCount { robot, joints: 0, drives: cfg.master.drives.len() - next });
        }
        let master = Master::new(cfg.master.clone()).map_err(StationError::Master)?;
        let transport: Box<dyn CanTransport + Send> = match &cfg.transport {
            TransportConfig::SocketCan { interface } => Box::new(
                SocketCanTransport::open(interface).map_err(|source| StationError::SocketCan { interface: interface.clone(), source })?,
            ),
            TransportConfig::Cannelloni { local, remote } => {
                Box::new(CannelloniUdp::bind(*local, *remote).map_err(|source| StationError::Cannelloni {
                    local: *local,
                    remote: *remote,
                    source,
                })?)
            }
        };
        Ok(Station {
            master,
            transport,
            samples: vec![StationSample::default(); slots.len()],
            slots,
            answer_timeout: cfg.answer_timeout,
            epoch: Instant::now(),
            rx: Vec::with_capacity(MAX_FRAMES_PER_READ),
            tx: Vec::with_capacity(MAX_FRAMES_PER_READ),
            sync_at: Duration::ZERO,
            strict: false,
            armed: false,
            counting: true,
            saved: None,
        })
    }

    /// How many drives the bus carries.
    pub fn drives(&self) -> usize {
        self.master.nodes().count()
    }

    /// How many robots the bus carries.
    pub fn robots(&self) -> usize {
        self.slots.len()
    }

    /// Robot `robot` has a wrist force sensor (without one, its force reads zero).
    pub fn has_force(&self, robot: usize) -> bool {
        self.slots.get(robot).is_some_and(|s| s.force.is_some())
    }

    /// How many joints (drives) robot `robot` has.
    pub fn joints(&self, robot: usize) -> usize {
        self.slots.get(robot).map_or(0, |s| s.joints.len())
    }

    /// Configures and enables the drives and starts the force streams, one step per `period`,
    /// until all are up or `timeout` passes (then: why not). Several buses come up together
    /// with [`super::bring_up_together`].
    pub fn bring_up(&mut self, period: Duration, timeout: Duration) -> Result<(), StationError> {
        super::bring_up_together(&mut [self], period, timeout).map_err(|(_, e)| e)
    }

    /// Start-up begins at `now`: the force streams are asked for (and the tares).
    pub(super) fn begin_bring_up(&mut self, now: Instant) {
        for s in &mut self.slots {
            if let Some(c) = &mut s.force {
                let _ = c.start(now);
                if s.tare > 0 {
                    c.tare(s.tare);
                }
            }
        }
    }

    /// One start-up period at `now`: `Ok(true)` once every drive is enabled and answering and
    /// every force sensor streams; an error when a drive failed or `begin + timeout` passed.
    pub(super) fn bring_up_period(
        &mut self,
        now: Instant,
        period: Duration,
        begin: Instant,
        timeout: Duration,
    ) -> Result<bool, StationError> {
        for r in 0..self.slots.len() {
            self.command(r, None, true);
        }
        self.send(now);
        self.collect(now + period.min(self.answer_timeout));
        if self.slots.iter().all(|s| s.up(&self.master)) {
            // Periods count from here: start-up is not late, and faults latch from now on.
            for s in &mut self.slots {
                s.counters = SlotCounters::default();
            }
            self.armed = true;
            return Ok(true);
        }
        let failed: Vec<String> = self
            .master
            .nodes()
            .filter(|n| matches!(n.phase, NodePhase::Failed(_)))
            .map(|n| format!("node {}: {}", n.node_id, n.phase))
            .collect();
        if !failed.is_empty() {
            return Err(StationError::NodeFailed(failed.join("; ")));
        }
        if now.duration_since(begin) > timeout {
            let states: Vec<String> = self
                .master
                .nodes()
                .map(|n| {
                    let power = n.feedback.state.map_or("no statusword yet", crate::cia402::power_state_name);
                    format!("node {}: {}, {power}", n.node_id, n.phase)
                })
                .collect();
            let force_up = self.slots.iter().all(Slot::force_streaming);
            let force = if force_up { "force sensors streaming" } else { "no data from a force sensor" };
            return Err(StationError::NotUp { timeout_s: timeout.as_secs_f64(), states: states.join("; "), force });
        }
        Ok(false)
    }

    /// Robot `robot`'s command for the coming period: the joint torques to apply (`None`:
    /// zero), or `safe = false` to quick-stop its drives.
    pub fn command(&mut self, robot: usize, torques: Option<[f64; MAX_JOINTS]>, safe: bool) {
        if let Some(s) = self.slots.get_mut(robot) {
            s.torques = torques;
            s.safe = safe;
        }
    }

    /// Starts a period at `now` with the robots' commands: SYNC and the RPDOs. Frames that
    /// arrived since the last period are handled first (a fault they show is reacted to at
    /// once, before this SYNC).
    pub fn send(&mut self, now: Instant) {
        let t = now.saturating_duration_since(self.epoch);
        // Frames that came in before this SYNC answer an earlier one: stamped just before it,
        // so a late answer is never taken for this period's.
        self.drain();
        self.tx.clear();
        self.master.absorb(t.saturating_sub(Duration::from_nanos(1)), &self.rx, &mut self.tx);
        // Only then the new commands: a robot the runtime holds safe from this period is
        // stopped by this period's RPDOs (not a fault reaction).
        for (r, s) in self.slots.iter_mut().enumerate() {
            s.apply(&mut self.master, r, t);
        }
        self.sync_at = t;
        self.master.step_into(t, &[], &mut self.tx);
        self.transmit();
    }

    /// Reads what arrived, at most [`MAX_FRAMES_PER_READ`] frames (a flood cannot hold the
    /// loop; the rest wait for the next read).
    fn drain(&mut self) {
        self.rx.clear();
        while self.rx.len() < MAX_FRAMES_PER_READ {
            match self.transport.try_recv() {
                Ok(Some(f)) => self.rx.push(f),
                _ => break,
            }
        }
    }

    /// Between start-up and the first tick: one SYNC with zero torque and its answers, so
    /// the drives' and the master's supervision keep seeing traffic. Not counted as a period.
    pub fn keep_alive(&mut self, now: Instant) {
        for r in 0..self.slots.len() {
            self.command(r, None, true);
        }
        self.keep_alive_holding(now);
    }

    /// A period of the station's own when no tick came for a whole period (the scheduler
    /// stalled): SYNC, the commands as they are (held torques, which a drive applies anyway
    /// until a new RPDO, or quick stops), and the answers — so the drives' watch on the master
    /// never sees the scheduler's stall. Not counted as a period.
    pub fn keep_alive_holding(&mut self, now: Instant) {
        // Kept in each slot, not in a fresh list: this runs in the steady state (stalls).
        for s in &mut self.slots {
            s.parked = s.counters;
        }
        let strict = self.strict;
        self.strict = false;
        self.counting = false;
        self.send(now);
        self.collect(now + self.answer_timeout);
        self.counting = true;
        for s in &mut self.slots {
            s.counters = s.parked;
        }
        self.strict = strict;
    }

    /// In a strict run (hardware in the loop, lock-step) every period must bring every
    /// drive's answer and a new force record: one missing is a device fault, not a late one.
    pub fn set_strict(&mut self, strict: bool) {
        self.strict = strict;
    }

    fn transmit(&mut self) {
        for f in &self.tx {
            if self.transport.send(f).is_err() {
                break; // counted by the transport
            }
        }
        let _ = self.transport.flush();
    }

    /// Every drive that can still answer has answered (a failed node, or one whose PDOs or
    /// heartbeat are already lost, is not waited for).
    fn nothing_to_wait_for(&self) -> bool {
        self.master.nodes().all(|n| silent(n) || answered(n, self.sync_at))
    }

    /// Waits until every drive answered this period's SYNC, or `deadline` (at most the answer
    /// timeout after the SYNC), then reads the force sensors: each robot's sample of the
    /// period, in robot order.
    pub fn collect(&mut self, deadline: Instant) -> &[StationSample] {
        let deadline = deadline.min(self.epoch + self.sync_at + self.answer_timeout);
        loop {
            self.drain();
            let now = Instant::now().saturating_duration_since(self.epoch);
            self.tx.clear();
            self.master.absorb(now, &self.rx, &mut self.tx);
            if !self.tx.is_empty() {
                self.transmit();
            }
            if self.nothing_to_wait_for() {
                break;
            }
            let fd = self.transport.poll_fd();
            if self.transport.has_buffered() {
                continue;
            }
            match fd {
                Some(fd) => {
                    if !wait_readable(&[fd], deadline) && Instant::now() >= deadline {
                        break;
                    }
                }
                None if Instant::now() < deadline => std::thread::yield_now(),
                None => break,
            }
        }
        let mut newly_latched = false;
        for (i, s) in self.slots.iter_mut().enumerate() {
            let before = s.latched();
            self.samples[i] = s.read(&self.master, self.sync_at, self.strict, self.armed, self.counting);
            if !before && s.latched() {
                // A fault this station latched stops the robot within this period.
                self.master.set_robot_safe(i, false);
                newly_latched = true;
            }
        }
        if newly_latched {
            // Quick-stop RPDOs replace the ones already sent, before the next SYNC applies them.
            self.tx.clear();
            self.master.react(&mut self.tx);
            self.transmit();
        }
        &self.samples
    }

    /// Robot `robot`'s sample of the last [`collect`](Self::collect).
    pub fn sample(&self, robot: usize) -> StationSample {
        self.samples.get(robot).copied().unwrap_or_default()
    }

    /// How long [`collect`](Self::collect) waits for the drives after SYNC. A lock-step run
    /// waits as long as it takes (bounded), so a slow machine cannot make a reading stale.
    pub fn set_answer_timeout(&mut self, timeout: Duration) {
        self.answer_timeout = timeout;
    }

    /// The master, for status.
    pub fn master(&mut self) -> &mut Master {
        &mut self.master
    }

    /// The oldest master event not yet taken, with the robot whose drive it is about.
    pub fn pop_event(&mut self) -> Option<(usize, MasterEvent)> {
        let e = self.master.pop_event()?;
        let robot = self.master.index_of(e.node()).map_or(0, |i| self.master.robot_of(i));
        Some((robot, e))
    }

    /// Robot `robot`'s counters, with the bus's master and transport counters.
    pub fn counters(&self, robot: usize) -> StationCounters {
        let Some(s) = self.slots.get(robot) else { return StationCounters::default() };
        StationCounters {
            periods: s.counters.periods,
            late_answers: s.counters.late_answers,
            force_missing: s.counters.force_missing,
            master: self.master.counters(),
            can: self.transport.counters(),
            netft: s.force.as_ref().map(NetFtClient::counters).unwrap_or_default(),
        }
    }

    /// The orderly end ([`Master::end`]): quick stop, disable voltage, the drives' watch on
    /// the master switched off, NMT pre-operational — one step a `period`, SYNC and the
    /// master heartbeat going on until the drives confirmed it (bounded by the master's stage
    /// timeouts) — then the force streams are stopped. The periods of the end are not counted.
    /// Several buses end together with [`super::end_together`].
    pub fn shut_down(&mut self, period: Duration) {
        super::end_together(&mut [self], period);
    }

    pub(super) fn begin_end(&mut self) {
        self.saved = Some((self.slots.iter().map(|s| s.counters).collect(), self.strict));
        self.strict = false;
        self.master.end();
    }

    /// One period of the end at `now`; true once it is over.
    pub(super) fn end_period(&mut self, now: Instant, period: Duration) -> bool {
        if !self.master.ended() {
            for r in 0..self.slots.len() {
                self.command(r, None, false);
            }
            self.send(now);
            self.collect(now + period.min(self.answer_timeout));
        }
        self.master.ended()
    }

    pub(super) fn finish_end(&mut self) {
        if let Some((counters, strict)) = self.saved.take() {
            for (s, c) in self.slots.iter_mut().zip(counters) {
                s.counters = c;
            }
            self.strict = strict;
        }
        for s in &mut self.slots {
            if let Some(c) = &mut s.force {
                let _ = c.stop();
            }
        }
    }

    /// Robot `robot`'s drives' state as last seen: node id, power state, NMT state, phase
    /// (after [`shut_down`](Self::shut_down): how each drive was left).
    pub fn drive_states(&self, robot: usize) -> Vec<DriveEnd> {
        let Some(s) = self.slots.get(robot) else { return Vec::new() };
        self.master
            .nodes()
            .skip(s.drives.start)
            .take(s.drives.len())
            .map(|n| DriveEnd {
                node: n.node_id,
                power: n.feedback.state,
                nmt: n.nmt_state,
                phase: n.phase,
                watches_master: n.watches_master,
                consumer_off: n.consumer_off,
                rpdos_saturated: n.rpdos_saturated,
            })
            .collect()
    }
}

/// How a drive was left at the end of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveEnd {
    pub node: u8,
    pub power: Option<crate::cia402::PowerState>,
    pub nmt: Option<crate::cia402::cob::NmtState>,
    pub phase: NodePhase,
    /// The drive watched the master's heartbeat during the run (it has 0x1016).
    pub watches_master: bool,
    /// The end's 0x1016:01 = 0 was acknowledged (`None`: not sent).
    pub consumer_off: Option<bool>,
    /// RPDOs whose torque was saturated at the torque limit during the run.
    pub rpdos_saturated: u64,
}
