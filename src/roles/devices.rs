//! The devices of a run with an IO process: where each served robot's sockets are (chosen by
//! the supervisor on loopback for hardware-in-the-loop, taken from the scenario for
//! hardware), carried by the run plan to the plant and the IO process; and the io crate's
//! configurations built from the scenario's `[agents.io]`.

use cohort_io::cia402::{MasterConfig, SimDriveConfig};
use cohort_io::netft::{CalibrationSource, CountsPerUnit, NetFtConfig, SimClock, SimConfig};
use cohort_io::robot::RobotCodec;
use cohort_io::station::{ForceSensorConfig, JointMap, RobotConfig, SensorMount, StationConfig, TransportConfig};
use cohort_plant::hosted::PlantModel;
use cohort_scenario::{AgentIoSpec, CalibrationKind, CanTransportKind, IoMode, Scenario};
use serde::{Deserialize, Serialize};
use std::net::{SocketAddr, TcpListener, UdpSocket};
use std::time::Duration;

/// Where one served robot's devices are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Endpoints {
    pub agent: usize,
    /// The IO process's cannelloni socket (SocketCAN: unused).
    pub master: Option<SocketAddr>,
    /// The drives' cannelloni socket (the gateway's, or the simulated drives').
    pub drives: Option<SocketAddr>,
    /// The Net F/T's RDT socket, and its TCP calibration endpoints.
    pub netft: Option<SocketAddr>,
    pub netft_http: Option<SocketAddr>,
    pub netft_calinfo: Option<SocketAddr>,
    /// Where the IO process listens for the robot's external base poses.
    #[serde(default)]
    pub pose: Option<SocketAddr>,
    /// The bus its drives are on (an index into [`DevicePlan::buses`]), and its place there.
    #[serde(default)]
    pub bus: usize,
    #[serde(default)]
    pub slot: usize,
}

/// Every served robot's endpoints, and which robots share a bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DevicePlan {
    pub hardware: bool,
    pub agents: Vec<Endpoints>,
    /// Per bus, the agents on it in slot order.
    #[serde(default)]
    pub buses: Vec<Vec<usize>>,
}

impl DevicePlan {
    /// The endpoints of agent `agent`.
    pub fn endpoints(&self, agent: usize) -> Option<&Endpoints> {
        self.agents.iter().find(|e| e.agent == agent)
    }
}

fn free_udp() -> Result<SocketAddr, String> {
    UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()).map_err(|e| format!("loopback port: {e}"))
}

fn free_tcp() -> Result<SocketAddr, String> {
    TcpListener::bind("127.0.0.1:0").and_then(|s| s.local_addr()).map_err(|e| format!("loopback port: {e}"))
}

