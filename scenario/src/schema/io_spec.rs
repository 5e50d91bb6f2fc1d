//! `[io]` and `[agents.io]`: which robots the IO process serves, and how it reaches their
//! devices (docs/hardware.md). Data and checks only; the io crate's types are built from
//! these by the IO process, so this crate stays free of sockets.

use cohort_plant::params::{check_positive, ParamError};
use serde::Deserialize;
use std::net::SocketAddr;

/// `[io]`: the run's IO mode (`cohort launch --io` overrides it).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IoSpec {
    #[serde(default)]
    pub mode: IoMode,
}

/// Who stands behind the devices of the robots with an `[agents.io]` table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum IoMode {
    /// No IO process: the plant serves every agent directly.
    #[default]
    Off,
    /// Hardware in the loop: the plant hosts simulated devices on loopback and the IO
    /// process talks to them over the real protocols.
    Hil,
    /// Real devices at the configured addresses; the IO process takes the plant's place.
    Hardware,
}

/// `[agents.io]`: one robot's devices.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentIoSpec {
    #[serde(default)]
    pub drives: DrivesSpec,
    /// The wrist force sensor; absent: no force reading (zero).
    #[serde(default)]
    pub netft: Option<NetFtSpec>,
    /// Longest wait after SYNC for the drives' answers, s (default 0.5 ms).
    #[serde(default = "default_answer_timeout")]
    pub answer_timeout: f64,
    /// Longest device start-up (SDO configuration, enabling, first force record), s.
    #[serde(default = "default_startup_timeout")]
    pub startup_timeout: f64,
    /// A WMM's external base-pose input (e.g. motion capture); absent: odometry alone.
    #[serde(default)]
    pub pose: Option<PoseSpec>,
}

/// `[agents.io.pose]`: base poses measured from outside, one UDP datagram each
/// (docs/protocols.md, "Pose input"); odometry is re-anchored on every one.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Where the IO process listens, `ip:port` (hardware mode; hil: a loopback port).
    #[serde(default)]
    pub address: Option<String>,
    /// The only sender taken, `ip` or `ip:port` (others are counted as foreign); absent: any.
    #[serde(default)]
    pub source: Option<String>,
    /// No pose for this long: the robot runs on odometry alone (counted and reported), s.
    #[serde(default = "default_pose_timeout")]
    pub timeout: f64,
    /// Simulated motion capture only (hil): poses per second (default 100), and when it
    /// falls silent (s). Given in hardware mode, they are ignored, with a warning.
    #[serde(default)]
    pub rate: Option<f64>,
    #[serde(default)]
    pub silence_at: Option<f64>,
}

impl Default for PoseSpec {
    fn default() -> Self {
        PoseSpec { address: None, source: None, timeout: default_pose_timeout(), rate: None, silence_at: None }
    }
}

fn default_pose_timeout() -> f64 {
    0.1
}

impl PoseSpec {
    /// The listening address (hardware mode needs one).
    pub fn listen(&self, hardware: bool) -> Result<Option<SocketAddr>, ParamError> {
        address("pose.address", &self.address, hardware)
    }

    /// The simulated motion capture's rate, poses per second.
    pub fn rate(&self) -> f64 {
        self.rate.unwrap_or(100.0)
    }

    /// The sender poses are taken from: its address and, if given, its port.
    pub fn sender(&self) -> Result<Option<(std::net::IpAddr, Option<u16>)>, ParamError> {
        let Some(s) = &self.source else { return Ok(None) };
        if let Ok(a) = s.parse::<SocketAddr>() {
            return Ok(Some((a.ip(), Some(a.port()))));
        }
        s.parse::<std::net::IpAddr>()
            .map(|ip| Some((ip, None)))
            .map_err(|_| ParamError { field: "pose.source".into(), message: format!("{s:?} is not an address `ip` or `ip:port`") })
    }
}

impl Default for AgentIoSpec {
    fn default() -> Self {
        AgentIoSpec {
            drives: DrivesSpec::default(),
            netft: None,
            answer_timeout: default_answer_timeout(),
            startup_timeout: default_startup_timeout(),
            pose: None,
        }
    }
}

