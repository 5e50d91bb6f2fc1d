//! CiA 402 master for cyclic synchronous torque, as a pure state machine:
//! `step(now, frames received since the last step) -> frames to send`, called once per control
//! period. No sockets, no clocks: `now` is the caller's.
//!
//! Start-up per node (docs/protocols.md, Start-up): NMT pre-operational, then over SDO: check
//! 0x1000 is a CiA 402 device, mode 10 → 0x6060, the CST PDO mapping (RPDO1, TPDO1, TPDO2,
//! type 1), other PDOs disabled, 0x1017 heartbeat time, 0x6007 abort connection option, 0x1016
//! sub 1 consumer heartbeat time (the master's node id and `consumer_timeout`), read 0x6076
//! rated torque; then NMT start. Every period after that: SYNC, then one RPDO1 per started node
//! (controlword from the power controller, target torque in ‰ of rated torque, saturated).
//! The RPDO1 sent after SYNC k takes effect at SYNC k+1 (one period of delay); TPDOs
//! answering SYNC k are decoded at the next step.
//!
//! The master's own heartbeat (0x700 + `master_node_id`, operational 0x05) goes out from
//! `step`, the first at the first step and then every `heartbeat_producer_ms` of `now` (at
//! the end of the step's frames). It is what the drives consume: a master that dies or
//! stalls stops it, and after `consumer_timeout` every drive applies 0x6007 (default quick
//! stop) on its own.
//!
//! Safety: any latched stop reason (drive fault: statusword or a device-class EMCY, see
//! [`emcy_is_fault`]; heartbeat loss; stale TPDO1; a refused non-finite torque; a failed
//! node; EMCY 0x8130 from a drive, which lost the master's heartbeat and stopped itself) or
//! `set_agent_safe(false)` sends quick stop (0x02, torque 0) — to every drive when
//! `stop_all_on_fault`. Torque other than 0 is sent
//! only to a drive seen in operation enabled with mode display 10.

use super::cob::{self, heartbeat_frame, sync_frame, NmtState};
use super::heartbeat::{HeartbeatMonitor, HeartbeatStatus};
use super::master_types::*;
use super::od;
use super::pdo::Rpdo1;
use super::power::{controlword, PowerController, PowerGoal, PowerState};
use super::sdo_client::SdoClient;
use crate::can::CanFrame;
use std::collections::{HashSet, VecDeque};
use std::time::Duration;

const MAX_EVENTS: usize = 1024;

pub(super) struct Node {
    pub(super) cfg: DriveConfig,
    pub(super) sdo: SdoClient,
    pub(super) power: PowerController,
    pub(super) hb: HeartbeatMonitor,
    pub(super) status: NodeStatus,
    pub(super) begun: bool,
    pub(super) start_deadline: Duration,
}

/// The master. See the module documentation.
pub struct Master {
    pub(super) cfg: MasterConfig,
    pub(super) nodes: Vec<Node>,
    /// Per robot on the bus ([`DriveConfig::robot`]): `false` while the runtime holds it safe.
    agent_safe: Vec<bool>,
    enable: bool,
    events: VecDeque<MasterEvent>,
    next_heartbeat: Option<Duration>,
    pub(super) counters: MasterCounters,
    /// The orderly end, once [`Master::end`] asked for it.
    pub(super) ending: Option<super::master_end::Ending>,
}

