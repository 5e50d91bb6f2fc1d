//! A simulated CiA 402 drive that speaks the same frames as a real one, as a pure state
//! machine: `step(now, frames seen on the bus) -> frames it sends`.
//!
//! It has an object dictionary with an SDO expedited server ([`super::sim_od`]), NMT
//! (boot-up message, pre-operational, operational, stopped, both resets), the device power
//! state machine, synchronous PDOs (an RPDO is buffered and takes effect at the next SYNC:
//! one period of delay; TPDOs are sent on SYNC from whatever mapping was configured), a
//! heartbeat producer (0x1017), a heartbeat consumer of the master (0x1016, reaction 0x6007;
//! module `sim_consumer`), encoder counts from a joint state fed in through a
//! [`DriveIo`] handle (rad → counts at `counts_per_rev`), and torque applied out through the
//! same handle (‰ × rated torque). Faults can be injected: a drive fault (fault reaction,
//! fault, EMCY), heartbeat loss, silence, malformed frames.
//!
//! Master heartbeat lost (0x1016 sub 1 = master node id << 16 | ms, written by the master at
//! start-up): in pre-operational or operational, more than that time without a heartbeat from
//! that node (counted from the write or the last NMT change, so a master that never sends one
//! is caught) applies
//! 0x6007 once — 3 quick stop (→ quick stop active), 2 disable voltage (→ switch-on
//! disabled), 1 fault (fault reaction → fault), 0 nothing — with torque 0 and one EMCY
//! 0x8130. Enable operation is refused until the master's heartbeat is back; the master then
//! recovers the drive through the power state machine as from any other stop.
//!
//! Tolerance (docs/protocols.md, Tolerances: drivers disagree): SDO requests shorter than 8
//! bytes are served when the bytes the command needs are there; RPDOs longer than their mapping
//! are accepted; SYNC with or without a counter. Simplifications: leaving NMT operational while
//! operation is enabled quick-stops the drive (torque 0); no SYNC timeout monitoring (a master
//! whose heartbeat goes on but whose SYNC stops leaves the last torque applied); one heartbeat
//! consumer entry only.

use super::cob::{self, classify, emcy_code, heartbeat_frame, parse_nmt, Cob, Emcy, NmtCommand, NmtState};
use super::od::{self, ObjectDictionary};
use super::power::{decode_command, Command, DevicePower, PowerState};
use super::sim_consumer::Consumer;
use super::sim_io::DriveIo;
pub use super::sim_malformed::Malformed;
use super::sim_od::{self, SimIdentity};
use crate::can::CanFrame;
use std::f64::consts::TAU;
use std::time::Duration;

/// A simulated drive's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimDriveConfig {
    pub node_id: u8,
    /// 0x6076, mN·m.
    pub rated_torque_mnm: u32,
    /// 0x6072 default, ‰: applied torque saturates here.
    pub max_torque_permille: u16,
    /// Encoder counts per revolution.
    pub counts_per_rev: u32,
}

impl SimDriveConfig {
    /// Defaults: rated 2.5 N·m, max 3000 ‰, 4096 counts/rev.
    pub fn new(node_id: u8) -> Self {
        Self { node_id, rated_torque_mnm: 2500, max_torque_permille: 3000, counts_per_rev: 4096 }
    }
}

/// Drive counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimDriveCounters {
    pub syncs: u64,
    pub rpdos_applied: u64,
    pub tpdos_sent: u64,
    pub heartbeats_sent: u64,
    pub emcys_sent: u64,
    pub sdo_requests: u64,
    pub sdo_aborts_sent: u64,
    pub nmt_commands: u64,
    /// Frames addressed to this drive that did not parse (ignored, no answer).
    pub malformed: u64,
    /// RPDOs shorter than their mapping (ignored, EMCY 0x8210).
    pub rpdo_short: u64,
    /// The master's heartbeat timed out (0x6007 applied, EMCY 0x8130).
    pub consumer_timeouts: u64,
}

/// The simulated drive. See the module documentation.
pub struct SimDrive {
    pub(super) cfg: SimDriveConfig,
    pub(super) od: ObjectDictionary,
    pub(super) nmt: NmtState,
    pub(super) power: DevicePower,
    pub(super) booted: bool,
    pub(super) next_heartbeat: Option<Duration>,
    pub(super) heartbeat_enabled: bool,
    pub(super) silent: bool,
    pub(super) pending_rpdo: [Option<([u8; 8], usize)>; 4],
    pub(super) tpdo_syncs: [u32; 4],
    pub(super) fault_pending: Option<u16>,
    pub(super) consumer: Consumer,
    pub(super) malformed: Vec<Malformed>,
    pub(super) io: DriveIo,
    pub(super) counters: SimDriveCounters,
}

