//! What the CiA 402 master is told (configuration) and what it tells (per-node status,
//! feedback in SI units, events, counters).

use super::cob::{Emcy, NmtState};
use super::heartbeat::HeartbeatStatus;
use super::power::PowerState;
use super::sdo_client::SdoOutcome;
use std::time::Duration;

/// One drive on the bus.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveConfig {
    /// CANopen node id, 1..=127.
    pub node_id: u8,
    /// Encoder counts per motor revolution (position counts → rad).
    pub counts_per_rev: u32,
    /// Rated torque to use when the drive has no 0x6076 (mN·m); `None`: such a drive fails
    /// start-up. A drive that has 0x6076 is always taken at its word.
    pub rated_torque_mnm: Option<u32>,
    /// Which robot on the bus the drive belongs to (0 for a bus of one robot): a fault, or
    /// the runtime holding a robot safe, quick-stops that robot's drives, not another's.
    pub robot: usize,
}

/// The master's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct MasterConfig {
    pub drives: Vec<DriveConfig>,
    /// Written to each drive's 0x1017 (producer heartbeat time), and the period of the
    /// master's own heartbeat. Not 0.
    pub heartbeat_producer_ms: u16,
    /// The master's node id: its heartbeat goes out on 0x700 + this id, and the drives
    /// consume it. A valid node id (1..=127) and none of the drives'.
    pub master_node_id: u8,
    /// Written to each drive's 0x1016 sub 1 (consumer heartbeat time): a drive that sees no
    /// heartbeat from the master for longer acts on `abort_option`. Sent in ms, rounded up;
    /// at most 65535 ms, longer than the producer period (and than the longest gap between
    /// two `step`s: the heartbeat goes out from `step`; a lock-step run whose periods are not
    /// wall time needs as much room here as in `heartbeat_timeout`).
    pub consumer_timeout: Duration,
    /// Written to each drive's 0x6007 (abort connection option code), what a drive does
    /// when the master's heartbeat is lost: 0 nothing, 1 fault, 2 disable voltage, 3 quick
    /// stop ([`super::od::abort_connection`]).
    pub abort_option: i16,
    /// The master's own consumer timeout for each drive's heartbeat: none for longer → fault.
    pub heartbeat_timeout: Duration,
    /// No TPDO1 for longer than this while operational → fault (stale feedback).
    pub pdo_timeout: Duration,
    /// Wait for each SDO answer.
    pub sdo_timeout: Duration,
    /// Retries of a timed-out SDO transfer.
    pub sdo_retries: u8,
    /// NMT start → first TPDO1 within this, or the node fails.
    pub start_timeout: Duration,
    /// Commanded torque saturates at ± this (per mille of rated torque).
    pub torque_limit_permille: i16,
    /// A fault on any drive quick-stops every drive of its robot (every drive with its
    /// [`DriveConfig::robot`]).
    pub stop_all_on_fault: bool,
    /// Drive every drive to operation enabled once started (else: until `enable(true)`).
    pub auto_enable: bool,
    /// Refuse a node whose 0x1000 device type is not CiA 402.
    pub check_device_type: bool,
}

impl MasterConfig {
    /// Defaults for these nodes: 4096 counts/rev, heartbeat 10 ms produced / 30 ms timeout,
    /// master node id 127 with a 30 ms consumer timeout in the drives and quick stop (3) on
    /// its loss, PDO timeout 30 ms, SDO 50 ms × 3 tries, start timeout 500 ms, limit ±1000 ‰.
    pub fn new(node_ids: &[u8]) -> Self {
        Self {
            drives: node_ids
                .iter()
                .map(|&node_id| DriveConfig { node_id, counts_per_rev: 4096, rated_torque_mnm: None, robot: 0 })
                .collect(),
            heartbeat_producer_ms: 10,
            heartbeat_timeout: Duration::from_millis(30),
            master_node_id: DEFAULT_MASTER_NODE_ID,
            consumer_timeout: Duration::from_millis(30),
            abort_option: super::od::abort_connection::QUICK_STOP,
            pdo_timeout: Duration::from_millis(30),
            sdo_timeout: Duration::from_millis(50),
            sdo_retries: 2,
            start_timeout: Duration::from_millis(500),
            torque_limit_permille: 1000,
            stop_all_on_fault: true,
            auto_enable: true,
            check_device_type: true,
        }
    }
}

