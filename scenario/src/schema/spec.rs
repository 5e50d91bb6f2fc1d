//! The scenario file (TOML): the plant's world, one entry per agent (its robot and its
//! controller), injected faults and the pass criteria of docs/scenarios.md. Data only.

use super::io_spec::{AgentIoSpec, IoSpec};
use super::runtime_spec::RuntimeSpec;
use cohort_agents::controllers::ControllerSpec;
use cohort_plant::hosted::{PlantSpec, RobotSpec};
pub use cohort_plant::obstacle::ObstacleZone;
use serde::Deserialize;

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// Case id, e.g. `S5`.
    pub id: String,
    pub title: String,
    #[serde(default)]
    pub description: String,
    /// Simulated duration, s.
    pub duration: f64,
    /// Control period, s.
    #[serde(default = "default_period")]
    pub period: f64,
    pub plant: PlantSpec,
    /// Static obstacles, known to the controllers in advance.
    #[serde(default)]
    pub obstacles: Vec<ObstacleZone>,
    pub agents: Vec<AgentSpec>,
    #[serde(default)]
    pub faults: Vec<FaultSpec>,
    #[serde(default)]
    pub criteria: CriteriaSpec,
    /// `[io]`: whether an IO process serves the agents with an `[agents.io]` table.
    #[serde(default)]
    pub io: IoSpec,
    /// `[runtime]`: the hold budget and re-admission policy of real-time runs.
    #[serde(default)]
    pub runtime: RuntimeSpec,
}

fn default_period() -> f64 {
    1e-3
}

/// `[[agents]]`: one robot and the controller that drives it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSpec {
    #[serde(default)]
    pub name: Option<String>,
    pub robot: RobotSpec,
    pub controller: ControllerSpec,
    /// Per-value command magnitude limits (torques N·m, or v m/s and ω rad/s); a value beyond
    /// its limit is saturated at it and counted, as a drive does.
    #[serde(default)]
    pub limits: Option<Vec<f64>>,
    /// `[agents.io]`: this robot's devices, used when the run's IO mode is not `off`.
    #[serde(default)]
    pub io: Option<AgentIoSpec>,
}

/// What goes wrong, and when.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    pub agent: usize,
    /// Simulated time of the fault, s.
    pub at: f64,
    pub kind: FaultKind,
}

impl FaultSpec {
    /// The tick the fault takes effect at, in a loop of `period` seconds.
    pub fn tick(&self, period: f64) -> u64 {
        (self.at / period).round() as u64
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FaultKind {
    /// The agent's process dies: it computes and publishes nothing more; its drives go to
    /// zero torque and its robot stays in the plant as a passive body.
    Kill,
    /// The agent's process is stopped (SIGSTOP): alive but silent. In-process it is a kill;
    /// across processes it is caught by missed deadlines rather than by process death.
    Freeze,
}

/// A bound that must hold from `after` seconds on.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bound {
    pub max: f64,
    #[serde(default)]
    pub after: f64,
}

/// A bound that must hold again within `within` seconds of an event.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recovery {
    pub max: f64,
    pub within: f64,
}

/// Force regulation against a wall (S9).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactCriteria {
    /// Steady-state force error as a fraction of the set-point.
    pub force_error: f64,
    /// The steady state is the last `window` seconds.
    pub window: f64,
}

/// Losing an agent (S11).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultCriteria {
    /// Every surviving agent notices within this many periods.
    pub detection_periods: u64,
    /// Payload error bound over the whole run.
    pub payload_error_throughout: f64,
    /// And back below this within `within` seconds of the fault.
    pub recovery: Recovery,
}

/// `[criteria]`: what passing means (docs/scenarios.md, `[criteria]`); absent entries are not
/// checked.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CriteriaSpec {
    /// Payload position error vs its reference, m.
    #[serde(default)]
    pub payload_error: Option<Bound>,
    /// Every robot's base-point error vs its base reference, m.
    #[serde(default)]
    pub base_error: Option<Bound>,
    /// Every robot's EE error vs its EE reference, m.
    #[serde(default)]
    pub ee_error: Option<Bound>,
    /// Every internal force's deviation from its set-point, N.
    #[serde(default)]
    pub internal_force: Option<Bound>,
    /// Every robot's position error vs its own tracking reference, m.
    #[serde(default)]
    pub tracking_error: Option<Bound>,
    /// Every follower's distance from its slot next to its leader's true pose, m.
    #[serde(default)]
    pub formation_error: Option<Bound>,
    /// No robot point ever closer than this to an obstacle centre, m.
    #[serde(default)]
    pub obstacle_distance: Option<f64>,
    /// No two robots ever closer than this, m.
    #[serde(default)]
    pub robot_distance: Option<f64>,
    /// Tracking error back under `max` within `within` s of the reference leaving every
    /// obstacle's detection region.
    #[serde(default)]
    pub recovery: Option<Recovery>,
    /// Applied speeds within the robots' limits (unicycles).
    #[serde(default)]
    pub speed_limits: bool,
    /// Agent-ticks of control lost without a planned fault that the run may have (default 0).
    #[serde(default)]
    pub control_lost: Option<f64>,
    #[serde(default)]
    pub contact: Option<ContactCriteria>,
    #[serde(default)]
    pub fault: Option<FaultCriteria>,
}
