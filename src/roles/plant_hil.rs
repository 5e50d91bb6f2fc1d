//! The plant's side of a hardware-in-the-loop run: it hosts the simulated devices of the
//! robots the IO process serves. Per tick: the devices measure the tick's state (the force
//! record goes out before the plant announces the tick), the plant waits for the IO
//! process's reading of the tick (so the drives have applied their torque for it), steps
//! with the torque the drives apply, and feeds the new state to the encoders.

use super::devices::{sim_config, DevicePlan};
use cohort_io::hil::{DriveCommand, SimArmDevices};
use cohort_io::netft::Faults;
use cohort_msgs::{unpack_sensing, SensorMsg};
use cohort_plant::hosted::{Command, CommandKind, PlantModel, Sensing};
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
    devices: SimArmDevices,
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

fn arm_state(plant: &PlantModel) -> Option<([f64; 2], [f64; 2], [f64; 2])> {
    match plant {
        PlantModel::Arm { arm, .. } => {
            let (q, qd, f) = (arm.q(), arm.qd(), arm.contact_force());
            Some(([q.x, q.y], [qd.x, qd.y], [f.x, f.y]))
        }
        _ => None,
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
        let mut robots = Vec::new();
        for e in &plan.agents {
            let spec = specs.get(e.agent).cloned().flatten().ok_or_else(|| format!("agent {} has no devices", e.agent))?;
            let devices =
                SimArmDevices::start(&sim_config(&spec, e)?).map_err(|err| format!("agent {}: simulated devices: {err}", e.agent))?;
            let netft = spec.netft.as_ref();
            robots.push(Robot {
                agent: e.agent,
                devices,
                readings: readings(e.agent)?,
                latest: None,
                drive_fault: spec.drives.fault_at.map(|t| (at(t), spec.drives.fault_drive)),
                sensor_status: netft.filter(|n| n.status != 0).map(|n| (at(n.status_at), n.status)),
            });
        }
        let hil = Hil { robots, lockstep, period: Duration::from_secs_f64(period), late: 0 };
        hil.feed(plant);
        Ok(hil)
    }

    pub fn serves(&self, agent: usize) -> bool {
        self.robots.iter().any(|r| r.agent == agent)
    }

    /// The devices measure the state of tick `k` (call before announcing the tick).
    pub fn measure(&self, k: u64, plant: &PlantModel) {
        let Some((q, _, f)) = arm_state(plant) else { return };
        for r in &self.robots {
            if r.drive_fault.is_some_and(|(t, _)| t == k) {
                let index = r.drive_fault.map_or(0, |(_, d)| d);
                r.devices.inject(DriveCommand::Fault { index, code: 0x2310 });
            }
            if let (Some((t, status)), Some(sensor)) = (r.sensor_status, r.devices.sensor()) {
                if t == k {
                    sensor.set_faults(Faults { status, ..Faults::default() });
                }
            }
            r.devices.measure_force(q, f);
        }
    }

    /// Waits for the IO process's reading of tick `k` of every robot (bounded), and puts it
    /// and the torque the drives now apply into the tick's view.
    pub fn collect(&mut self, k: u64, sensing: &mut [Sensing], applied: &mut [Option<Command>]) -> Result<(), String> {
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
            }
            let t = r.devices.joint_torques();
            applied[r.agent] = Some(Command { kind: CommandKind::ArmTorques, values: [t[0], t[1], 0.0, 0.0] });
        }
        Ok(())
    }

    /// The encoders read the state after the step.
    pub fn feed(&self, plant: &PlantModel) {
        let Some((q, qd, _)) = arm_state(plant) else { return };
        for r in &self.robots {
            r.devices.feed_joints(q, qd);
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
            let drives = r.devices.stop();
            out.push(serde_json::json!({
                "agent": r.agent,
                "drives_at_end": ends,
                "wire": drives.as_ref().map(|h| super::devices::wire_json(&h.wire)),
                "drives": drives.as_ref().map(|h| h.drives.iter().map(|c| serde_json::json!({"syncs": c.syncs, "rpdos_applied": c.rpdos_applied, "tpdos_sent": c.tpdos_sent, "heartbeats_sent": c.heartbeats_sent, "emcys_sent": c.emcys_sent, "malformed": c.malformed})).collect::<Vec<_>>()),
                "can_malformed": drives.as_ref().map(|h| h.link.malformed),
                "netft": sensor.map(|s| serde_json::json!({"records_sent": s.records_sent, "datagrams_sent": s.datagrams_sent, "starts": s.starts, "stops": s.stops})),
            }));
        }
        serde_json::Value::Array(out)
    }
}