impl Master {
    /// A master for these drives; nothing is sent before the first `step`.
    pub fn new(cfg: MasterConfig) -> Result<Self, ConfigError> {
        if cfg.drives.is_empty() {
            return Err(ConfigError::NoDrives);
        }
        if !(0..=i16::MAX).contains(&cfg.torque_limit_permille) {
            return Err(ConfigError::BadTorqueLimit(cfg.torque_limit_permille));
        }
        let mut seen = HashSet::new();
        for d in &cfg.drives {
            if !cob::valid_node(d.node_id) {
                return Err(ConfigError::BadNodeId(d.node_id));
            }
            if !seen.insert(d.node_id) {
                return Err(ConfigError::DuplicateNodeId(d.node_id));
            }
            if d.counts_per_rev == 0 {
                return Err(ConfigError::ZeroCountsPerRev(d.node_id));
            }
            if d.rated_torque_mnm == Some(0) {
                return Err(ConfigError::BadRatedTorque(d.node_id));
            }
            if d.robot >= cfg.drives.len() {
                return Err(ConfigError::BadRobot { node: d.node_id, robot: d.robot });
            }
        }
        if cfg.heartbeat_producer_ms == 0 {
            return Err(ConfigError::ZeroHeartbeatPeriod);
        }
        if !cob::valid_node(cfg.master_node_id) {
            return Err(ConfigError::BadMasterNodeId(cfg.master_node_id));
        }
        if seen.contains(&cfg.master_node_id) {
            return Err(ConfigError::MasterNodeIdTaken(cfg.master_node_id));
        }
        if consumer_ms(&cfg).is_none() {
            return Err(ConfigError::BadConsumerTimeout(cfg.consumer_timeout));
        }
        if !(0..=3).contains(&cfg.abort_option) {
            return Err(ConfigError::BadAbortOption(cfg.abort_option));
        }
        let nodes = cfg.drives.iter().map(|d| Node::new(d.clone(), &cfg)).collect();
        let robots = cfg.drives.iter().map(|d| d.robot + 1).max().unwrap_or(1);
        Ok(Self {
            enable: cfg.auto_enable,
            cfg,
            nodes,
            agent_safe: vec![true; robots],
            events: VecDeque::with_capacity(MAX_EVENTS),
            next_heartbeat: None,
            counters: MasterCounters::default(),
            ending: None,
        })
    }

    /// One period: handle `rx`, return the frames to send (in order).
    pub fn step(&mut self, now: Duration, rx: &[CanFrame]) -> Vec<CanFrame> {
        let mut out = Vec::with_capacity(2 + 2 * self.nodes.len());
        self.step_into(now, rx, &mut out);
        out
    }

    /// `step` without allocating: frames to send are appended to `out`.
    pub fn step_into(&mut self, now: Duration, rx: &[CanFrame], out: &mut Vec<CanFrame>) {
        self.counters.steps += 1;
        for i in 0..self.nodes.len() {
            if !self.nodes[i].begun {
                self.begin(i, now, out);
            }
        }
        for f in rx {
            self.receive(now, f, out);
        }
        for i in 0..self.nodes.len() {
            self.supervise(i, now, out);
        }
        self.advance_end(now, out);
        self.cyclic(out);
        self.produce_heartbeat(now, out);
    }

    /// The master's heartbeat when due: on the grid of `heartbeat_producer_ms` from the first
    /// step, restarted from `now` after a gap of more than a period.
    fn produce_heartbeat(&mut self, now: Duration, out: &mut Vec<CanFrame>) {
        let due = *self.next_heartbeat.get_or_insert(now);
        if now < due {
            return;
        }
        let period = Duration::from_millis(self.cfg.heartbeat_producer_ms as u64);
        let next = due + period;
        self.next_heartbeat = Some(if next <= now { now + period } else { next });
        out.push(heartbeat_frame(self.cfg.master_node_id, NmtState::Operational));
        self.counters.heartbeats_sent += 1;
    }

    /// Handle frames that arrived after this period's `step`: the drives' answers to its SYNC,
    /// so that the feedback is this period's, not the last one's. Nothing cyclic is sent; an
    /// SDO follow-up, if any, and the fault reaction ([`Master::react`]) to a fault these
    /// frames revealed are appended to `out`.
    pub fn absorb(&mut self, now: Duration, rx: &[CanFrame], out: &mut Vec<CanFrame>) {
        for f in rx {
            self.receive(now, f, out);
        }
        // A fault seen in these answers is reacted to now, not at the next period.
        self.react(out);
    }