fn default_answer_timeout() -> f64 {
    5e-4
}
fn default_startup_timeout() -> f64 {
    5.0
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CanTransportKind {
    /// cannelloni CAN-over-UDP (`local`, `remote`).
    #[default]
    Cannelloni,
    /// A Linux CAN interface (`interface`).
    Socketcan,
}

/// `[agents.io.drives]`: CiA 402 drives, one per joint, in joint order. Every key has a
/// default (see [`DrivesSpec::default`]).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DrivesSpec {
    #[serde(default)]
    pub transport: CanTransportKind,
    /// SocketCAN interface, e.g. `can0`.
    #[serde(default)]
    pub interface: Option<String>,
    /// Robots whose drives name the same bus share it: one master (one SYNC, one heartbeat)
    /// for all their drives, node ids distinct across it. Unnamed: in hardware mode, robots
    /// on the same interface (SocketCAN) or local socket (cannelloni) share it; otherwise each
    /// robot has a bus of its own.
    #[serde(default)]
    pub bus: Option<String>,
    /// cannelloni: our UDP socket and the gateway's (`host:port`).
    #[serde(default)]
    pub local: Option<String>,
    #[serde(default)]
    pub remote: Option<String>,
    /// CANopen node ids, in joint order (default: 1, 2, … one per joint).
    pub nodes: Option<Vec<u8>>,
    /// Encoder counts per motor revolution.
    pub counts_per_rev: u32,
    /// Per joint: `q = sign · θ_motor / gear + offset`, `τ_motor = sign · τ / gear`.
    #[serde(default)]
    pub sign: Option<Vec<f64>>,
    #[serde(default)]
    pub gear: Option<Vec<f64>>,
    #[serde(default)]
    pub offset: Option<Vec<f64>>,
    /// Producer heartbeat written to each drive (0x1017), ms.
    pub heartbeat_ms: u16,
    /// Heartbeat consumer and TPDO supervision timeouts, s.
    pub heartbeat_timeout: f64,
    pub pdo_timeout: f64,
    /// Torque command saturation, ‰ of rated torque (default: 1000, the drive's rated torque;
    /// a WMM's simulated drives 2000, so that their 20 N·m give its ±40 N·m).
    pub torque_limit: Option<i16>,
    /// Set by [`DrivesSpec::fill_defaults`]: the robot is a WMM (its simulated drives' default
    /// torque limit differs).
    #[serde(skip)]
    pub wmm: bool,
    /// Rated torque, N·m: what simulated drives report in 0x6076 (default 20), and for real
    /// drives the value used only by a drive without 0x6076 (a drive that has it is taken at
    /// its word; without either, that drive fails start-up).
    #[serde(default)]
    pub rated_torque: Option<f64>,
    /// Simulated drives only: at this time (s), drive `fault_drive` faults (EMCY 0x2310).
    #[serde(default)]
    pub fault_at: Option<f64>,
    #[serde(default)]
    pub fault_drive: usize,
}

