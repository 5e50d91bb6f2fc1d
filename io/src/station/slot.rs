//! One robot on a bus, as its station keeps it: its drives (a range of the bus master's),
//! their joint conventions, its wrist sensor, its command, the faults latched for it, and its
//! reading of the period.

use super::mapping::JointMap;
use super::{FAULT_DRIVE, FAULT_FORCE, FAULT_HEARTBEAT, FAULT_NOT_ENABLED, FAULT_PDO, FAULT_TORQUE};
use crate::cia402::{Master, NodePhase, NodeStatus};
use crate::netft::NetFtClient;
use std::ops::Range;
use std::time::{Duration, Instant};

/// The most drives (joints) one robot has: a WMM's two wheels and two arm joints.
pub const MAX_JOINTS: usize = 4;

/// How long drives may take to come back to operation enabled from a quick stop the runtime
/// asked for: four CiA 402 transitions of a few SYNC periods each — at least this long, and at
/// least [`REENABLE_SYNCS`] SYNC periods (slow loops, drives with brake-release delays).
pub const REENABLE_GRACE: Duration = Duration::from_millis(100);
pub const REENABLE_SYNCS: u32 = 32;

/// Joint state and wrist force at one period: joints in the model's conventions (the first
/// of them, one per drive), the force as the sensor measures it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StationSample {
    pub q: [f64; MAX_JOINTS],
    pub qd: [f64; MAX_JOINTS],
    /// The force on the sensor, in the sensor's own x–y axes, N (the last one read).
    pub force_sensor: [f64; 2],
    /// Every drive answered this period's SYNC before the deadline.
    pub drives_fresh: bool,
    /// A force record arrived this period.
    pub force_fresh: bool,
    /// `FAULT_*` flags; any of them and the drives are being quick-stopped.
    pub faults: u32,
    /// Every drive is in operation enabled (torque is applied).
    pub enabled: bool,
}

/// What a robot's periods counted.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct SlotCounters {
    pub periods: u64,
    pub late_answers: u64,
    pub force_missing: u64,
}

/// One robot on the bus. See the module documentation.
pub(super) struct Slot {
    pub drives: Range<usize>,
    pub joints: Vec<JointMap>,
    pub force: Option<NetFtClient>,
    pub tare: u32,
    /// The command of the coming period: joint torques (`None`: zero), and whether the
    /// robot may be enabled (`false`: held safe, quick stop).
    pub torques: Option<[f64; MAX_JOINTS]>,
    pub safe: bool,
    pub last: StationSample,
    pub counters: SlotCounters,
    /// The counters kept aside while the station runs a period of its own.
    pub parked: SlotCounters,
    /// A force record taken in the last period of the station's own (before the first tick,
    /// in a stall): it arrived since the last counted period, so that period may use it. Without
    /// it a lock-step run could lose its first record to a keep-alive that read it just as
    /// the plant sent it.
    pub carried: Option<[f64; 2]>,
    /// Latched: the force sensor faulted (silent, fault status, or a missing record when
    /// strict); the drives stay stopped for the rest of the run.
    pub force_fault: bool,
    /// Latched: a strict run missed one of its drives' answers.
    pub answer_fault: bool,
    /// The robot may be enabled (it is not held safe), and since when it may again (after
    /// being held safe): until [`REENABLE_GRACE`] later, drives still on their way back to
    /// operation enabled are not a fault.
    pub wants_enabled: bool,
    pub enable_from: Duration,
    pub syncs_since_enable: u32,
}

impl Slot {
    pub fn new(drives: Range<usize>, joints: Vec<JointMap>, force: Option<NetFtClient>, tare: u32) -> Slot {
        Slot {
            drives,
            joints,
            force,
            tare,
            torques: None,
            safe: true,
            last: StationSample::default(),
            counters: SlotCounters::default(),
            parked: SlotCounters::default(),
            carried: None,
            force_fault: false,
            answer_fault: false,
            wants_enabled: true,
            enable_from: Duration::ZERO,
            syncs_since_enable: 0,
        }
    }

    pub fn latched(&self) -> bool {
        self.force_fault || self.answer_fault
    }