/// The master's default node id: the highest, where drive ids (numbered from 1) rarely go.
pub const DEFAULT_MASTER_NODE_ID: u8 = 127;

/// Why a configuration was refused (in words: [`super::describe`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConfigError {
    NoDrives,
    BadNodeId(u8),
    DuplicateNodeId(u8),
    ZeroCountsPerRev(u8),
    BadTorqueLimit(i16),
    /// `heartbeat_producer_ms` is 0: the drives would have no master heartbeat to watch.
    ZeroHeartbeatPeriod,
    /// `master_node_id` is not a node id (1..=127).
    BadMasterNodeId(u8),
    /// `master_node_id` is also a drive's.
    MasterNodeIdTaken(u8),
    /// `consumer_timeout`, in ms rounded up, is not longer than the producer period or is
    /// over 65535 ms.
    BadConsumerTimeout(Duration),
    /// `abort_option` is not 0..=3.
    BadAbortOption(i16),
    /// A drive's configured `rated_torque_mnm` is 0.
    BadRatedTorque(u8),
    /// A drive's `robot` is not below the number of drives (robots on a bus have drives).
    BadRobot {
        node: u8,
        robot: usize,
    },
}

/// Where a node is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodePhase {
    /// SDO configuration in pre-operational.
    Configuring,
    /// NMT start sent, waiting for the first TPDO1.
    Starting,
    /// PDOs flowing every period.
    Operational,
    /// Brought to an orderly end ([`super::Master::end`]): disabled, NMT pre-operational, no
    /// longer watching the master.
    Ended,
    /// Given up on; `reconfigure` starts over.
    Failed(NodeFailure),
}

/// Why a node failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeFailure {
    /// A configuration transfer did not succeed.
    Sdo { index: u16, sub: u8, outcome: SdoOutcome },
    /// 0x1000 is not a CiA 402 device.
    NotCia402(u32),
    /// 0x6076 read as 0 (or of the wrong size).
    BadRatedTorque(u32),
    /// The drive has no 0x6076 (the read aborted with `code`) and none was configured.
    RatedTorqueUnknown { code: u32 },
    /// No TPDO1 within `start_timeout` of NMT start.
    StartTimeout,
    /// The node sent a boot-up message: it reset and lost its configuration.
    Rebooted,
    /// The node's heartbeat reports a state other than operational.
    LeftOperational(NmtState),
}

/// Latched reasons to quick-stop a node; `Master::reset_faults` clears what can be cleared.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StopFlags {
    /// A non-finite torque command was refused.
    pub nan_torque: bool,
    /// EMCY with an error code, or the statusword entered fault.
    pub drive_fault: bool,
    /// Heartbeat lost.
    pub heartbeat_lost: bool,
    /// TPDO1 stopped arriving.
    pub pdo_stale: bool,
    /// The node failed (configuration, start, reboot).
    pub node_failed: bool,
}

impl StopFlags {
    /// Any reason set.
    pub fn any(&self) -> bool {
        self.nan_torque || self.drive_fault || self.heartbeat_lost || self.pdo_stale || self.node_failed
    }
}

/// Latest decoded TPDOs, raw and in SI units.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Feedback {
    pub statusword: u16,
    pub state: Option<PowerState>,
    pub position_counts: i32,
    /// The position counts summed over the counter's wraps since the first TPDO1.
    pub position_unwrapped: i64,
    pub position_rad: f64,
    pub velocity_counts_s: i32,
    pub velocity_rad_s: f64,
    pub torque_permille: i16,
    pub torque_nm: f64,
    pub mode_display: i8,
    /// When TPDO1 last arrived.
    pub tpdo1_at: Option<Duration>,
    /// When TPDO2 last arrived.
    pub tpdo2_at: Option<Duration>,
}

