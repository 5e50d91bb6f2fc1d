//! The plant's side of a hardware-in-the-loop run: it hosts the simulated devices of the
//! robots the IO process serves. Per tick: the devices measure the tick's state (the force
//! record goes out before the plant announces the tick), the plant waits for the IO
//! process's reading of the tick (so the drives have applied their torque for it), steps
//! with the torque the drives apply, and feeds the new state to the encoders.

use super::devices::{sim_config, DevicePlan};
use cohort_io::hil::{DriveCommand, SimPoseSource, SimRobotDevices};
use cohort_io::netft::Faults;
use cohort_io::robot::DeviceView;
use cohort_msgs::{unpack_sensing, SensorMsg};
use cohort_plant::hosted::{Command, PlantModel, Sensing};
use cohort_plant::sensors::{NoiseConfig, Sensors};
use cohort_runtime::ipc::Inlet;
use cohort_scenario::{AgentIoSpec, Scenario};
use std::time::{Duration, Instant};

/// How long the plant keeps the simulated drives for the IO process's orderly end.
const RELEASE_WAIT: Duration = Duration::from_secs(3);
/// How long the drives are watched after the end: more than any heartbeat consumer time of
/// a real-time run (3 × the producer period), so a drive left watching would have spoken.
const QUIET_WATCH: Duration = Duration::from_millis(100);

struct Robot {
    agent: usize,
    /// Its bus: robots on one share their drives' host (and its wire report).
    bus: usize,
    devices: SimRobotDevices,
    /// Exact sensors: what the devices measure is the model's true state.
    truth: Sensors,
    /// That true reading of the state the devices hold now (read once per state, at
    /// [`Hil::feed`]; measured, compared and fed from here).
    state: Option<Sensing>,
    /// How far the IO process's base pose (a WMM's odometry) was from the true one: the
    /// largest and the last distance (m) and heading difference (rad).
    drift: Option<Drift>,
    /// Simulated motion capture of the base, to the IO process's pose input.
    mocap: Option<SimPoseSource>,
    readings: Inlet<SensorMsg>,
    latest: Option<SensorMsg>,
    /// Tick at which drive `.1` faults; tick from which the sensor reports status `.1`.
    drive_fault: Option<(u64, usize)>,
    sensor_status: Option<(u64, u32)>,
}

/// The simulated devices of every served robot.
pub struct Hil {
    robots: Vec<Robot>,
    lockstep: bool,
    period: Duration,
    /// Ticks the IO process's reading did not arrive in time for.
    pub late: u64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Drift {
    max_m: f64,
    max_rad: f64,
    last_m: f64,
    last_rad: f64,
}

impl Robot {
    /// What this robot's devices measure of the state they hold, and its true base pose.
    fn view(&self) -> Option<(DeviceView, Option<nalgebra::Vector3<f64>>)> {
        let truth = self.state.as_ref()?;
        let pose = match truth {
            Sensing::Wmm(o) => Some(nalgebra::Vector3::new(o.q[0], o.q[1], o.q[2])),
            _ => None,
        };
        DeviceView::of(truth).map(|v| (v, pose))
    }
}

impl Hil {
    /// Starts the devices of every robot in `plan`, already reading the plant's initial state;
    /// `readings(i)` subscribes to the IO process's sensor messages of agent `i`.
    pub fn start(
        scenario: &Scenario,
        plan: &DevicePlan,
        specs: &[Option<AgentIoSpec>],
        readings: impl Fn(usize) -> Result<Inlet<SensorMsg>, String>,
        plant: &PlantModel,
        lockstep: bool,
    ) -> Result<Hil, String> {
        let period = scenario.spec.period;
        let at = |t: f64| (t / period).round() as u64;
        let spec_of = |agent: usize| specs.get(agent).cloned().flatten().ok_or_else(|| format!("agent {agent} has no devices"));
        // The drives of each bus on one simulated bus (one socket, one thread).
        let mut devices_of: Vec<(usize, SimRobotDevices)> = Vec::new();
        for bus in &plan.buses {
            let configs = bus
                .iter()
                .map(|&a| sim_config(&spec_of(a)?, plan.endpoints(a).ok_or_else(|| format!("agent {a} has no endpoints"))?))
                .collect::<Result<Vec<_>, String>>()?;
            let started = SimRobotDevices::start_bus(&configs).map_err(|err| format!("agents {bus:?}: simulated devices: {err}"))?;
            devices_of.extend(bus.iter().copied().zip(started));
        }
        let mut robots = Vec::new();
        for e in &plan.agents {
            let spec = spec_of(e.agent)?;
            let k = devices_of.iter().position(|(a, _)| *a == e.agent).ok_or_else(|| format!("agent {} is on no bus", e.agent))?;
            let devices = devices_of.swap_remove(k).1;
            let netft = spec.netft.as_ref();
            let mocap = match (&spec.pose, e.pose) {
                (Some(p), Some(to)) => {
                    let every = (1.0 / (p.rate() * period)).round().max(1.0) as u64;
                    let source = SimPoseSource::start(to, every, p.silence_at.map(at));
                    Some(source.map_err(|err| format!("agent {}: simulated motion capture: {err}", e.agent))?)
                }
                _ => None,
            };
            robots.push(Robot {
                bus: e.bus,
                mocap,
                agent: e.agent,
                devices,
                truth: Sensors::new(NoiseConfig::default(), e.agent),
                state: None,
                drift: None,
                readings: readings(e.agent)?,
                latest: None,
                drive_fault: spec.drives.fault_at.map(|t| (at(t), spec.drives.fault_drive)),
                sensor_status: netft.filter(|n| n.status != 0).map(|n| (at(n.status_at), n.status)),
            });
        }
        let mut hil = Hil { robots, lockstep, period: Duration::from_secs_f64(period), late: 0 };
        hil.feed(plant);
        Ok(hil)
    }