impl DevicePlan {
    /// The plan for `mode` (`None` when no agent is served).
    pub fn make(scenario: &Scenario, mode: IoMode) -> Result<Option<DevicePlan>, String> {
        let served = scenario.io_plan(mode);
        if served.iter().all(Option::is_none) {
            return Ok(None);
        }
        let hardware = mode == IoMode::Hardware;
        scenario.check_buses(mode).map_err(|e| scenario.error(e).to_string())?;
        let buses = scenario.io_buses(mode);
        // Hardware in the loop: one pair of loopback sockets per bus, shared by its robots.
        let mut sockets: Vec<(SocketAddr, SocketAddr)> = Vec::new();
        if !hardware {
            for _ in &buses {
                sockets.push((free_udp()?, free_udp()?));
            }
        }
        let place = |agent: usize| {
            buses.iter().enumerate().find_map(|(b, on)| on.iter().position(|&a| a == agent).map(|slot| (b, slot))).unwrap_or((0, 0))
        };
        let mut agents = Vec::new();
        for (agent, spec) in served.iter().enumerate() {
            let Some(spec) = spec else { continue };
            let e = if hardware {
                let (master, drives) = match spec.drives.transport {
                    CanTransportKind::Cannelloni => {
                        spec.drives.cannelloni(true).map_err(|e| scenario.error(e.under(&format!("agents[{agent}].io"))).to_string())?
                    }
                    CanTransportKind::Socketcan => (None, None),
                };
                let netft = match &spec.netft {
                    Some(n) => n.sensor(true).map_err(|e| scenario.error(e.under(&format!("agents[{agent}].io"))).to_string())?,
                    None => None,
                };
                // A real sensor serves calibration on its own address (web port 80, TCP
                // 49151) unless the scenario says where.
                let (http, calinfo) = match &spec.netft {
                    Some(n) => {
                        n.calibration_addresses().map_err(|e| scenario.error(e.under(&format!("agents[{agent}].io"))).to_string())?
                    }
                    None => (None, None),
                };
                use cohort_io::netft::calibration::{CALINFO_PORT, HTTP_PORT};
                let on_sensor = |given: Option<SocketAddr>, port: u16| given.or_else(|| netft.map(|a| SocketAddr::new(a.ip(), port)));
                let (netft_http, netft_calinfo) = (on_sensor(http, HTTP_PORT), on_sensor(calinfo, CALINFO_PORT));
                let pose = match &spec.pose {
                    Some(p) => {
                        if p.rate.is_some() || p.silence_at.is_some() {
                            log::warn!("agents[{agent}].io.pose: rate and silence_at are for simulated motion capture (--io hil); ignored in hardware mode");
                        }
                        p.listen(true).map_err(|e| scenario.error(e.under(&format!("agents[{agent}].io"))).to_string())?
                    }
                    None => None,
                };
                let (bus, slot) = place(agent);
                Endpoints { agent, master, drives, netft, netft_http, netft_calinfo, pose, bus, slot }
            } else {
                let netft = spec.netft.as_ref().map(|_| free_udp()).transpose()?;
                let tcp = |k: CalibrationKind| spec.netft.as_ref().filter(|n| n.calibration == k).map(|_| free_tcp()).transpose();
                let (bus, slot) = place(agent);
                let (master, drives) = sockets[bus];
                Endpoints {
                    agent,
                    bus,
                    slot,
                    master: Some(master),
                    drives: Some(drives),
                    netft,
                    netft_http: tcp(CalibrationKind::Http)?,
                    netft_calinfo: tcp(CalibrationKind::Tcp)?,
                    pose: spec.pose.as_ref().map(|_| free_udp()).transpose()?,
                }
            };
            agents.push(e);
        }
        Ok(Some(DevicePlan { hardware, agents, buses }))
    }
}

fn joints(spec: &AgentIoSpec) -> Vec<JointMap> {
    let d = &spec.drives;
    d.signs().iter().zip(d.gears()).zip(d.offsets()).map(|((&sign, gear), offset)| JointMap { sign, gear, offset }).collect()
}

fn counts(spec: &AgentIoSpec) -> Result<CountsPerUnit, String> {
    let n = spec.netft.as_ref().ok_or("no Net F/T configured")?;
    CountsPerUnit::si(n.counts_per_force, n.counts_per_torque).map_err(|e| format!("netft counts: {e}"))
}

/// Device supervision in a lock-step run: ticks are not physical time, so a heartbeat, a
/// TPDO or a force record is late only after as long as the scheduler waits for an agent.
pub const LOCKSTEP_SUPERVISION: Duration = cohort_runtime::timeouts::LOCKSTEP_DEVICE_WAIT;

