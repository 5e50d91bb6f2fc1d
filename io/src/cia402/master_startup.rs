//! The master's start-up configuration of one node (docs/protocols.md, Start-up): the SDO
//! job list run in pre-operational (device type, mode, PDO mapping, producer heartbeat,
//! abort connection option 0x6007, consumer heartbeat 0x1016 sub 1 = master node id << 16 |
//! consumer time in ms, rated torque), and what each answer means. A required transfer that
//! fails fails the node; disabling unused PDOs may be refused harmlessly. Optional objects a
//! drive may lack (the transfer aborts "object/sub-index does not exist") degrade with one
//! event each: no 0x1016 → the drive does not watch the master (only the master's own TPDO and
//! heartbeat supervision remain); no 0x6007 → the drive's own reaction to a lost master; no
//! 0x6076 → the configured rated torque, or the node fails when none is configured. When the
//! last job (the rated torque read) is done, NMT start goes out.

use super::cob::{nmt_frame, NmtCommand};
use super::master::{consumer_ms, Master};
use super::master_types::{MasterEvent, NodeFailure, NodePhase};
use super::od;
use super::pdo::{cst_mapping_jobs, disable_unused_jobs};
use super::sdo::abort;
use super::sdo_client::{SdoCompletion, SdoJob, SdoOutcome};
use crate::can::CanFrame;
use std::time::Duration;

const TAG_REQUIRED: u16 = 0;
const TAG_DEVICE_TYPE: u16 = 1;
const TAG_OPTIONAL: u16 = 2;
const TAG_HEARTBEAT: u16 = 3;
const TAG_RATED_TORQUE: u16 = 4;
const TAG_CONSUMER: u16 = 5;
const TAG_ABORT_OPTION: u16 = 6;

/// The drive has no such object or sub-index: an optional one may be missing.
fn absent(outcome: SdoOutcome) -> Option<u32> {
    match outcome {
        SdoOutcome::Aborted(code @ (abort::NO_OBJECT | abort::NO_SUBINDEX)) => Some(code),
        _ => None,
    }
}

impl Master {
    pub(super) fn begin(&mut self, i: usize, now: Duration, out: &mut Vec<CanFrame>) {
        let n = &mut self.nodes[i];
        n.begun = true;
        let id = n.cfg.node_id;
        out.push(nmt_frame(NmtCommand::PreOperational, id));
        if self.cfg.check_device_type {
            n.sdo.push(SdoJob::read(od::DEVICE_TYPE, 0).tagged(TAG_DEVICE_TYPE));
        }
        n.sdo.push(SdoJob::write_i8(od::MODES_OF_OPERATION, 0, od::MODE_CST).tagged(TAG_REQUIRED));
        for j in cst_mapping_jobs(id) {
            n.sdo.push(j.tagged(TAG_REQUIRED));
        }
        for j in disable_unused_jobs(id) {
            n.sdo.push(j.tagged(TAG_OPTIONAL));
        }
        n.sdo.push(SdoJob::write_u16(od::HEARTBEAT_TIME, 0, self.cfg.heartbeat_producer_ms).tagged(TAG_HEARTBEAT));
        // The drive's watch on the master: what to do, then whom to watch (the reaction is set
        // before the consumer can trigger it).
        n.sdo.push(SdoJob::write_i16(od::ABORT_CONNECTION, 0, self.cfg.abort_option).tagged(TAG_ABORT_OPTION));
        let entry = od::consumer_heartbeat_entry(self.cfg.master_node_id, consumer_ms(&self.cfg).unwrap_or(0));
        n.sdo.push(SdoJob::write_u32(od::CONSUMER_HEARTBEAT_TIME, 1, entry).tagged(TAG_CONSUMER));
        n.sdo.push(SdoJob::read(od::RATED_TORQUE, 0).tagged(TAG_RATED_TORQUE));
        if let Some(done) = n.sdo.poll(now, out) {
            self.completed(i, now, done, out);
        }
    }

    pub(super) fn completed(&mut self, i: usize, now: Duration, done: SdoCompletion, out: &mut Vec<CanFrame>) {
        let n = &mut self.nodes[i];
        if n.status.phase != NodePhase::Configuring {
            // The orderly end's one transfer: its outcome is reported.
            if self.ending.is_some() && done.job.index == od::CONSUMER_HEARTBEAT_TIME && done.job.sub == 1 {
                n.status.consumer_off = Some(done.outcome.is_ok());
            }
            return;
        }
        let (index, sub, outcome) = (done.job.index, done.job.sub, done.outcome);
        let node = n.cfg.node_id;
        let mut missing = None;
        let failure = match (done.job.tag, outcome.value_u32()) {
            (TAG_OPTIONAL, _) => None,
            (TAG_CONSUMER, _) if absent(outcome).is_some() => {
                n.status.watches_master = false;
                missing = Some("the drive does not watch the master's heartbeat: it will not stop by itself if the master goes silent");
                None
            }
            (TAG_ABORT_OPTION, _) if absent(outcome).is_some() => {
                missing = Some("the drive's own reaction to a lost master applies");
                None
            }
            (TAG_RATED_TORQUE, _) if absent(outcome).is_some() => match n.cfg.rated_torque_mnm {
                Some(r) => {
                    n.status.rated_torque_mnm = Some(r);
                    n.status.rated_torque_configured = true;
                    missing = Some("the configured rated torque is used");
                    None
                }
                None => absent(outcome).map(|code| NodeFailure::RatedTorqueUnknown { code }),
            },
            (TAG_DEVICE_TYPE, Some(v)) if v & 0xFFFF != od::PROFILE_402 => Some(NodeFailure::NotCia402(v)),
            (TAG_RATED_TORQUE, Some(v)) => {
                if v == 0 {
                    Some(NodeFailure::BadRatedTorque(v))
                } else {
                    n.status.rated_torque_mnm = Some(v);
                    None
                }
            }
            _ if !outcome.is_ok() => Some(NodeFailure::Sdo { index, sub, outcome }),
            (TAG_HEARTBEAT, _) => {
                n.hb.arm(now);
                None
            }
            _ => None,
        };
        if let (Some(instead), Some(code)) = (missing, absent(outcome)) {
            self.event(MasterEvent::OptionalMissing { node, index, sub, code, instead });
        }
        let n = &mut self.nodes[i];
        if let Some(f) = failure {
            self.fail(i, f);
            return;
        }
        if n.sdo.is_idle() && n.status.rated_torque_mnm.is_some() {
            out.push(nmt_frame(NmtCommand::Start, node));
            n.status.phase = NodePhase::Starting;
            n.start_deadline = now + self.cfg.start_timeout;
            self.event(MasterEvent::Configured { node });
        }
    }
}