impl SimDrive {
    /// A drive that boots at its first `step`.
    pub fn new(cfg: SimDriveConfig) -> Self {
        Self {
            od: sim_od::build(&identity(&cfg)),
            cfg,
            nmt: NmtState::BootUp,
            power: DevicePower::new(),
            booted: false,
            next_heartbeat: None,
            heartbeat_enabled: true,
            silent: false,
            pending_rpdo: [None; 4],
            tpdo_syncs: [0; 4],
            fault_pending: None,
            consumer: Consumer::default(),
            malformed: Vec::new(),
            io: DriveIo::default(),
            counters: SimDriveCounters::default(),
        }
    }

    /// The joint-state / torque handle.
    pub fn io(&self) -> DriveIo {
        self.io.clone()
    }
    /// Node id.
    pub fn node_id(&self) -> u8 {
        self.cfg.node_id
    }
    /// Power state.
    pub fn state(&self) -> PowerState {
        self.power.state()
    }
    /// NMT state.
    pub fn nmt_state(&self) -> NmtState {
        self.nmt
    }
    /// The dictionary (read-only view).
    pub fn od(&self) -> &ObjectDictionary {
        &self.od
    }
    /// Counters.
    pub fn counters(&self) -> SimDriveCounters {
        self.counters
    }
    /// Torque applied now, ‰.
    pub fn applied_permille(&self) -> i16 {
        self.od.get_signed(od::TORQUE_ACTUAL, 0) as i16
    }
    /// Feed the joint state (same as through [`DriveIo::set_joint`]).
    pub fn set_joint_state(&self, position_rad: f64, velocity_rad_s: f64) {
        self.io.set_joint(position_rad, velocity_rad_s);
    }
    /// Inject a drive fault with this EMCY code (fault reaction at the next step, then
    /// fault). A fault reset edge clears it.
    pub fn inject_fault(&mut self, code: u16) {
        self.fault_pending = Some(code);
    }
    /// Stop (`false`) or resume producing heartbeats; everything else goes on.
    pub fn set_heartbeat_enabled(&mut self, on: bool) {
        self.heartbeat_enabled = on;
    }
    /// Send nothing at all (`true`): a pulled cable, seen from the master.
    pub fn set_silent(&mut self, silent: bool) {
        self.silent = silent;
    }
    /// Take `index` out of the dictionary: a drive without that (optional) object, whose SDO
    /// transfers to it abort 0x06020000.
    pub fn remove_object(&mut self, index: u16) {
        self.od.remove(index);
    }
    /// Send this malformed frame once, at the next step.
    pub fn inject_malformed(&mut self, m: Malformed) {
        self.malformed.push(m);
    }

    /// One step: handle the frames seen on the bus, return what the drive sends.
    pub fn step(&mut self, now: Duration, rx: &[CanFrame]) -> Vec<CanFrame> {
        let mut out = Vec::new();
        self.step_into(now, rx, &mut out);
        out
    }

    /// `step`, appending to `out`.
    pub fn step_into(&mut self, now: Duration, rx: &[CanFrame], out: &mut Vec<CanFrame>) {
        let start = out.len();
        if !self.booted {
            self.boot(now, out);
        }
        if self.power.state() == PowerState::FaultReactionActive {
            self.power.fault_reaction_done();
        }
        if let Some(code) = self.fault_pending.take() {
            self.raise_fault(code, out);
        }
        self.refresh();
        for f in rx {
            self.receive(now, f, out);
        }
        self.consumer_check(now, out);
        self.produce_heartbeat(now, out);
        for m in std::mem::take(&mut self.malformed) {
            out.push(self.malformed_frame(m));
        }
        if self.silent {
            out.truncate(start);
        }
        let sw = self.od.get(od::STATUSWORD, 0) as u16;
        self.io.publish_state(sw, self.nmt, self.counters.emcys_sent);
    }

    fn boot(&mut self, now: Duration, out: &mut Vec<CanFrame>) {
        self.booted = true;
        self.nmt = NmtState::PreOperational;
        self.power.power_up();
        self.pending_rpdo = [None; 4];
        self.schedule_heartbeat(now);
        out.push(heartbeat_frame(self.cfg.node_id, NmtState::BootUp));
    }

    pub(super) fn schedule_heartbeat(&mut self, now: Duration) {
        let ms = self.od.get(od::HEARTBEAT_TIME, 0) as u64;
        self.next_heartbeat = (ms > 0).then(|| now + Duration::from_millis(ms));
    }