    pub fn serves(&self, agent: usize) -> bool {
        self.robots.iter().any(|r| r.agent == agent)
    }

    /// The devices measure the state of tick `k` (call before announcing the tick).
    pub fn measure(&mut self, k: u64) {
        for r in self.robots.iter_mut() {
            let Some((view, pose)) = r.view() else { continue };
            if let (Some(m), Some(pose)) = (&mut r.mocap, pose) {
                m.step(k, pose);
            }
            if r.drive_fault.is_some_and(|(t, _)| t == k) {
                let index = r.drive_fault.map_or(0, |(_, d)| d);
                r.devices.inject(DriveCommand::Fault { index, code: 0x2310 });
            }
            if let (Some((t, status)), Some(sensor)) = (r.sensor_status, r.devices.sensor()) {
                if t == k {
                    sensor.set_faults(Faults { status, ..Faults::default() });
                }
            }
            r.devices.measure_force(view.link2_angle, view.force_world);
        }
    }

    /// Waits for the IO process's reading of tick `k` of every robot (bounded), and puts it
    /// and the torque the drives now apply into the tick's view.
    pub fn collect(&mut self, k: u64, plant: &PlantModel, sensing: &mut [Sensing], applied: &mut [Option<Command>]) -> Result<(), String> {
        let limit = if self.lockstep { cohort_runtime::timeouts::LOCKSTEP_DEVICE_WAIT } else { self.period };
        let deadline = Instant::now() + limit;
        for r in self.robots.iter_mut() {
            loop {
                let latest = &mut r.latest;
                r.readings.drain(|m| {
                    if m.stop == 0 && latest.is_none_or(|l| l.tick <= m.tick) {
                        *latest = Some(*m);
                    }
                })?;
                if r.latest.is_some_and(|m| m.tick >= k) {
                    break;
                }
                let now = Instant::now();
                if now >= deadline {
                    self.late += 1;
                    break;
                }
                r.readings.wait(Some((deadline - now).min(cohort_runtime::timeouts::WAIT_SLICE)))?;
            }
            if let Some(s) = r.latest.and_then(|m| unpack_sensing(m.kind, &m.sensed)) {
                sensing[r.agent] = s;
                // The base pose the robot's computer has (odometry) against the true one, on
                // the ticks whose reading is in (a late one is of an earlier state).
                let in_time = r.latest.is_some_and(|m| m.tick == k);
                if let (true, Sensing::Wmm(seen), Some(Sensing::Wmm(true_))) = (in_time, s, r.state) {
                    let (m, rad) = ((seen.q.fixed_rows::<2>(0) - true_.q.fixed_rows::<2>(0)).norm(), seen.q[2] - true_.q[2]);
                    let d = r.drift.get_or_insert_with(Drift::default);
                    *d = Drift { max_m: d.max_m.max(m), max_rad: d.max_rad.max(rad.abs()), last_m: m, last_rad: rad };
                }
            }
            // The drives' joint torques are the command in the model's order (wheel R, wheel
            // L, joint 1, joint 2 for a WMM; unused values zero).
            applied[r.agent] = Some(Command { kind: plant.command_kind(), values: r.devices.joint_torques() });
        }
        Ok(())
    }