    /// Torque for drive `index` (order of `MasterConfig::drives`), N·m. A non-finite value is
    /// refused: the drive is quick-stopped until `reset_faults`.
    pub fn set_torque(&mut self, index: usize, nm: f64) {
        let Some(n) = self.nodes.get_mut(index) else { return };
        if nm.is_finite() {
            n.status.commanded_nm = nm;
        } else {
            n.status.commanded_nm = 0.0;
            if !n.status.stop.nan_torque {
                n.status.stop.nan_torque = true;
                let node = n.cfg.node_id;
                self.event(MasterEvent::TorqueRefused { node });
            }
        }
    }

    /// Torques for all drives, in order.
    pub fn set_torques(&mut self, nm: &[f64]) {
        for (i, t) in nm.iter().enumerate() {
            self.set_torque(i, *t);
        }
    }

    /// Whether the agent is safe; `false` quick-stops every drive until set `true` again.
    pub fn set_agent_safe(&mut self, safe: bool) {
        self.agent_safe.iter_mut().for_each(|s| *s = safe);
    }

    /// [`Master::set_agent_safe`] for the drives of one robot on the bus.
    pub fn set_robot_safe(&mut self, robot: usize, safe: bool) {
        if let Some(s) = self.agent_safe.get_mut(robot) {
            *s = safe;
        }
    }

    /// Which robot drive `index` belongs to.
    pub fn robot_of(&self, index: usize) -> usize {
        self.nodes.get(index).map_or(0, |n| n.cfg.robot)
    }

    /// Drive to operation enabled (`true`) or hold ready to switch on (`false`).
    pub fn enable(&mut self, on: bool) {
        self.enable = on;
    }

    /// Clear what can be cleared: refused torque, drive faults (with a fault-reset edge to
    /// drives in fault), stale PDOs, heartbeat loss once heartbeats are back. Failed nodes
    /// need `reconfigure`.
    pub fn reset_faults(&mut self) {
        for n in &mut self.nodes {
            let s = &mut n.status.stop;
            s.nan_torque = false;
            s.drive_fault = false;
            s.pdo_stale = false;
            if n.status.heartbeat != HeartbeatStatus::Lost {
                s.heartbeat_lost = false;
            }
            if n.status.feedback.state.is_some_and(PowerState::is_fault) {
                n.power.request_fault_reset();
            }
        }
    }

    /// Start node `index` over: NMT pre-operational and the whole SDO configuration.
    pub fn reconfigure(&mut self, index: usize) {
        if let Some(n) = self.nodes.get_mut(index) {
            *n = Node::new(n.cfg.clone(), &self.cfg);
        }
    }

    /// Status of drive `index`.
    pub fn node(&self, index: usize) -> Option<&NodeStatus> {
        self.nodes.get(index).map(|n| &n.status)
    }

    /// Status of every drive, in order.
    pub fn nodes(&self) -> impl Iterator<Item = &NodeStatus> {
        self.nodes.iter().map(|n| &n.status)
    }

    /// Index of the drive with this node id.
    pub fn index_of(&self, node_id: u8) -> Option<usize> {
        self.nodes.iter().position(|n| n.cfg.node_id == node_id)
    }

    /// Every drive operational and in operation enabled.
    pub fn all_enabled(&self) -> bool {
        self.nodes.iter().all(Node::enabled)
    }

    /// Every drive of robot `robot` operational and in operation enabled.
    pub fn robot_enabled(&self, robot: usize) -> bool {
        self.nodes.iter().filter(|n| n.cfg.robot == robot).all(Node::enabled)
    }

    /// Any drive being quick-stopped (or about to be).
    pub fn stopping(&self) -> bool {
        self.agent_safe.iter().any(|s| !s) || self.nodes.iter().any(|n| n.status.stop.any())
    }

    /// Counters (SDO requests summed over nodes).
    pub fn counters(&self) -> MasterCounters {
        let mut c = self.counters;
        c.sdo_requests = self.nodes.iter().map(|n| n.sdo.counters().requests_sent).sum();
        c
    }

    /// The oldest event not yet taken (no allocation: for the control loop).
    pub fn pop_event(&mut self) -> Option<MasterEvent> {
        self.events.pop_front()
    }

