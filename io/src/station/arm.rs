//! One robot's devices, seen from the IO process: a CiA 402 master over a CAN transport and a
//! Net F/T client, with the joint and sensor conventions that make their readings the plant's.

use super::config::{ArmStationConfig, TransportConfig};
use super::mapping::{JointMap, SensorMount};
use super::wait::wait_readable;
use super::{FAULT_DRIVE, FAULT_FORCE, FAULT_HEARTBEAT, FAULT_NOT_ENABLED, FAULT_PDO, FAULT_TORQUE};
use crate::can::{CanFrame, CanTransport, CannelloniUdp, SocketCanTransport, TransportCounters};
use crate::cia402::{Master, MasterCounters, NodePhase};
use crate::netft::{Counters as NetFtCounters, NetFtClient};
use nalgebra::Vector2;
use std::time::{Duration, Instant};

/// Joint state and contact force at one period, in the model's conventions.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmSample {
    pub q: [f64; 2],
    pub qd: [f64; 2],
    /// World-frame force of the environment on the end effector, N.
    pub force: [f64; 2],
    /// Every drive answered this period's SYNC before the deadline.
    pub drives_fresh: bool,
    /// A force record arrived this period.
    pub force_fresh: bool,
    /// `FAULT_*` flags; any of them and the drives are being quick-stopped.
    pub faults: u32,
    /// Every drive is in operation enabled (torque is applied).
    pub enabled: bool,
}

/// What the station counted.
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

/// The devices of one robot. See the module documentation.
pub struct ArmStation {
    master: Master,
    transport: Box<dyn CanTransport + Send>,
    force: Option<(NetFtClient, SensorMount)>,
    tare: u32,
    joints: Vec<JointMap>,
    answer_timeout: Duration,
    epoch: Instant,
    rx: Vec<CanFrame>,
    tx: Vec<CanFrame>,
    sync_at: Duration,
    last: ArmSample,
    counters: StationCounters,
    strict: bool,
    /// Latched: the force sensor faulted (silent, fault status, or a missing record when
    /// strict); the drives stay stopped for the rest of the run.
    force_fault: bool,
    /// Latched: a strict run missed a drive's answer.
    answer_fault: bool,
    /// Start-up is over: faults latch.
    armed: bool,
    /// The agent's robot may be enabled (it is not held safe), and since when it may again
    /// (after being held safe): until [`REENABLE_GRACE`] later, drives still on their way
    /// back to operation enabled are not a fault.
    wants_enabled: bool,
    enable_from: Duration,
    syncs_since_enable: u32,
    /// Counters and strictness kept aside while the orderly end runs.
    saved: Option<(StationCounters, bool)>,
}

/// How long drives may take to come back to operation enabled from a quick stop the runtime
/// asked for: four CiA 402 transitions of a few SYNC periods each — at least this long, and at
/// least [`REENABLE_SYNCS`] SYNC periods (slow loops, drives with brake-release delays).
pub const REENABLE_GRACE: Duration = Duration::from_millis(100);
pub const REENABLE_SYNCS: u32 = 32;

