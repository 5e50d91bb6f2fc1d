//! The processes of a run, each a thin loop around a pure core: the plant (physics, sensing,
//! the record) and one agent per robot. `cohort launch` starts them as `cohort role …`.

pub mod agent;
mod checkpoint;
pub mod devices;
pub mod io;
pub mod plan;
pub mod plant;
mod plant_hil;
pub mod publication;

pub use plan::{Placement, Role, RunPlan};

use cohort_runtime::realtime::RealtimeRequest;
use cohort_scenario::{IoMode, Scenario, ScenarioError};
use std::path::{Path, PathBuf};

/// What a process of a run works from: the plan, the scenario it carries, and this role's
/// real-time request.
pub struct RoleArgs {
    pub scenario: Scenario,
    /// The run's iceoryx2 prefix.
    pub prefix: String,
    /// The run's directory (record, histograms, the plan).
    pub out: PathBuf,
    pub realtime: RealtimeRequest,
    /// Busy-poll instead of sleeping on events (isolated cores only).
    pub spin: bool,
    pub io: IoMode,
    /// A lock-step run: waits between processes are bounded generously, not by a period.
    pub lockstep: bool,
    /// Ticks the run will release.
    pub ticks: u64,
    /// Lock-step: poll this long for the next message before sleeping (zero in real time).
    pub poll: std::time::Duration,
    /// The served robots' device endpoints, when an IO process serves any.
    pub devices: Option<devices::DevicePlan>,
    pub live: Option<plan::LivePlan>,
    pub stop_on_record_failure: bool,
}

impl RoleArgs {
    pub fn from_plan(plan: RunPlan, role: Role) -> Result<Self, String> {
        Ok(RoleArgs {
            scenario: plan.scenario()?,
            realtime: plan.realtime(role),
            poll: plan.poll(),
            prefix: plan.prefix,
            out: plan.out,
            spin: plan.spin,
            io: plan.io,
            lockstep: plan.lockstep,
            ticks: plan.ticks,
            devices: plan.devices,
            live: plan.live,
            stop_on_record_failure: plan.stop_on_record_failure,
        })
    }
}

/// Common start of every child: Ctrl-C in the terminal reaches the whole process group, but
/// only the supervisor acts on it (it stops the run in order); a child whose supervisor dies
/// is killed by the kernel, so no orphan keeps shared memory alive.
pub fn child_setup() {
    // SAFETY: plain signal-disposition and prctl calls with constant arguments.
    unsafe {
        libc::signal(libc::SIGINT, libc::SIG_IGN);
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
    }
}

/// Loads a scenario with the launch's period override (the supervisor's one load of a run).
pub fn load(path: &Path, period: Option<f64>) -> Result<Scenario, ScenarioError> {
    let mut s = Scenario::load(path)?;
    if let Some(p) = period {
        s.spec.period = p;
    }
    Ok(s)
}

impl RoleArgs {
    /// How long to wait for a sample the scheduler has already seen to reach this process
    /// (delivery to subscribers is one after another): see [`cohort_runtime::timeouts`].
    pub fn seen_sample_wait(&self) -> std::time::Duration {
        if self.lockstep {
            cohort_runtime::timeouts::LOCKSTEP_SEEN_SAMPLE_WAIT
        } else {
            cohort_runtime::timeouts::REALTIME_SEEN_SAMPLE_WAIT
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_scenario_cap_is_what_the_tick_can_name() {
        assert_eq!(cohort_scenario::MAX_AGENTS, cohort_runtime::tick::AgentSet::CAPACITY);
    }
}