    /// The encoders read the state after the step.
    pub fn feed(&mut self, plant: &PlantModel) {
        for r in self.robots.iter_mut() {
            r.state = Some(plant.sense(r.agent, &mut r.truth));
            if let Some((v, _)) = r.view() {
                r.devices.feed_joints(&v.q[..v.joints], &v.qd[..v.joints]);
            }
        }
    }

    /// Stops the devices — once the IO process has brought the drives to their orderly end
    /// (every drive NMT pre-operational), or after [`RELEASE_WAIT`] — then watches them for
    /// [`QUIET_WATCH`] more, as a drive would sit after the run: what they counted and how they
    /// were left, as JSON.
    pub fn finish(self) -> serde_json::Value {
        let begin = Instant::now();
        while !self.robots.iter().all(|r| r.devices.drives_released()) && begin.elapsed() < RELEASE_WAIT {
            std::thread::sleep(Duration::from_millis(2));
        }
        let emcys_at_end: Vec<Vec<u64>> =
            self.robots.iter().map(|r| r.devices.drive_ios().iter().map(|io| io.emcys_sent()).collect()).collect();
        std::thread::sleep(QUIET_WATCH);
        let mut out = Vec::new();
        // Each bus's host reports once, when its last robot lets it go: kept per bus.
        let mut hosts: Vec<(usize, cohort_io::hil::HostReport)> = Vec::new();
        let mut rows = Vec::new();
        for (r, emcys_before) in self.robots.into_iter().zip(emcys_at_end) {
            use cohort_io::cia402::{nmt_state_name, power_state_name};
            let ends: Vec<serde_json::Value> = r
                .devices
                .drive_ios()
                .iter()
                .zip(&emcys_before)
                .map(|(io, before)| {
                    serde_json::json!({
                        "power": io.power_state().map(power_state_name),
                        "nmt": io.nmt_state().map(nmt_state_name),
                        "emcys_after_end": io.emcys_sent() - before,
                    })
                })
                .collect();
            let sensor = r.devices.sensor_stats();
            let range = r.devices.drive_range();
            if let Some(h) = r.devices.stop() {
                hosts.push((r.bus, h));
            }
            rows.push((r.agent, r.bus, range, ends, sensor, r.mocap, r.drift));
        }
        for (agent, bus, range, ends, sensor, mocap, drift) in rows {
            let drives = hosts.iter().find(|(b, _)| *b == bus).map(|(_, h)| h);
            out.push(serde_json::json!({
                "agent": agent,
                "bus": bus,
                "drives_at_end": ends,
                "wire": drives.map(|h| super::devices::wire_json(&h.wire)),
                "drives": drives.map(|h| h.drives.get(range.clone()).unwrap_or_default().iter().map(|c| serde_json::json!({"syncs": c.syncs, "rpdos_applied": c.rpdos_applied, "tpdos_sent": c.tpdos_sent, "heartbeats_sent": c.heartbeats_sent, "emcys_sent": c.emcys_sent, "malformed": c.malformed})).collect::<Vec<_>>()),
                "can_malformed": drives.map(|h| h.link.malformed),
                "motion_capture": mocap.as_ref().map(|m| serde_json::json!({"sent": m.counts().0, "send_errors": m.counts().1})),
                "base_pose": drift.map(|d| serde_json::json!({"error_max_m": d.max_m, "error_end_m": d.last_m, "heading_error_max_rad": d.max_rad, "heading_error_end_rad": d.last_rad})),
                "netft": sensor.map(|s| serde_json::json!({"records_sent": s.records_sent, "datagrams_sent": s.datagrams_sent, "starts": s.starts, "stops": s.stops})),
            }));
        }
        serde_json::Value::Array(out)
    }
}