/// The IO process's view of one bus and the robots on it (`robots`, in slot order: each
/// robot's devices and endpoints; the bus-wide keys are the first robot's, which the scenario
/// checked the others agree on). Each sensor's calibration is read from it here when the
/// scenario says so (bounded by a 2 s timeout). In a lock-step run (`lockstep`) the
/// supervision timeouts are at least [`LOCKSTEP_SUPERVISION`]; `hardware`: real drives (their
/// default torque limit is their rated torque).
pub fn station_config(robots: &[(&AgentIoSpec, &Endpoints)], lockstep: bool, hardware: bool) -> Result<StationConfig, String> {
    let floor = |t: f64| {
        let t = Duration::from_secs_f64(t);
        if lockstep {
            t.max(LOCKSTEP_SUPERVISION)
        } else {
            t
        }
    };
    let &(spec, e) = robots.first().ok_or("a bus without robots")?;
    let d = &spec.drives;
    let transport = match d.transport {
        CanTransportKind::Socketcan => TransportConfig::SocketCan { interface: d.interface.clone().unwrap_or_default() },
        CanTransportKind::Cannelloni => TransportConfig::Cannelloni {
            local: e.master.ok_or("no local cannelloni address")?,
            remote: e.drives.ok_or("no remote cannelloni address")?,
        },
    };
    let nodes: Vec<u8> = robots.iter().flat_map(|(r, _)| r.drives.node_ids().iter().copied()).collect();
    let mut master = MasterConfig::new(&nodes);
    let per_drive = robots.iter().enumerate().flat_map(|(robot, (r, _))| r.drives.node_ids().iter().map(move |_| (robot, &r.drives)));
    for (m, (robot, rd)) in master.drives.iter_mut().zip(per_drive) {
        m.robot = robot;
        m.counts_per_rev = rd.counts_per_rev;
        // Only for a drive without 0x6076.
        m.rated_torque_mnm = rd.rated_torque.map(|nm| (nm * 1e3).round().max(1.0) as u32);
    }
    master.heartbeat_producer_ms = d.heartbeat_ms;
    master.heartbeat_timeout = floor(d.heartbeat_timeout);
    // The drives' watch on the master's own heartbeat (0x1016): three producer periods, as
    // long as the master's supervision in a lock-step run.
    let consumer = Duration::from_millis(3 * u64::from(d.heartbeat_ms));
    master.consumer_timeout = if lockstep { consumer.max(LOCKSTEP_SUPERVISION) } else { consumer };
    master.pdo_timeout = floor(d.pdo_timeout);
    master.torque_limit_permille = d.torque_limit(hardware);
    let mut configs = Vec::with_capacity(robots.len());
    for &(spec, e) in robots {
        let force = match &spec.netft {
            None => None,
            Some(n) => {
                let sensor = e.netft.ok_or("no Net F/T address")?;
                let source = match n.calibration {
                    CalibrationKind::Given => CalibrationSource::Configured(counts(spec)?),
                    CalibrationKind::Http => CalibrationSource::Http(e.netft_http.ok_or("no Net F/T web address")?),
                    CalibrationKind::Tcp => CalibrationSource::Tcp(e.netft_calinfo.ok_or("no Net F/T calibration address")?),
                };
                let calibration = source
                    .resolve(cohort_runtime::timeouts::CALIBRATION_WAIT)
                    .map_err(|e| format!("Net F/T {sensor}: calibration from {}: {e}", source.endpoint()))?;
                let mut client = NetFtConfig::new(sensor, calibration);
                client.silence_timeout = floor(n.timeout);
                Some(ForceSensorConfig { client, tare: n.tare })
            }
        };
        configs.push(RobotConfig { joints: joints(spec), force });
    }
    Ok(StationConfig { transport, master, robots: configs, answer_timeout: Duration::from_secs_f64(spec.answer_timeout) })
}

/// Agent `agent`'s codec: its kind's mapping of readings to sensing, with the sensor's mount
/// and, for a WMM, its wheel geometry and the starting pose its odometry begins from (the
/// scenario's: in hardware mode, the robot must start there).
pub fn robot_codec(model: &PlantModel, agent: usize, spec: &AgentIoSpec) -> Result<RobotCodec, String> {
    let mount = SensorMount { angle: spec.netft.as_ref().map_or(0.0, |n| n.mount_angle) };
    match model {
        PlantModel::Arm { .. } => Ok(RobotCodec::arm(mount)),
        PlantModel::Collective { plant, .. } => {
            let (params, state) = (plant.config().agents.get(agent), plant.state().agents.get(agent));
            let (params, state) = params.zip(state).ok_or_else(|| format!("agent {agent}: no such robot"))?;
            Ok(RobotCodec::wmm(params, nalgebra::Vector3::new(state.q[0], state.q[1], state.q[2]), mount))
        }
        PlantModel::Unicycles { .. } => Err(format!("agent {agent}: a unicycle has no devices to map")),
    }
}