/// Why a robot's devices could not be opened or brought up.
#[derive(Debug, thiserror::Error)]
pub enum StationError {
    #[error("an arm needs 2 drives, one per joint; got {0}")]
    DriveCount(usize),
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

impl ArmStation {
    /// Opens the transport and the sensor socket; nothing is sent yet.
    pub fn open(cfg: &ArmStationConfig) -> Result<ArmStation, StationError> {
        if cfg.drives.joints.len() != 2 || cfg.drives.master.drives.len() != 2 {
            return Err(StationError::DriveCount(cfg.drives.master.drives.len()));
        }
        let master = Master::new(cfg.drives.master.clone()).map_err(StationError::Master)?;
        let transport: Box<dyn CanTransport + Send> = match &cfg.drives.transport {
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
        let force = match &cfg.force {
            Some(f) => {
                Some((NetFtClient::new(f.client).map_err(|source| StationError::NetFt { sensor: f.client.sensor, source })?, f.mount))
            }
            None => None,
        };
        Ok(ArmStation {
            master,
            transport,
            force,
            tare: cfg.force.as_ref().map_or(0, |f| f.tare),
            joints: cfg.drives.joints.clone(),
            answer_timeout: cfg.answer_timeout,
            epoch: Instant::now(),
            rx: Vec::with_capacity(MAX_FRAMES_PER_READ),
            tx: Vec::with_capacity(MAX_FRAMES_PER_READ),
            sync_at: Duration::ZERO,
            last: ArmSample::default(),
            counters: StationCounters::default(),
            strict: false,
            force_fault: false,
            answer_fault: false,
            armed: false,
            wants_enabled: true,
            enable_from: Duration::ZERO,
            syncs_since_enable: 0,
            saved: None,
        })
    }

    /// Configures and enables the drives and starts the force stream, one step per `period`,
    /// until all are up or `timeout` passes (then: why not). Several robots come up together
    /// with [`super::bring_up_together`].
    pub fn bring_up(&mut self, period: Duration, timeout: Duration) -> Result<(), StationError> {
        super::bring_up_together(&mut [self], period, timeout).map_err(|(_, e)| e)
    }

    /// Start-up begins at `now`: the force stream is asked for (and the tare).
    pub(super) fn begin_bring_up(&mut self, now: Instant) {
        if let Some((c, _)) = &mut self.force {
            let _ = c.start(now);
            if self.tare > 0 {
                c.tare(self.tare);
            }
        }
    }

    /// One start-up period at `now`: `Ok(true)` once every drive is enabled and answering and
    /// the force sensor streams; an error when a drive failed or `begin + timeout` passed.
    pub(super) fn bring_up_period(
        &mut self,
        now: Instant,
        period: Duration,
        begin: Instant,
        timeout: Duration,
    ) -> Result<bool, StationError> {
        self.send(now, None, true);
        let sample = self.collect(now + period.min(self.answer_timeout));
        let force_up = self.force.as_ref().is_none_or(|(c, _)| c.latest().is_some() && !c.tare_pending());
        if self.master.all_enabled() && sample.drives_fresh && force_up {
            // Periods count from here: start-up is not late, and faults latch from now on.
            self.counters = StationCounters::default();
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
            let force = if force_up { "force sensor streaming" } else { "no data from the force sensor" };
            return Err(StationError::NotUp { timeout_s: timeout.as_secs_f64(), states: states.join("; "), force });
        }
        Ok(false)
    }

    /// Starts a period at `now`: the joint torques to apply (`None`: zero), or `safe = false`
    /// to quick-stop every drive. Frames that arrived since the last period are handled first.
    pub fn send(&mut self, now: Instant, torques: Option<[f64; 2]>, safe: bool) {
        let t = now.saturating_duration_since(self.epoch);
        if safe && !self.wants_enabled {
            self.enable_from = t;
            self.syncs_since_enable = 0;
        }
        self.syncs_since_enable = self.syncs_since_enable.saturating_add(1);
        self.wants_enabled = safe;
        // A device fault this station latched (the force sensor, a missed answer in a strict
        // run) stops the drives as the master's own faults do.
        self.master.set_agent_safe(safe && !self.force_fault && !self.answer_fault);
        let tau = torques.unwrap_or([0.0; 2]);
        for (i, m) in self.joints.iter().enumerate() {
            self.master.set_torque(i, m.motor_torque(tau[i]));
        }
        // Frames that came in before this SYNC answer an earlier one: stamped just before it,
        // so a late answer is never taken for this period's.
        self.drain();
        self.tx.clear();
        self.master.absorb(t.saturating_sub(Duration::from_nanos(1)), &self.rx, &mut self.tx);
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
        self.keep_alive_holding(now, None, true);
    }

    /// A period of the station's own when no tick came for a whole period (the scheduler
    /// stalled): SYNC, the held `torques` (what a drive applies anyway until a new RPDO) or a
    /// quick stop (`safe = false`), and the answers — so the drives' watch on the master never
    /// sees the scheduler's stall. Not counted as a period.
    pub fn keep_alive_holding(&mut self, now: Instant, torques: Option<[f64; 2]>, safe: bool) {
        let (counters, strict) = (self.counters, self.strict);
        self.strict = false;
        self.send(now, torques, safe);
        let _ = self.collect(now + self.answer_timeout);
        self.counters = counters;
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

    fn node_answered(&self, n: &crate::cia402::NodeStatus) -> bool {
        n.phase == NodePhase::Operational
            && n.feedback.tpdo1_at.is_some_and(|a| a >= self.sync_at)
            && n.feedback.tpdo2_at.is_some_and(|a| a >= self.sync_at)
    }

    fn answered(&self) -> bool {
        self.master.nodes().all(|n| self.node_answered(n))
    }

    /// Every drive that can still answer has answered (a failed node, or one whose PDOs or
    /// heartbeat are already lost, is not waited for).
    fn nothing_to_wait_for(&self) -> bool {
        self.master.nodes().all(|n| {
            let gone = n.phase != NodePhase::Operational || n.stop.pdo_stale || n.stop.heartbeat_lost || n.stop.node_failed;
            gone || self.node_answered(n)
        })
    }

    /// Waits until every drive answered this period's SYNC, or `deadline` (at most the answer
    /// timeout after the SYNC), then reads the force sensor and returns the period's sample.
    pub fn collect(&mut self, deadline: Instant) -> ArmSample {
        let deadline = deadline.min(self.epoch + self.sync_at + self.answer_timeout);
        self.counters.periods += 1;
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
        self.sample()
    }

    fn sample(&mut self) -> ArmSample {
        let latched_before = self.force_fault || self.answer_fault;
        let s = self.read_sample();
        if !latched_before && (self.force_fault || self.answer_fault) {
            // A fault this station latched stops the drives within this period: quick-stop
            // RPDOs replace the ones already sent, before the next SYNC applies them.
            self.master.set_agent_safe(false);
            self.tx.clear();
            self.master.react(&mut self.tx);
            self.transmit();
        }
        s
    }

    fn read_sample(&mut self) -> ArmSample {
        let fresh = self.answered();
        // A drive already known silent (PDOs stale, heartbeat lost, failed: latched, its
        // drives stopped) is not late every period after: only the ones expected to answer.
        let expected_answered = self.master.nodes().all(|n| {
            let silent = n.stop.pdo_stale || n.stop.heartbeat_lost || n.stop.node_failed || n.phase != NodePhase::Operational;
            silent || self.node_answered(n)
        });
        if !expected_answered && !self.answer_fault {
            self.counters.late_answers += 1;
        }
        if !fresh && self.strict && self.armed {
            self.answer_fault = true;
        }
        let mut s = ArmSample { drives_fresh: fresh, force: self.last.force, ..ArmSample::default() };
        for (i, n) in self.master.nodes().enumerate() {
            let (q, qd) = self.joints[i].joint(n.feedback.position_rad, n.feedback.velocity_rad_s);
            s.q[i] = q;
            s.qd[i] = qd;
            let st = n.stop;
            if st.drive_fault || st.node_failed {
                s.faults |= FAULT_DRIVE;
            }
            if st.heartbeat_lost {
                s.faults |= FAULT_HEARTBEAT;
            }
            if st.pdo_stale {
                s.faults |= FAULT_PDO;
            }
            if st.nan_torque {
                s.faults |= FAULT_TORQUE;
            }
        }
        // Drives the runtime holds stopped (the agent is out), or that are coming back from
        // such a stop, are not enabled by design: not a device fault; stopped by a fault this
        // station latched, they are.
        s.enabled = self.master.all_enabled();
        let coming_back = self.sync_at.saturating_sub(self.enable_from) <= REENABLE_GRACE || self.syncs_since_enable <= REENABLE_SYNCS;
        let by_design = !self.wants_enabled || coming_back;
        if !self.master.all_enabled() && (!by_design || self.force_fault || self.answer_fault) {
            s.faults |= FAULT_NOT_ENABLED;
        }
        if let Some((client, mount)) = &mut self.force {
            let now = Instant::now();
            match client.poll(now) {
                Some(r) => {
                    s.force_fresh = true;
                    let f = mount.to_world(s.q[0] + s.q[1], Vector2::new(r.wrench[0], r.wrench[1]));
                    s.force = [f.x, f.y];
                }
                None => {
                    self.counters.force_missing += 1;
                    if self.strict && self.armed {
                        self.force_fault = true;
                    }
                }
            }
            if client.health(now).is_fault() && self.armed {
                self.force_fault = true;
            }
        }
        if self.force_fault {
            s.faults |= FAULT_FORCE;
        }
        if self.answer_fault {
            s.faults |= FAULT_PDO;
        }
        self.last = s;
        s
    }

    /// How long [`collect`](Self::collect) waits for the drives after SYNC. A lock-step run
    /// waits as long as it takes (bounded), so a slow machine cannot make a reading stale.
    pub fn set_answer_timeout(&mut self, timeout: Duration) {
        self.answer_timeout = timeout;
    }

    /// The master, for status and events.
    pub fn master(&mut self) -> &mut Master {
        &mut self.master
    }

    pub fn counters(&self) -> StationCounters {
        StationCounters {
            master: self.master.counters(),
            can: self.transport.counters(),
            netft: self.force.as_ref().map(|(c, _)| c.counters()).unwrap_or_default(),
            ..self.counters
        }
    }

    /// The orderly end ([`Master::end`]): quick stop, disable voltage, the drives' watch on
    /// the master switched off, NMT pre-operational — one step a `period`, SYNC and the
    /// master heartbeat going on until the drives confirmed it (bounded by the master's stage
    /// timeouts) — then the force stream is stopped. The periods of the end are not counted.
    /// Several robots end together with [`super::end_together`].
    pub fn shut_down(&mut self, period: Duration) {
        super::end_together(&mut [self], period);
    }

    pub(super) fn begin_end(&mut self) {
        self.saved = Some((self.counters, self.strict));
        self.strict = false;
        self.master.end();
    }

    /// One period of the end at `now`; true once it is over.
    pub(super) fn end_period(&mut self, now: Instant, period: Duration) -> bool {
        if !self.master.ended() {
            self.send(now, None, false);
            let _ = self.collect(now + period.min(self.answer_timeout));
        }
        self.master.ended()
    }

    pub(super) fn finish_end(&mut self) {
        if let Some((counters, strict)) = self.saved.take() {
            self.counters = counters;
            self.strict = strict;
        }
        if let Some((c, _)) = &mut self.force {
            let _ = c.stop();
        }
    }

    /// Each drive's state as last seen: node id, power state, NMT state, phase (after
    /// [`shut_down`](Self::shut_down): how each drive was left).
    pub fn drive_states(&self) -> Vec<DriveEnd> {
        self.master
            .nodes()
            .map(|n| DriveEnd {
                node: n.node_id,
                power: n.feedback.state,
                nmt: n.nmt_state,
                phase: n.phase,
                watches_master: n.watches_master,
                consumer_off: n.consumer_off,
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
}
