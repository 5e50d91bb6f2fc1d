//! The master's orderly end of a run, so that drives are left in a defined state and raise
//! nothing once the master is gone (docs/protocols.md, End of a run):
//!
//! 1. **Quick stop** (controlword 0x02, torque 0) until no drive is in operation enabled and
//!    none in quick stop active still turns (its ramp is not cut short);
//! 2. **Disable voltage** (0x00) until every drive is in switch on disabled (power stage off;
//!    a holding brake, if any, engages);
//! 3. **Consumer off**: 0x1016:01 = 0 by SDO, so the drive stops watching the master's heartbeat
//!    (skipped for a drive without 0x1016); SYNC and the master heartbeat go on meanwhile;
//! 4. **NMT pre-operational** to each drive: PDOs stop, the SDO server stays, the next run
//!    configures it from there without a reset; the master waits for each drive's heartbeat
//!    to confirm it, then reports each drive's last power and NMT state ([`MasterEvent::Ended`]).
//!
//! Each stage waits at most [`END_STAGE_TIMEOUT`] for the drives' answers, then goes on (a
//! drive that did not follow is reported as last seen). A node that failed (but did not
//! reboot: it lost the configuration, consumer included) gets stages 3 and 4 too, best effort;
//! it is not waited for.

use super::cob::{nmt_frame, NmtCommand, NmtState};
use super::master::Master;
use super::master_types::{MasterEvent, NodeFailure, NodePhase};
use super::od;
use super::power::{PowerGoal, PowerState};
use super::sdo_client::SdoJob;
use crate::can::CanFrame;
use std::time::Duration;

/// Longest wait for the drives in each stage of the end.
pub const END_STAGE_TIMEOUT: Duration = Duration::from_millis(500);
/// A drive in quick stop active turning slower than this (rad/s at the motor) has stopped:
/// disabling the power stage then does not cut its deceleration ramp short.
pub const END_STANDSTILL_RAD_S: f64 = 0.05;

/// Where the end is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndStage {
    QuickStop,
    Disable,
    ConsumerOff,
    /// NMT pre-operational sent; waiting for the heartbeats that confirm it.
    PreOperational,
    /// The end is over: each drive's end state was reported.
    Done,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Ending {
    stage: EndStage,
    /// When the stage began (`None`: at the next step).
    since: Option<Duration>,
}

impl Ending {
    /// What the drives are driven to in this stage.
    pub(super) fn goal(&self) -> PowerGoal {
        match self.stage {
            EndStage::QuickStop => PowerGoal::QuickStop,
            _ => PowerGoal::Disable,
        }
    }
}

impl Master {
    /// Begin the orderly end (see the module documentation); every later `step` advances it.
    pub fn end(&mut self) {
        if self.ending.is_none() {
            self.ending = Some(Ending { stage: EndStage::QuickStop, since: None });
        }
    }

    /// The end's stage, once begun.
    pub fn end_stage(&self) -> Option<EndStage> {
        self.ending.map(|e| e.stage)
    }

    /// The end is over: nothing more needs to be sent.
    pub fn ended(&self) -> bool {
        self.end_stage() == Some(EndStage::Done)
    }

    pub(super) fn advance_end(&mut self, now: Duration, out: &mut Vec<CanFrame>) {
        let Some(mut e) = self.ending else { return };
        let since = *e.since.get_or_insert(now);
        let timed_out = now.saturating_sub(since) >= END_STAGE_TIMEOUT;
        let running = |p: NodePhase| matches!(p, NodePhase::Starting | NodePhase::Operational);
        // Failed nodes that may still watch the master: released too, not waited for.
        let release = |p: NodePhase| running(p) || matches!(p, NodePhase::Failed(f) if f != NodeFailure::Rebooted);
        let states =
            || self.nodes.iter().filter(|n| running(n.status.phase)).map(|n| (n.status.feedback.state, n.status.feedback.velocity_rad_s));
        let next = match e.stage {
            // At least one step of quick stop goes out before anything else.
            EndStage::QuickStop
                if now > since
                    && (timed_out
                        || states().all(|(s, v)| {
                            s != Some(PowerState::OperationEnabled)
                                && (s != Some(PowerState::QuickStopActive) || v.abs() < END_STANDSTILL_RAD_S)
                        })) =>
            {
                Some(EndStage::Disable)
            }
            EndStage::Disable
                if timed_out || states().all(|(s, _)| matches!(s, Some(PowerState::SwitchOnDisabled | PowerState::Fault))) =>
            {
                for n in self.nodes.iter_mut().filter(|n| release(n.status.phase) && n.status.watches_master) {
                    n.sdo.push(SdoJob::write_u32(od::CONSUMER_HEARTBEAT_TIME, 1, 0));
                    n.status.consumer_off = Some(false);
                }
                Some(EndStage::ConsumerOff)
            }
            EndStage::ConsumerOff if timed_out || self.nodes.iter().all(|n| n.sdo.is_idle()) => {
                for n in self.nodes.iter_mut().filter(|n| release(n.status.phase)) {
                    out.push(nmt_frame(NmtCommand::PreOperational, n.cfg.node_id));
                    n.sdo.clear();
                    if running(n.status.phase) {
                        n.status.phase = NodePhase::Ended;
                        // What its heartbeat says from now on is the confirmation.
                        n.status.nmt_state = None;
                    }
                }
                Some(EndStage::PreOperational)
            }
            EndStage::PreOperational => {
                let ended = |n: &&super::master::Node| n.status.phase == NodePhase::Ended;
                if !timed_out && !self.nodes.iter().filter(ended).all(|n| n.status.nmt_state == Some(NmtState::PreOperational)) {
                    None
                } else {
                    for i in 0..self.nodes.len() {
                        let n = &self.nodes[i];
                        if n.status.phase == NodePhase::Ended {
                            let (node, state, nmt) = (n.cfg.node_id, n.status.feedback.state, n.status.nmt_state);
                            self.event(MasterEvent::Ended { node, state, nmt });
                        }
                    }
                    Some(EndStage::Done)
                }
            }
            _ => None,
        };
        if let Some(stage) = next {
            e = Ending { stage, since: Some(now) };
        }
        self.ending = Some(e);
    }
}