/// The simulated devices the plant hosts for one robot (hardware-in-the-loop).
pub fn sim_config(spec: &AgentIoSpec, e: &Endpoints) -> Result<cohort_io::hil::SimRobotConfig, String> {
    let d = &spec.drives;
    let drives = d
        .node_ids()
        .iter()
        .map(|&n| SimDriveConfig {
            rated_torque_mnm: (d.sim_rated_torque() * 1e3).round() as u32,
            counts_per_rev: d.counts_per_rev,
            ..SimDriveConfig::new(n)
        })
        .collect();
    let force = match &spec.netft {
        None => None,
        Some(n) => {
            let mut c = SimConfig::loopback(counts(spec)?);
            c.rdt_bind = e.netft.ok_or("no Net F/T address")?;
            c.http_bind = e.netft_http;
            c.calinfo_bind = e.netft_calinfo;
            // One record per plant step: the reading of that step, reproducibly.
            c.clock = SimClock::External;
            Some((c, SensorMount { angle: n.mount_angle }))
        }
    };
    Ok(cohort_io::hil::SimRobotConfig {
        drives,
        joints: joints(spec),
        can_local: e.drives.ok_or("no drives address")?,
        can_peer: e.master.ok_or("no master address")?,
        force,
        wire_log: 0,
    })
}

/// The master's contract as simulated drives received it (kernel arrival times), in ms, as
/// `devices_sim.json` and `cohort device drives` give it.
pub fn wire_json(w: &cohort_io::cia402::WireReport) -> serde_json::Value {
    let ms = |ns: u64| ns as f64 * 1e-6;
    serde_json::json!({
        "measured_ms": w.start_ns.zip(w.end_ns).map(|(a, b)| ms(b.saturating_sub(a))),
        "ended": w.end_ns.is_some(),
        "syncs": w.syncs,
        "heartbeats": w.heartbeats,
        "sync_gap_max_ms": ms(w.sync_gap_max_ns),
        "heartbeat_gap_max_ms": ms(w.heartbeat_gap_max_ns),
        "sync_gap_at_ms": ms(w.sync_gap_at_ns),
        "heartbeat_gap_at_ms": ms(w.heartbeat_gap_at_ns),
        "unstamped_frames": w.unstamped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A calibration endpoint that does not answer is named in the error — the endpoint, not
    /// the sensor's RDT port.
    #[test]
    fn a_calibration_failure_names_its_endpoint() {
        let closed = free_tcp().unwrap(); // bound and released: nothing listens there now
        let rdt = free_udp().unwrap();
        for (kind, want) in [
            (CalibrationKind::Tcp, format!("READCALINFO at tcp {closed}")),
            (CalibrationKind::Http, format!("http://{closed}/netftapi2.xml")),
        ] {
            let spec = AgentIoSpec {
                netft: Some(cohort_scenario::NetFtSpec { calibration: kind, ..cohort_scenario::NetFtSpec::default() }),
                ..AgentIoSpec::default()
            };
            let e = Endpoints {
                agent: 0,
                master: Some(free_udp().unwrap()),
                drives: Some(free_udp().unwrap()),
                netft: Some(rdt),
                netft_http: Some(closed),
                netft_calinfo: Some(closed),
                pose: None,
                bus: 0,
                slot: 0,
            };
            let err = station_config(&[(&spec, &e)], false, false).expect_err("nothing answers there");
            assert!(err.contains(&want) && err.starts_with(&format!("Net F/T {rdt}: calibration from")), "{err}");
        }
    }
}
