//! What each robot's actuators went through, tick by tick — held, safe, refused, saturated,
//! neighbours dropped and taken back — and whether the run diverged. Every run reports these;
//! an unplanned loss of control fails it (`control_lost`).

use crate::closed_loop::TickView;
use crate::Scenario;
use cohort_plant::hosted::PlantModel;
use cohort_plant::wmm::positions;

/// A state this far from the world's origin, m (or a non-finite one), is not a robot on a lab
/// floor any more: the run has diverged.
pub const DIVERGED_DISTANCE: f64 = 1e3;

/// One agent's degraded ticks. `held`: the previous command again (none arrived in time);
/// `safe`: the safe state (faulted, dead, halted, paused or out for lateness); `refused`: a
/// refused command, fresh or held over a miss (its actuators at zero); `saturated`: a command with a value at its limit; `unplanned_safe`:
/// ticks in the safe state the scenario did not plan (its own fault not yet injected);
/// `neighbour_drops`/`neighbour_returns`: neighbours it gave up on and took back.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Degradation {
    pub held: u64,
    pub safe: u64,
    pub refused: u64,
    pub saturated: u64,
    pub unplanned_safe: u64,
    pub neighbour_drops: u64,
    pub neighbour_returns: u64,
}

impl Degradation {
    /// Ticks this agent's robot was out of control and the scenario did not plan it: safe
    /// unplanned, or on a refused command.
    pub fn control_lost(&self) -> u64 {
        self.unplanned_safe + self.refused
    }

    /// Anything at all to report.
    pub fn any(&self) -> bool {
        *self != Degradation::default()
    }
}

/// The first tick the state left the floor, and what left it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Divergence {
    pub tick: u64,
    pub what: String,
    pub value: f64,
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "DIVERGED at tick {}: {} reached {:.3e} m (more than {DIVERGED_DISTANCE} m from the origin)",
            self.tick, self.what, self.value
        )
    }
}

/// Counts every agent's degraded ticks and watches for divergence.
pub struct DegradationLog {
    agents: Vec<Degradation>,
    /// Per agent, the tick its planned fault is injected (`u64::MAX`: none).
    planned_from: Vec<u64>,
    last_lost: Vec<u64>,
    diverged: Option<Divergence>,
}

impl DegradationLog {
    pub fn new(scenario: &Scenario) -> Self {
        let s = &scenario.spec;
        let mut planned_from = vec![u64::MAX; s.agents.len()];
        for f in &s.faults {
            if let Some(p) = planned_from.get_mut(f.agent) {
                *p = (*p).min(f.tick(s.period));
            }
        }
        DegradationLog {
            agents: vec![Degradation::default(); s.agents.len()],
            planned_from,
            last_lost: vec![0; s.agents.len()],
            diverged: None,
        }
    }

    /// Takes `other`'s counts (a log of the same scenario) without allocating.
    pub fn copy_state_from(&mut self, other: &DegradationLog) {
        self.agents.copy_from_slice(&other.agents);
        self.last_lost.copy_from_slice(&other.last_lost);
        // Set once, when the state leaves the floor: copied that once (the one allocation).
        if self.diverged.is_none() && other.diverged.is_some() {
            self.diverged.clone_from(&other.diverged);
        }
    }

    pub fn agents(&self) -> &[Degradation] {
        &self.agents
    }

    pub fn diverged(&self) -> Option<&Divergence> {
        self.diverged.as_ref()
    }

    /// Unplanned ticks out of control, over every agent.
    pub fn control_lost(&self) -> u64 {
        self.agents.iter().map(Degradation::control_lost).sum()
    }

    pub fn on_tick(&mut self, v: &TickView<'_>) {
        for (i, d) in self.agents.iter_mut().enumerate() {
            // One class per tick: safe, then refused (fresh or held over a miss: either way the
            // actuators are at zero), then held.
            if v.safe[i] {
                d.safe += 1;
                d.unplanned_safe += u64::from(v.tick < self.planned_from[i]);
            } else if v.refused[i] {
                d.refused += 1;
            } else if v.tick > 0 && !v.fresh[i] {
                d.held += 1;
            }
            d.saturated += u64::from(v.saturated[i]);
            let (was, now) = (self.last_lost[i], v.lost[i]);
            d.neighbour_drops += u64::from((now & !was).count_ones());
            d.neighbour_returns += u64::from((was & !now).count_ones());
            self.last_lost[i] = now;
        }
        if self.diverged.is_none() {
            if let Some((what, value)) = farthest(v.plant).filter(|(_, x)| !(x.abs() <= DIVERGED_DISTANCE)) {
                self.diverged = Some(Divergence { tick: v.tick, what: what.to_string(), value });
            }
        }
    }
}

/// A coordinate of the plant's state, named only when it is reported (no allocation per tick).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Coordinate {
    Payload(char),
    Agent(usize, char),
}

impl std::fmt::Display for Coordinate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Coordinate::Payload(c) => write!(f, "payload {c}"),
            Coordinate::Agent(i, c) => write!(f, "agent {i} {c}"),
        }
    }
}

/// The coordinate of the plant's state farthest from the origin (NaN wins), and whose it is;
/// `None` for an arm, whose links bound it (a non-finite arm state faults the plant).
fn farthest(plant: &PlantModel) -> Option<(Coordinate, f64)> {
    let mut worst: Option<(Coordinate, f64)> = None;
    let mut see = |what: Coordinate, x: f64| {
        if worst.is_none_or(|(_, w)| x.is_nan() || (!w.is_nan() && x.abs() > w.abs())) {
            worst = Some((what, x));
        }
    };
    match plant {
        PlantModel::Collective { plant, .. } => {
            let st = plant.state();
            if let Some(p) = st.payload {
                see(Coordinate::Payload('x'), p.pose.x);
                see(Coordinate::Payload('y'), p.pose.y);
            }
            for (i, a) in st.agents.iter().enumerate() {
                let axle = positions(&plant.config().agents[i], &a.q).axle;
                see(Coordinate::Agent(i, 'x'), axle.x);
                see(Coordinate::Agent(i, 'y'), axle.y);
            }
        }
        PlantModel::Unicycles { robots, .. } => {
            for (i, r) in robots.iter().enumerate() {
                let p = r.pose().position();
                see(Coordinate::Agent(i, 'x'), p.x);
                see(Coordinate::Agent(i, 'y'), p.y);
            }
        }
        PlantModel::Arm { .. } => {}
    }
    worst
}
