//! The master's receive side: every frame from the bus, classified by COB-ID and handled —
//! SDO answers to the node's client, TPDO1 / TPDO2 into feedback (SI units, power state,
//! fault edges), EMCY, heartbeats (boot-up or leaving operational fails a running node).
//! Frames that do not parse are counted as malformed; well-formed frames nobody expects as
//! unexpected; non-CANopen frames (29-bit, RTR, error, FD) as foreign.

use super::cob::{classify, parse_emcy, parse_heartbeat, Cob, NmtState};
use super::master::{emcy_is_fault, Master};
use super::master_types::{MasterEvent, NodeFailure, NodePhase};
use super::pdo::{Tpdo1, Tpdo2};
use super::power::PowerState;
use crate::can::CanFrame;
use std::f64::consts::TAU;
use std::time::Duration;

impl Master {
    pub(super) fn receive(&mut self, now: Duration, f: &CanFrame, out: &mut Vec<CanFrame>) {
        let Some(id) = f.std_id() else {
            self.counters.foreign += 1;
            return;
        };
        let data = f.data();
        let (kind, node) = match classify(id) {
            Cob::SdoTx(n) => (0, n),
            Cob::Tpdo(1, n) => (1, n),
            Cob::Tpdo(2, n) => (2, n),
            Cob::Emcy(n) => (3, n),
            Cob::Heartbeat(n) => (4, n),
            _ => {
                self.counters.unexpected += 1;
                return;
            }
        };
        let Some(i) = self.index_of(node) else {
            self.counters.unexpected += 1;
            return;
        };
        match kind {
            0 => match self.nodes[i].sdo.on_response(data, out) {
                Err(_) => self.counters.malformed += 1,
                Ok(Some(done)) => self.completed(i, now, done, out),
                Ok(None) => self.counters.unexpected += 1,
            },
            1 | 2 => self.on_tpdo(i, now, kind, data),
            3 => match parse_emcy(data) {
                None => self.counters.malformed += 1,
                Some(emcy) => {
                    self.counters.emcys_received += 1;
                    self.nodes[i].status.last_emcy = Some(emcy);
                    if emcy_is_fault(emcy.code) {
                        self.nodes[i].status.stop.drive_fault = true;
                    }
                    self.event(MasterEvent::Emcy { node, emcy });
                }
            },
            _ => match parse_heartbeat(data) {
                None => self.counters.malformed += 1,
                Some(state) => {
                    self.counters.heartbeats_received += 1;
                    let n = &mut self.nodes[i];
                    n.hb.on_heartbeat(now, state);
                    n.status.nmt_state = Some(state);
                    let running = matches!(n.status.phase, NodePhase::Starting | NodePhase::Operational);
                    match state {
                        NmtState::BootUp if running => self.fail(i, NodeFailure::Rebooted),
                        NmtState::Stopped | NmtState::PreOperational if n.status.phase == NodePhase::Operational => {
                            self.fail(i, NodeFailure::LeftOperational(state))
                        }
                        _ => {}
                    }
                }
            },
        }
    }

    fn on_tpdo(&mut self, i: usize, now: Duration, kind: u8, data: &[u8]) {
        let n = &mut self.nodes[i];
        if n.status.phase == NodePhase::Ended && n.status.nmt_state != Some(NmtState::PreOperational) {
            // Answers to the end's last SYNCs, arriving after the drive was told to leave
            // operational (before its heartbeat confirmed it): late, not unasked for. Once
            // pre-operational, a drive sending PDOs is unexpected.
            self.counters.tpdos_after_end += 1;
            return;
        }
        if !matches!(n.status.phase, NodePhase::Starting | NodePhase::Operational) {
            self.counters.unexpected += 1;
            return;
        }
        let cpr = n.cfg.counts_per_rev as f64;
        let fb = &mut n.status.feedback;
        if kind == 1 {
            let Ok(p) = Tpdo1::decode(data) else {
                self.counters.malformed += 1;
                return;
            };
            self.counters.tpdos_received += 1;
            let was = fb.state;
            fb.statusword = p.statusword;
            fb.state = PowerState::from_statusword(p.statusword);
            // The drive's 32-bit counter wraps (a wheel turns on and on): its increments are
            // summed, so the angle goes on through the wrap.
            fb.position_unwrapped = match fb.tpdo1_at {
                Some(_) => fb.position_unwrapped + i64::from(p.position.wrapping_sub(fb.position_counts)),
                None => i64::from(p.position),
            };
            fb.position_counts = p.position;
            fb.position_rad = fb.position_unwrapped as f64 / cpr * TAU;
            fb.torque_permille = p.torque;
            fb.torque_nm = p.torque as f64 * n.status.rated_torque_mnm.unwrap_or(0) as f64 * 1e-6;
            fb.tpdo1_at = Some(now);
            let node = n.cfg.node_id;
            let (was_fault, is_fault) = (was.is_some_and(PowerState::is_fault), fb.state.is_some_and(PowerState::is_fault));
            let enabled = fb.state == Some(PowerState::OperationEnabled) && was != fb.state;
            let statusword = p.statusword;
            if n.status.phase == NodePhase::Starting {
                n.status.phase = NodePhase::Operational;
                self.event(MasterEvent::Operational { node });
            }
            if is_fault && !was_fault && !self.nodes[i].power.fault_reset_pending() {
                self.nodes[i].status.stop.drive_fault = true;
                self.event(MasterEvent::DriveFault { node, statusword });
            }
            if enabled {
                self.event(MasterEvent::Enabled { node });
            }
        } else {
            let Ok(p) = Tpdo2::decode(data) else {
                self.counters.malformed += 1;
                return;
            };
            self.counters.tpdos_received += 1;
            fb.velocity_counts_s = p.velocity;
            fb.velocity_rad_s = p.velocity as f64 / cpr * TAU;
            fb.mode_display = p.mode_display;
            fb.tpdo2_at = Some(now);
        }
    }
}