impl Default for DrivesSpec {
    fn default() -> Self {
        DrivesSpec {
            transport: CanTransportKind::Cannelloni,
            interface: None,
            bus: None,
            local: None,
            remote: None,
            nodes: None,
            counts_per_rev: 1 << 20,
            sign: None,
            gear: None,
            offset: None,
            heartbeat_ms: 10,
            heartbeat_timeout: 0.03,
            pdo_timeout: 0.03,
            torque_limit: None,
            wmm: false,
            rated_torque: None,
            fault_at: None,
            fault_drive: 0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CalibrationKind {
    /// READCALINFO on TCP port 49151 of the sensor.
    Tcp,
    /// `GET /netftapi2.xml` on the sensor's web server (port 80).
    Http,
    /// `counts_per_force` and `counts_per_torque` as given.
    #[default]
    Given,
}

/// `[agents.io.netft]`: the ATI Net F/T at the wrist.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetFtSpec {
    /// The sensor's RDT address, e.g. `192.168.1.1:49152` (hardware mode).
    #[serde(default)]
    pub address: Option<String>,
    #[serde(default)]
    pub calibration: CalibrationKind,
    /// Hardware mode: the web server for `calibration = "http"` (default: the sensor's
    /// address, port 80) and the TCP command interface for `"tcp"` (default port 49151), as
    /// `ip:port` — a sensor behind NAT or a port forward has them elsewhere.
    #[serde(default)]
    pub http: Option<String>,
    #[serde(default)]
    pub calinfo: Option<String>,
    #[serde(default = "default_counts")]
    pub counts_per_force: f64,
    #[serde(default = "default_counts")]
    pub counts_per_torque: f64,
    /// No new record for this long, or a fault status: the agent's drives are stopped, s.
    #[serde(default = "default_netft_timeout")]
    pub timeout: f64,
    /// Sensor x–y axes relative to link 2's, rad.
    #[serde(default)]
    pub mount_angle: f64,
    /// Software tare over this many records at start-up (0: none).
    #[serde(default)]
    pub tare: u32,
    /// Simulated sensor only: the status word ORed into every record from `status_at` (s).
    #[serde(default)]
    pub status: u32,
    #[serde(default)]
    pub status_at: f64,
}

impl Default for NetFtSpec {
    fn default() -> Self {
        NetFtSpec {
            address: None,
            calibration: CalibrationKind::Given,
            http: None,
            calinfo: None,
            counts_per_force: default_counts(),
            counts_per_torque: default_counts(),
            timeout: default_netft_timeout(),
            mount_angle: 0.0,
            tare: 0,
            status: 0,
            status_at: 0.0,
        }
    }
}

impl AgentIoSpec {
    /// An arm's devices when the scenario names none: two drives (nodes 1, 2) over
    /// cannelloni and a wrist Net F/T, every key at its default.
    pub fn arm_defaults() -> Self {
        let mut spec = AgentIoSpec { netft: Some(NetFtSpec::default()), ..AgentIoSpec::default() };
        spec.drives.fill_defaults(2);
        spec
    }

    /// A WMM's devices when the scenario names none: four drives (nodes 1–4: wheel R, wheel
    /// L, joint 1, joint 2) over cannelloni, able to give ±40 N·m (2000 ‰ of the simulated
    /// drives' 20 N·m), and a wrist Net F/T.
    pub fn wmm_defaults() -> Self {
        let mut spec = AgentIoSpec { netft: Some(NetFtSpec::default()), ..AgentIoSpec::default() };
        spec.drives.fill_defaults(4);
        spec
    }
}

fn default_counts() -> f64 {
    1e6
}
fn default_netft_timeout() -> f64 {
    0.005
}

/// Longest timeout accepted, s (beyond it a value is a typo, and no clock needs it).
const MAX_TIMEOUT: f64 = 3600.0;

fn check_timeout(field: &str, v: f64) -> Result<(), ParamError> {
    check_positive(field, v)?;
    if v > MAX_TIMEOUT {
        return Err(ParamError { field: field.into(), message: format!("at most {MAX_TIMEOUT} s, got {v}") });
    }
    Ok(())
}

fn per_joint(field: &str, v: &Option<Vec<f64>>, n: usize, default: f64) -> Result<Vec<f64>, ParamError> {
    match v {
        None => Ok(vec![default; n]),
        Some(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v.clone()),
        Some(v) => Err(ParamError { field: field.into(), message: format!("needs {n} finite values, got {v:?}") }),
    }
}

fn address(field: &str, a: &Option<String>, required: bool) -> Result<Option<SocketAddr>, ParamError> {
    match a {
        None if required => Err(ParamError { field: field.into(), message: "an address `host:port` is needed in hardware mode".into() }),
        None => Ok(None),
        Some(s) => {
            s.parse().map(Some).map_err(|_| ParamError { field: field.into(), message: format!("{s:?} is not an address `ip:port`") })
        }
    }
}

/// The rated torque simulated drives report when the scenario gives none, N·m.
pub const SIM_RATED_TORQUE: f64 = 20.0;

impl DrivesSpec {
    /// What simulated drives report in 0x6076, N·m.
    pub fn sim_rated_torque(&self) -> f64 {
        self.rated_torque.unwrap_or(SIM_RATED_TORQUE)
    }

    /// The keys left out, for a robot with `joints` drives (4: a WMM): nodes 1, 2, ….
    pub fn fill_defaults(&mut self, joints: usize) {
        if self.nodes.is_none() {
            self.nodes = Some((1..=joints as u8).collect());
        }
        self.wmm = joints == 4;
    }

    /// Node ids in joint order (after [`DrivesSpec::fill_defaults`]).
    pub fn node_ids(&self) -> &[u8] {
        self.nodes.as_deref().unwrap_or(&[])
    }

    /// The torque saturation, ‰: as given; else for real drives (`hardware`) their rated
    /// torque, 1000; for a WMM's simulated 20 N·m drives 2000 (its ±40 N·m), else 1000.
    pub fn torque_limit(&self, hardware: bool) -> i16 {
        self.torque_limit.unwrap_or(if self.wmm && !hardware { 2000 } else { 1000 })
    }

    pub fn signs(&self) -> Vec<f64> {
        self.sign.clone().unwrap_or_else(|| vec![1.0; self.node_ids().len()])
    }
    pub fn gears(&self) -> Vec<f64> {
        self.gear.clone().unwrap_or_else(|| vec![1.0; self.node_ids().len()])
    }
    pub fn offsets(&self) -> Vec<f64> {
        self.offset.clone().unwrap_or_else(|| vec![0.0; self.node_ids().len()])
    }
    /// The cannelloni sockets (hardware mode needs both).
    pub fn cannelloni(&self, hardware: bool) -> Result<(Option<SocketAddr>, Option<SocketAddr>), ParamError> {
        Ok((address("drives.local", &self.local, hardware)?, address("drives.remote", &self.remote, hardware)?))
    }
}

impl NetFtSpec {
    pub fn sensor(&self, hardware: bool) -> Result<Option<SocketAddr>, ParamError> {
        address("netft.address", &self.address, hardware)
    }

    /// The web and TCP calibration endpoints the scenario gives (`netft.http`,
    /// `netft.calinfo`); where none is given, the sensor's own address at its standard port
    /// applies (the io crate knows the ports).
    pub fn calibration_addresses(&self) -> Result<(Option<SocketAddr>, Option<SocketAddr>), ParamError> {
        Ok((address("netft.http", &self.http, false)?, address("netft.calinfo", &self.calinfo, false)?))
    }
}

impl AgentIoSpec {
    /// Checks every field for a robot with `joints` actuated joints; `hardware` asks for the
    /// device addresses too. Field names are relative to `[agents.io]`.
    pub fn validate(&self, joints: usize, hardware: bool) -> Result<(), ParamError> {
        let d = &self.drives;
        if let Some(b) = &d.bus {
            if b.is_empty() || b.len() > 64 || !b.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)) {
                return Err(ParamError {
                    field: "drives.bus".into(),
                    message: format!("a bus name is 1 to 64 of A–Z, a–z, 0–9, '-', '_', '.'; got {b:?}"),
                });
            }
        }
        let nodes = d.node_ids();
        if nodes.len() != joints {
            return Err(ParamError {
                field: "drives.nodes".into(),
                message: format!("needs one node id per joint ({joints}), got {}", nodes.len()),
            });
        }
        for (k, &n) in nodes.iter().enumerate() {
            if !(1..=127).contains(&n) || nodes[..k].contains(&n) {
                return Err(ParamError {
                    field: format!("drives.nodes[{k}]"),
                    message: format!("node ids are distinct, 1..=127; got {n}"),
                });
            }
        }
        if d.counts_per_rev == 0 {
            return Err(ParamError { field: "drives.counts_per_rev".into(), message: "must be positive".into() });
        }
        let signs = per_joint("drives.sign", &d.sign, joints, 1.0)?;
        if let Some(k) = signs.iter().position(|s| s.abs() != 1.0) {
            return Err(ParamError { field: format!("drives.sign[{k}]"), message: format!("must be 1 or -1, got {}", signs[k]) });
        }
        let gears = per_joint("drives.gear", &d.gear, joints, 1.0)?;
        if let Some(k) = gears.iter().position(|g| !(*g > 0.0 && *g <= 1e4)) {
            return Err(ParamError { field: format!("drives.gear[{k}]"), message: format!("must be in (0, 10000], got {}", gears[k]) });
        }
        // The drives report position as i32 counts, with no multi-turn unwrapping here: the
        // counts must span at least ±2 joint revolutions.
        for (k, g) in gears.iter().enumerate() {
            let revs = f64::from(i32::MAX) / (f64::from(d.counts_per_rev) * g);
            if revs < 2.0 {
                return Err(ParamError { field: format!("drives.gear[{k}]"), message: format!("counts_per_rev × gear = {} counts per joint revolution leaves ±{revs:.2} revolutions in the drives' 32-bit position", f64::from(d.counts_per_rev) * g) });
            }
        }
        let offsets = per_joint("drives.offset", &d.offset, joints, 0.0)?;
        if let Some(k) = offsets.iter().position(|o| o.abs() > 100.0) {
            return Err(ParamError {
                field: format!("drives.offset[{k}]"),
                message: format!("a joint angle in rad, at most 100 in size; got {}", offsets[k]),
            });
        }
        check_timeout("drives.heartbeat_timeout", d.heartbeat_timeout)?;
        check_timeout("drives.pdo_timeout", d.pdo_timeout)?;
        if let Some(r) = d.rated_torque {
            check_positive("drives.rated_torque", r)?;
            if !(r <= 1e6) {
                return Err(ParamError { field: "drives.rated_torque".into(), message: format!("N·m, at most 1e6; got {r}") });
            }
        }
        // The drives watch the master's heartbeat for three of its periods (0x1016, ≤ 65535 ms).
        if d.heartbeat_ms == 0 || d.heartbeat_ms > 20_000 || f64::from(d.heartbeat_ms) * 1e-3 >= d.heartbeat_timeout {
            return Err(ParamError {
                field: "drives.heartbeat_ms".into(),
                message: format!("must be 1..=20000 ms and shorter than heartbeat_timeout ({} s)", d.heartbeat_timeout),
            });
        }
        if d.torque_limit.is_some_and(|l| !(1..=i16::MAX).contains(&l)) {
            return Err(ParamError {
                field: "drives.torque_limit".into(),
                message: format!("must be 1..=32767 ‰, got {}", d.torque_limit(hardware)),
            });
        }
        if d.fault_drive >= joints {
            return Err(ParamError {
                field: "drives.fault_drive".into(),
                message: format!("no drive {} (there are {joints})", d.fault_drive),
            });
        }
        if let Some(t) = d.fault_at {
            check_positive("drives.fault_at", t)?;
        }
        match d.transport {
            CanTransportKind::Socketcan if d.interface.as_deref().is_none_or(str::is_empty) => {
                return Err(ParamError { field: "drives.interface".into(), message: "SocketCAN needs an interface, e.g. \"can0\"".into() })
            }
            CanTransportKind::Cannelloni => {
                d.cannelloni(hardware)?;
            }
            _ => {}
        }
        if !hardware && d.transport == CanTransportKind::Socketcan {
            return Err(ParamError {
                field: "drives.transport".into(),
                message: "simulated drives speak cannelloni; SocketCAN is for hardware mode".into(),
            });
        }
        check_timeout("answer_timeout", self.answer_timeout)?;
        check_timeout("startup_timeout", self.startup_timeout)?;
        if let Some(p) = &self.pose {
            p.listen(hardware)?;
            p.sender()?;
            check_timeout("pose.timeout", p.timeout)?;
            check_positive("pose.rate", p.rate())?;
            if p.rate() > 10_000.0 {
                return Err(ParamError {
                    field: "pose.rate".into(),
                    message: format!("poses per second, at most 10000; got {}", p.rate()),
                });
            }
            if let Some(t) = p.silence_at {
                cohort_plant::params::check_non_negative("pose.silence_at", t)?;
            }
        }
        if let Some(f) = &self.netft {
            f.sensor(hardware)?;
            f.calibration_addresses()?;
            check_positive("netft.counts_per_force", f.counts_per_force)?;
            check_positive("netft.counts_per_torque", f.counts_per_torque)?;
            check_timeout("netft.timeout", f.timeout)?;
            cohort_plant::params::check_finite("netft.mount_angle", f.mount_angle)?;
            cohort_plant::params::check_non_negative("netft.status_at", f.status_at)?;
        }
        Ok(())
    }
}