    pub(super) fn raise_fault(&mut self, code: u16, out: &mut Vec<CanFrame>) {
        self.power.fault();
        self.od.set(od::ERROR_CODE, 0, code as u32);
        let current = if code & 0xF000 == 0x2000 { 0x02 } else { 0 };
        let communication = if code & 0xF000 == 0x8000 { 0x10 } else { 0 };
        let register = 0x01 | current | communication;
        self.od.set(od::ERROR_REGISTER, 0, register);
        self.emcy(code, register as u8, out);
        self.apply_torque();
    }

    pub(super) fn emcy(&mut self, code: u16, register: u8, out: &mut Vec<CanFrame>) {
        self.counters.emcys_sent += 1;
        out.push(Emcy { code, register, vendor: [0; 5] }.to_frame(self.cfg.node_id));
    }

    /// Live values into the dictionary: statusword, encoder, velocity, mode display.
    pub(super) fn refresh(&mut self) {
        let s = self.power.state();
        let voltage =
            matches!(s, PowerState::ReadyToSwitchOn | PowerState::SwitchedOn | PowerState::OperationEnabled | PowerState::QuickStopActive);
        let sw = s.statusword_bits() | if voltage { 0x0010 } else { 0 } | 0x0200;
        self.od.set(od::STATUSWORD, 0, sw as u32);
        let cpr = self.cfg.counts_per_rev as f64;
        let counts = (self.io.position() / TAU * cpr).round();
        let counts = if counts.is_finite() { counts.clamp(i64::MIN as f64, i64::MAX as f64) as i64 as i32 } else { 0 };
        self.od.set(od::POSITION_ACTUAL, 0, counts as u32);
        let vel = (self.io.velocity() / TAU * cpr).round();
        let vel = if vel.is_finite() { vel.clamp(i32::MIN as f64, i32::MAX as f64) as i32 } else { 0 };
        self.od.set(od::VELOCITY_ACTUAL, 0, vel as u32);
        self.od.set(od::MODES_DISPLAY, 0, self.od.get(od::MODES_OF_OPERATION, 0));
    }

    /// Output torque from the current state and target.
    pub(super) fn apply_torque(&mut self) {
        let on = self.power.state() == PowerState::OperationEnabled
            && self.nmt == NmtState::Operational
            && self.od.get_signed(od::MODES_OF_OPERATION, 0) == od::MODE_CST as i32;
        let max = self.od.get(od::MAX_TORQUE, 0) as i32;
        let pm = if on { self.od.get_signed(od::TARGET_TORQUE, 0).clamp(-max, max) } else { 0 };
        self.od.set(od::TORQUE_ACTUAL, 0, pm as u32);
        let nm = pm as f64 * self.cfg.rated_torque_mnm as f64 * 1e-6;
        self.io.publish(pm, nm, on);
    }

    fn receive(&mut self, now: Duration, f: &CanFrame, out: &mut Vec<CanFrame>) {
        let Some(id) = f.std_id() else { return };
        let data = f.data();
        let me = self.cfg.node_id;
        if let Cob::Heartbeat(n) = classify(id) {
            self.consumer_heartbeat(now, n, data, out);
        }
        match classify(id) {
            Cob::Nmt => match parse_nmt(data) {
                Some((cmd, node)) if node == 0 || node == me => self.nmt_command(now, cmd, out),
                Some(_) => {}
                None => self.counters.malformed += 1,
            },
            Cob::Sync => {
                if !cob::valid_sync(data) {
                    self.counters.malformed += 1;
                } else if self.nmt == NmtState::Operational {
                    self.on_sync(out);
                }
            }
            Cob::SdoRx(n) if n == me => {
                if self.nmt != NmtState::Stopped {
                    self.sdo_request(now, data, out);
                }
            }
            _ => {
                if self.nmt == NmtState::Operational {
                    if let Some(k) = (0..4).find(|&k| sim_od::pdo_cob(&self.od, true, k) == Some(id)) {
                        self.on_rpdo(k, data, out);
                    }
                }
            }
        }
    }