    /// The period's command goes out at `t`: the enable bookkeeping, then the robot's safe
    /// flag and torques to the master.
    pub fn apply(&mut self, master: &mut Master, robot: usize, t: Duration) {
        if self.safe && !self.wants_enabled {
            self.enable_from = t;
            self.syncs_since_enable = 0;
        }
        self.syncs_since_enable = self.syncs_since_enable.saturating_add(1);
        self.wants_enabled = self.safe;
        // A device fault this station latched (the force sensor, a missed answer in a strict
        // run) stops the drives as the master's own faults do.
        master.set_robot_safe(robot, self.safe && !self.latched());
        let tau = self.torques.unwrap_or([0.0; MAX_JOINTS]);
        for (k, (i, m)) in self.drives.clone().zip(&self.joints).enumerate() {
            master.set_torque(i, m.motor_torque(tau[k]));
        }
    }

    fn nodes<'a>(&self, master: &'a Master) -> impl Iterator<Item = &'a NodeStatus> {
        master.nodes().skip(self.drives.start).take(self.drives.len())
    }

    /// The period's reading of this robot's drives (their answers to the SYNC at `sync_at`)
    /// and sensor; faults the station latches are latched here. `counted`: a period of the
    /// run (not one the station runs on its own).
    pub fn read(&mut self, master: &Master, sync_at: Duration, strict: bool, armed: bool, counted: bool) -> StationSample {
        self.counters.periods += 1;
        let fresh = self.nodes(master).all(|n| answered(n, sync_at));
        // A drive already known silent (PDOs stale, heartbeat lost, failed: latched, its
        // drives stopped) is not late every period after: only the ones expected to answer.
        let expected_answered = self.nodes(master).all(|n| silent(n) || answered(n, sync_at));
        if !expected_answered && !self.answer_fault {
            self.counters.late_answers += 1;
        }
        if !fresh && strict && armed {
            self.answer_fault = true;
        }
        let mut s = StationSample { drives_fresh: fresh, force_sensor: self.last.force_sensor, ..StationSample::default() };
        for (k, n) in self.nodes(master).enumerate() {
            let (q, qd) = self.joints[k].joint(n.feedback.position_rad, n.feedback.velocity_rad_s);
            s.q[k] = q;
            s.qd[k] = qd;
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
        let robot = master.robot_of(self.drives.start);
        s.enabled = master.robot_enabled(robot);
        let coming_back = sync_at.saturating_sub(self.enable_from) <= REENABLE_GRACE || self.syncs_since_enable <= REENABLE_SYNCS;
        let by_design = !self.wants_enabled || coming_back;
        if !s.enabled && (!by_design || self.latched()) {
            s.faults |= FAULT_NOT_ENABLED;
        }
        if let Some(client) = &mut self.force {
            let now = Instant::now();
            // A counted period takes the newest record since the last counted one: read now,
            // or carried from a period of the station's own in between.
            let got = client.poll(now).map(|r| [r.wrench[0], r.wrench[1]]);
            // Carried from the last period of the station's own only (never older: a record
            // read early in a long stall is not passed off as this period's).
            let got = if counted { got.or(self.carried.take()) } else { got };
            if counted {
                self.carried = None;
            } else {
                self.carried = got;
            }
            match got {
                Some(f) => {
                    s.force_fresh = true;
                    s.force_sensor = f;
                }
                None if !counted => {}
                None => {
                    self.counters.force_missing += 1;
                    if strict && armed {
                        self.force_fault = true;
                    }
                }
            }
            if client.health(now).is_fault() && armed {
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

    /// Its drives all enabled and answering, its sensor streaming (start-up is over).
    pub fn up(&self, master: &Master) -> bool {
        master.robot_enabled(master.robot_of(self.drives.start)) && self.last.drives_fresh && self.force_streaming()
    }

    /// Its sensor (if any) streams, its tare done.
    pub fn force_streaming(&self) -> bool {
        self.force.as_ref().is_none_or(|c| c.latest().is_some() && !c.tare_pending())
    }
}

/// Drive `n` answered the SYNC at `sync_at` (both TPDOs).
pub(super) fn answered(n: &NodeStatus, sync_at: Duration) -> bool {
    n.phase == NodePhase::Operational
        && n.feedback.tpdo1_at.is_some_and(|a| a >= sync_at)
        && n.feedback.tpdo2_at.is_some_and(|a| a >= sync_at)
}

/// Drive `n` cannot be expected to answer: failed, not operational, or already latched silent.
pub(super) fn silent(n: &NodeStatus) -> bool {
    n.phase != NodePhase::Operational || n.stop.pdo_stale || n.stop.heartbeat_lost || n.stop.node_failed
}
