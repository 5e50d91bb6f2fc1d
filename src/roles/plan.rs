//! The run plan: what the supervisor resolves once — the validated scenario with the launch's
//! overrides, the mode, the tick count, the IPC prefix and run directory, each role's
//! real-time placement, the devices' endpoints — written to `plan.json` in the run directory.
//! Every child reads it (`cohort role … --plan FILE`) and builds only what it runs.

use super::devices::DevicePlan;
use cohort_runtime::realtime::RealtimeRequest;
use cohort_scenario::{IoMode, Scenario};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

pub const PLAN_FILE: &str = "plan.json";
/// Where the plant leaves its live view's `ws://` address for the supervisor to print.
pub const LIVE_URL_FILE: &str = "live.url";

/// Where one role runs: its `SCHED_FIFO` priority and CPU, if any.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Placement {
    pub priority: Option<i32>,
    pub cpu: Option<usize>,
}

/// Which process a child is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Plant,
    Io,
    Agent(usize),
}

/// Everything every process of a run is told.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunPlan {
    /// The scenario file, for messages, and its text as validated by the supervisor.
    pub scenario_file: String,
    pub scenario_text: String,
    /// The control period, s (the scenario's, or the launch's `--period`).
    pub period: f64,
    /// Ticks the run releases.
    pub ticks: u64,
    /// The run's iceoryx2 prefix and its directory.
    pub prefix: String,
    pub out: PathBuf,
    pub lockstep: bool,
    /// Busy-poll instead of sleeping on events (isolated cores only).
    pub spin: bool,
    /// Lock-step: poll this long for the next message before sleeping, µs.
    pub poll_us: u64,
    pub io: IoMode,
    /// The served robots' device endpoints (`None`: no IO process).
    pub devices: Option<DevicePlan>,
    pub plant: Placement,
    pub io_process: Placement,
    pub agents: Placement,
    /// Serve the record live (the plant's writer thread) over the Foxglove WebSocket protocol.
    #[serde(default)]
    pub live: Option<LivePlan>,
    /// Stop the run when the record cannot be written (`--on-record-failure stop`).
    #[serde(default)]
    pub stop_on_record_failure: bool,
    /// What the run takes of the machine, as checked before it started.
    pub resources: cohort_runtime::resources::Needs,
}

/// `--live HOST:PORT` and `--live-rate HZ`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LivePlan {
    pub addr: String,
    pub rate_hz: f64,
}

impl RunPlan {
    pub fn path(&self) -> PathBuf {
        self.out.join(PLAN_FILE)
    }

    pub fn write(&self) -> Result<PathBuf, String> {
        let path = self.path();
        let text = serde_json::to_string_pretty(self).map_err(|e| format!("run plan: {e}"))?;
        std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(path)
    }

    pub fn read(path: &Path) -> Result<RunPlan, String> {
        // The plan carries the scenario text (at most 1 MiB) and a little more.
        let text = cohort_scenario::text_file::read_text(path, 4 * cohort_scenario::Scenario::MAX_FILE_BYTES)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// The scenario as the run uses it (not validated again: the supervisor did).
    pub fn scenario(&self) -> Result<Scenario, String> {
        let mut s = Scenario::from_validated(&self.scenario_text, &self.scenario_file).map_err(|e| e.to_string())?;
        s.spec.period = self.period;
        Ok(s)
    }

    /// What `role` asks of the operating system.
    pub fn realtime(&self, role: Role) -> RealtimeRequest {
        let p = match role {
            Role::Plant => self.plant,
            Role::Io => self.io_process,
            Role::Agent(_) => self.agents,
        };
        RealtimeRequest { lock_memory: true, priority: p.priority, cpu: p.cpu }
    }

    /// Lock-step: how long to poll before sleeping (real time: never).
    pub fn poll(&self) -> Duration {
        Duration::from_micros(if self.lockstep { self.poll_us } else { 0 })
    }
}

/// The scenario of a finished run, for the tools that read it: the `scenario.toml` beside its
/// record (a copy the user may edit, e.g. to replay the observations through other gains), with
/// the launch's overrides from its plan (e.g. `--period`), when it has one.
pub fn scenario_of_run(dir: &Path) -> Result<Scenario, String> {
    let mut s = Scenario::load(&dir.join("scenario.toml")).map_err(|e| e.to_string())?;
    let plan = dir.join(PLAN_FILE);
    if plan.is_file() {
        s.spec.period = RunPlan::read(&plan)?.period;
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plan_round_trips_and_gives_the_scenario_with_its_overrides() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/s09_force_control.toml")).unwrap();
        let dir = std::env::temp_dir().join(format!("cohort-plan-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let plan = RunPlan {
            scenario_file: "s09.toml".into(),
            scenario_text: text,
            period: 2e-3,
            ticks: 7,
            prefix: "p_".into(),
            out: dir.clone(),
            lockstep: true,
            spin: false,
            poll_us: 60,
            io: IoMode::Hil,
            devices: None,
            plant: Placement { priority: Some(70), cpu: Some(1) },
            io_process: Placement::default(),
            agents: Placement { priority: Some(60), cpu: None },
            live: Some(LivePlan { addr: "127.0.0.1:0".into(), rate_hz: 30.0 }),
            stop_on_record_failure: true,
            resources: cohort_runtime::resources::Needs::of(&cohort_runtime::resources::RunShape {
                agents: 1,
                plant: true,
                io_process: true,
                live: true,
            }),
        };
        let back = RunPlan::read(&plan.write().unwrap()).unwrap();
        assert_eq!(back, plan);
        assert_eq!(back.scenario().unwrap().spec.period, 2e-3);
        assert_eq!(back.realtime(Role::Agent(3)).priority, Some(60));
        assert_eq!(back.poll(), Duration::from_micros(60));
        std::fs::remove_dir_all(dir).unwrap();
    }
}