    fn nmt_command(&mut self, now: Duration, cmd: NmtCommand, out: &mut Vec<CanFrame>) {
        self.counters.nmt_commands += 1;
        let was = self.nmt;
        match cmd {
            NmtCommand::Start => self.nmt = NmtState::Operational,
            NmtCommand::Stop => self.nmt = NmtState::Stopped,
            NmtCommand::PreOperational => self.nmt = NmtState::PreOperational,
            NmtCommand::ResetNode => {
                let keep_io = self.io.clone();
                let (counters, hb, silent) = (self.counters, self.heartbeat_enabled, self.silent);
                *self = SimDrive::new(self.cfg);
                self.io = keep_io;
                self.counters = counters;
                self.heartbeat_enabled = hb;
                self.silent = silent;
                self.boot(now, out);
            }
            NmtCommand::ResetCommunication => {
                sim_od::define_communication(&mut self.od, &identity(&self.cfg));
                if self.power.state().is_fault() {
                    self.od.set(od::ERROR_REGISTER, 0, 1);
                }
                self.boot(now, out);
            }
        }
        if was == NmtState::Operational && self.nmt != NmtState::Operational {
            self.pending_rpdo = [None; 4];
            if self.power.state() == PowerState::OperationEnabled {
                self.power.apply(super::power::controlword::QUICK_STOP);
            }
            self.apply_torque();
        }
        if self.nmt == NmtState::Operational && was != NmtState::Operational {
            self.tpdo_syncs = [0; 4];
        }
        if self.nmt != was {
            self.consumer_arm(now);
        }
    }

    fn on_rpdo(&mut self, k: u16, data: &[u8], out: &mut Vec<CanFrame>) {
        if data.len() < sim_od::mapped_len(&self.od, od::RPDO_MAP + k) {
            self.counters.rpdo_short += 1;
            self.emcy(emcy_code::PDO_LENGTH, 0x10, out);
            return;
        }
        let mut buf = [0u8; 8];
        let n = data.len().min(8);
        buf[..n].copy_from_slice(&data[..n]);
        if sim_od::pdo_type(&self.od, true, k) <= 240 {
            self.pending_rpdo[k as usize] = Some((buf, n));
        } else {
            self.apply_rpdo(k, &buf[..n], out);
        }
    }

    fn apply_rpdo(&mut self, k: u16, data: &[u8], out: &mut Vec<CanFrame>) {
        if sim_od::unpack_rpdo(&mut self.od, k, data).is_err() {
            return;
        }
        self.counters.rpdos_applied += 1;
        self.apply_controlword(out);
    }

    /// Run the power state machine on 0x6040; a fault reset clears the error and says so
    /// with EMCY 0x0000. Then update the applied torque.
    /// While the master's heartbeat is lost, enable operation is applied as switch on.
    pub(super) fn apply_controlword(&mut self, out: &mut Vec<CanFrame>) {
        let mut cw = self.od.get(od::CONTROLWORD, 0) as u16;
        if self.consumer_interlock() && decode_command(cw) == Command::EnableOperation {
            cw &= !0x0008;
        }
        if self.power.apply(cw) {
            self.od.set(od::ERROR_CODE, 0, 0);
            self.od.set(od::ERROR_REGISTER, 0, 0);
            self.emcy(emcy_code::NO_ERROR, 0, out);
        }
        self.apply_torque();
    }

    fn on_sync(&mut self, out: &mut Vec<CanFrame>) {
        self.counters.syncs += 1;
        for k in 0..4u16 {
            if let Some((buf, n)) = self.pending_rpdo[k as usize].take() {
                self.apply_rpdo(k, &buf[..n], out);
            }
        }
        self.apply_torque();
        self.refresh();
        for k in 0..4u16 {
            let Some(cob) = sim_od::pdo_cob(&self.od, false, k) else { continue };
            let ty = sim_od::pdo_type(&self.od, false, k);
            if ty > 240 {
                continue;
            }
            self.tpdo_syncs[k as usize] += 1;
            if ty <= 1 || self.tpdo_syncs[k as usize].is_multiple_of(ty as u32) {
                let (bytes, len) = sim_od::pack_tpdo(&self.od, k);
                self.counters.tpdos_sent += 1;
                out.push(CanFrame::new(cob, &bytes[..len]).expect("11-bit, ≤ 8 bytes"));
            }
        }
    }

    fn produce_heartbeat(&mut self, now: Duration, out: &mut Vec<CanFrame>) {
        let Some(due) = self.next_heartbeat else { return };
        if now < due {
            return;
        }
        let period = Duration::from_millis(self.od.get(od::HEARTBEAT_TIME, 0) as u64);
        let next = due + period;
        self.next_heartbeat = Some(if next <= now { now + period } else { next });
        if self.heartbeat_enabled {
            self.counters.heartbeats_sent += 1;
            out.push(heartbeat_frame(self.cfg.node_id, self.nmt));
        }
    }
}

fn identity(cfg: &SimDriveConfig) -> SimIdentity {
    SimIdentity {
        node_id: cfg.node_id,
        rated_torque_mnm: cfg.rated_torque_mnm,
        max_torque_permille: cfg.max_torque_permille,
        vendor_id: 0x0000_C0DE,
        product_code: 402,
    }
}