    /// Take the events since the last call.
    pub fn drain_events(&mut self) -> Vec<MasterEvent> {
        self.events.drain(..).collect()
    }

    pub(super) fn event(&mut self, e: MasterEvent) {
        if self.events.len() >= MAX_EVENTS {
            self.events.pop_front();
            self.counters.events_dropped += 1;
        }
        self.events.push_back(e);
    }

    pub(super) fn fail(&mut self, i: usize, failure: NodeFailure) {
        let n = &mut self.nodes[i];
        n.sdo.clear();
        n.status.phase = NodePhase::Failed(failure);
        n.status.stop.node_failed = true;
        let node = n.cfg.node_id;
        self.event(MasterEvent::Failed { node, failure });
    }

    fn supervise(&mut self, i: usize, now: Duration, out: &mut Vec<CanFrame>) {
        if let Some(done) = self.nodes[i].sdo.poll(now, out) {
            self.completed(i, now, done, out);
        }
        let n = &mut self.nodes[i];
        let node = n.cfg.node_id;
        let (status, newly_lost) = n.hb.check(now);
        n.status.heartbeat = status;
        if newly_lost {
            n.status.stop.heartbeat_lost = true;
            self.event(MasterEvent::HeartbeatLost { node, at: now });
        }
        let n = &mut self.nodes[i];
        match n.status.phase {
            NodePhase::Starting if now > n.start_deadline => self.fail(i, NodeFailure::StartTimeout),
            NodePhase::Operational => {
                let last = n.status.feedback.tpdo1_at.unwrap_or(now);
                if now.saturating_sub(last) > self.cfg.pdo_timeout && !n.status.stop.pdo_stale {
                    n.status.stop.pdo_stale = true;
                    self.event(MasterEvent::PdoStale { node, at: now });
                }
            }
            _ => {}
        }
    }

    fn cyclic(&mut self, out: &mut Vec<CanFrame>) {
        if !self.nodes.iter().any(Node::running) {
            return;
        }
        out.push(sync_frame());
        self.counters.syncs_sent += 1;
        for i in 0..self.nodes.len() {
            if self.nodes[i].running() {
                self.send_rpdo(i, out);
            }
        }
    }

    /// What drive `i` is driven to now.
    fn goal(&self, i: usize) -> PowerGoal {
        let n = &self.nodes[i];
        let robot = n.cfg.robot;
        let any_stop = self.nodes.iter().any(|m| m.cfg.robot == robot && m.status.stop.any());
        let safe = self.agent_safe.get(robot).copied().unwrap_or(true);
        let quick = !safe || n.status.stop.any() || (self.cfg.stop_all_on_fault && any_stop);
        if let Some(goal) = self.ending.as_ref().map(|e| e.goal()) {
            goal
        } else if quick {
            PowerGoal::QuickStop
        } else if self.enable {
            PowerGoal::Enable
        } else {
            PowerGoal::Shutdown
        }
    }

    fn send_rpdo(&mut self, i: usize, out: &mut Vec<CanFrame>) {
        let goal = self.goal(i);
        let limit = self.cfg.torque_limit_permille;
        let n = &mut self.nodes[i];
        let fb = &n.status.feedback;
        let cw = n.power.next(fb.state, goal);
        let torque_ok = goal == PowerGoal::Enable
            && cw == controlword::ENABLE_OPERATION
            && fb.state == Some(PowerState::OperationEnabled)
            && fb.mode_display == od::MODE_CST;
        let permille = if torque_ok { to_permille(n.status.commanded_nm, n.status.rated_torque_mnm, limit) } else { 0 };
        let asked = n.status.rated_torque_mnm.filter(|&r| r > 0).map_or(0.0, |r| (n.status.commanded_nm * 1e6 / r as f64).round());
        n.status.rpdos_saturated += u64::from(torque_ok && asked.abs() > f64::from(limit));
        out.push(Rpdo1 { controlword: cw, target_torque: permille }.to_frame(n.cfg.node_id));
        n.status.last_controlword = cw;
        n.status.last_target_permille = permille;
        self.counters.rpdos_sent += 1;
    }