/// One node as the master sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeStatus {
    pub node_id: u8,
    pub phase: NodePhase,
    pub feedback: Feedback,
    /// From 0x6076, mN·m.
    pub rated_torque_mnm: Option<u32>,
    pub heartbeat: HeartbeatStatus,
    pub nmt_state: Option<NmtState>,
    pub stop: StopFlags,
    pub last_emcy: Option<Emcy>,
    /// Controlword and target torque (‰) in the last RPDO1 sent.
    pub last_controlword: u16,
    pub last_target_permille: i16,
    /// RPDOs whose torque was saturated at the torque limit (as a drive saturates: at the
    /// limit, with its sign).
    pub rpdos_saturated: u64,
    /// Torque asked for by `set_torque`, N·m.
    pub commanded_nm: f64,
    /// The drive watches the master's heartbeat itself (it accepted 0x1016): if the master
    /// dies it stops on its own. `false` for a drive without 0x1016: only the master's
    /// supervision and the runtime's stop protect it.
    pub watches_master: bool,
    /// The orderly end's 0x1016:01 = 0: `Some(true)` acknowledged, `Some(false)` refused or
    /// unanswered, `None` not sent (no end yet, or a drive without 0x1016).
    pub consumer_off: Option<bool>,
    /// The rated torque came from the configuration (the drive has no 0x6076).
    pub rated_torque_configured: bool,
}

/// Something worth logging happened.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MasterEvent {
    /// SDO configuration finished; NMT start sent.
    Configured {
        node: u8,
    },
    /// First TPDO1 after NMT start.
    Operational {
        node: u8,
    },
    /// Statusword reached operation enabled.
    Enabled {
        node: u8,
    },
    Failed {
        node: u8,
        failure: NodeFailure,
    },
    Emcy {
        node: u8,
        emcy: Emcy,
    },
    /// Statusword entered fault (or fault reaction active).
    DriveFault {
        node: u8,
        statusword: u16,
    },
    HeartbeatLost {
        node: u8,
        at: Duration,
    },
    PdoStale {
        node: u8,
        at: Duration,
    },
    /// A non-finite torque was refused.
    TorqueRefused {
        node: u8,
    },
    /// An optional object is missing (the transfer aborted with `code`); the master carries
    /// on as `instead` says.
    OptionalMissing {
        node: u8,
        index: u16,
        sub: u8,
        code: u32,
        instead: &'static str,
    },
    /// The orderly end is over for this node: the state it was last seen in.
    Ended {
        node: u8,
        state: Option<PowerState>,
        nmt: Option<NmtState>,
    },
}

impl MasterEvent {
    /// The node it is about.
    pub fn node(&self) -> u8 {
        match *self {
            MasterEvent::Configured { node }
            | MasterEvent::Operational { node }
            | MasterEvent::Enabled { node }
            | MasterEvent::Failed { node, .. }
            | MasterEvent::Emcy { node, .. }
            | MasterEvent::DriveFault { node, .. }
            | MasterEvent::HeartbeatLost { node, .. }
            | MasterEvent::PdoStale { node, .. }
            | MasterEvent::TorqueRefused { node }
            | MasterEvent::OptionalMissing { node, .. }
            | MasterEvent::Ended { node, .. } => node,
        }
    }

    /// A step of a drive's normal life (configured, operational, enabled, ended), not news.
    pub fn is_routine(&self) -> bool {
        matches!(
            self,
            MasterEvent::Configured { .. } | MasterEvent::Operational { .. } | MasterEvent::Enabled { .. } | MasterEvent::Ended { .. }
        )
    }
}

/// Master counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MasterCounters {
    pub steps: u64,
    pub syncs_sent: u64,
    pub rpdos_sent: u64,
    pub tpdos_received: u64,
    pub emcys_received: u64,
    pub heartbeats_received: u64,
    /// The master's own heartbeats.
    pub heartbeats_sent: u64,
    pub sdo_requests: u64,
    /// Frames on our nodes' COB-IDs that did not parse (ignored).
    pub malformed: u64,
    /// Well-formed frames nobody asked for (other nodes, other masters, PDOs before start).
    pub unexpected: u64,
    /// TPDOs that answered the orderly end's last SYNCs after their drive had ended (late
    /// answers on a slow or buffered bus; ignored).
    pub tpdos_after_end: u64,
    /// Extended, remote, error or FD frames (CANopen here is 11-bit classic only).
    pub foreign: u64,
    /// Events dropped because nobody drained them.
    pub events_dropped: u64,
    /// Quick-stop RPDOs sent within the period a fault was seen ([`super::Master::react`]).
    pub fault_reactions: u64,
}