    /// The fault reaction within the period: for every running drive that must now be
    /// quick-stopped but whose last RPDO1 (sent after this period's SYNC) still asked for
    /// something else, a quick-stop RPDO1 (torque 0) goes out at once. A synchronous RPDO
    /// takes effect at the next SYNC, so it replaces the one already sent: the torque of the
    /// period in which the fault was seen is never applied. Returns how many were sent.
    pub fn react(&mut self, out: &mut Vec<CanFrame>) -> usize {
        // The orderly end's quick stop is not a fault: its own RPDOs go out period by period.
        if self.ending.is_some() {
            return 0;
        }
        let mut sent = 0;
        for i in 0..self.nodes.len() {
            let n = &self.nodes[i];
            // Only an RPDO that could still apply torque is replaced: a drive already sent quick
            // stop, or a disable / fault controlword, is left to this period's cyclic one.
            let stale = n.status.last_target_permille != 0 || n.status.last_controlword == controlword::ENABLE_OPERATION;
            if n.running() && self.goal(i) == PowerGoal::QuickStop && stale {
                self.send_rpdo(i, out);
                self.counters.fault_reactions += 1;
                sent += 1;
            }
        }
        sent
    }
}

/// Whether an EMCY code means the drive faulted: any code but 0x0000 (error reset) and the
/// CANopen communication class 0x81xx / 0x82xx (CAN overrun, PDO length, …), which report a
/// protocol problem, not a drive fault; those are events only. Except 0x8130 (heartbeat
/// error): the drive lost the master's heartbeat and stopped itself (0x6007), and must not
/// be re-enabled before `reset_faults`. The statusword fault bit catches a fault whose EMCY
/// was lost.
pub fn emcy_is_fault(code: u16) -> bool {
    code == cob::emcy_code::HEARTBEAT || (code != 0 && !(0x8100..=0x82FF).contains(&code))
}

/// `consumer_timeout` in ms for 0x1016 (rounded up to a whole ms), when valid: 1..=65535,
/// longer than the producer period.
pub(super) fn consumer_ms(cfg: &MasterConfig) -> Option<u16> {
    let ms = cfg.consumer_timeout.as_nanos().div_ceil(1_000_000);
    u16::try_from(ms).ok().filter(|&ms| ms > cfg.heartbeat_producer_ms)
}

/// N·m → ‰ of rated torque (mN·m), rounded, saturated at ± `limit`; 0 when the rated torque
/// is unknown or the value not finite.
pub fn to_permille(nm: f64, rated_mnm: Option<u32>, limit: i16) -> i16 {
    match rated_mnm {
        Some(r) if r > 0 && nm.is_finite() => {
            let pm = (nm * 1e6 / r as f64).round();
            pm.clamp(-(limit as f64), limit as f64) as i16
        }
        _ => 0,
    }
}

impl Node {
    fn running(&self) -> bool {
        matches!(self.status.phase, NodePhase::Starting | NodePhase::Operational)
    }

    fn enabled(&self) -> bool {
        self.status.phase == NodePhase::Operational && self.status.feedback.state == Some(PowerState::OperationEnabled)
    }

    fn new(cfg: DriveConfig, m: &MasterConfig) -> Self {
        let status = NodeStatus {
            node_id: cfg.node_id,
            phase: NodePhase::Configuring,
            feedback: Feedback::default(),
            rated_torque_mnm: None,
            heartbeat: HeartbeatStatus::Idle,
            nmt_state: None,
            stop: StopFlags::default(),
            last_emcy: None,
            last_controlword: 0,
            last_target_permille: 0,
            rpdos_saturated: 0,
            commanded_nm: 0.0,
            watches_master: true,
            consumer_off: None,
            rated_torque_configured: false,
        };
        Self {
            sdo: SdoClient::new(cfg.node_id, m.sdo_timeout, m.sdo_retries),
            power: PowerController::new(),
            hb: HeartbeatMonitor::new(m.heartbeat_timeout),
            status,
            begun: false,
            start_deadline: Duration::ZERO,
            cfg,
        }
    }
}
