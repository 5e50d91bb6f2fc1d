//! The in-process closed loop: plant and agents stepped in one thread, in exactly the order
//! the multi-process runtime uses, so that both produce the same numbers bit for bit.
//!
//! Tick `k` (simulated time `t_k = k·T`):
//! 1. the plant publishes every agent's sensing of state `k` (noise drawn per agent, in
//!    agent order);
//! 2. each live agent steps on its sensing and the neighbour publications of tick `k−1`
//!    (tick 0: none), producing its checked command `k` and its publication `k`;
//! 3. the plant advances state `k → k+1` holding the commands of tick `k−1` (tick 0: safe),
//!    one period of command delay as on real drives;
//! 4. commands `k` become the held commands, publications `k` what neighbours see next.
//!
//! A killed agent computes and publishes nothing more: its held command is the safe one and
//! its neighbours keep seeing its last publication, growing stale. From the next tick on it
//! is out (as the runtime's tick says), and its neighbours drop it. An agent whose controller
//! halts (a lone survivor) is faulted the same way: its halting answer is not applied.

use crate::{FaultKind, Scenario, ScenarioError, Setup};
use cohort_agents::interface::{agent_mask, Agent, Halt, Observation, Publication, TickOutcome};
use cohort_plant::collective::PlantFault;
use cohort_plant::hosted::{Command, PlantModel, Sensing};
use cohort_plant::sensors::Sensors;

/// What the plant side knows at tick `k`, just before it advances: exactly what the plant
/// process of a multi-process run has at that moment, so both record the same.
pub struct TickView<'a> {
    pub tick: u64,
    pub time: f64,
    /// The plant at state `k` (before it advances).
    pub plant: &'a PlantModel,
    pub sensing: &'a [Sensing],
    /// The commands applied from state `k` to `k+1` (computed at tick `k−1`; `None`: safe).
    pub applied: &'a [Option<Command>],
    /// `true`: the agent's actuators are held in their safe state (it is out, or paused).
    pub safe: &'a [bool],
    /// The agent's membership this tick: 0 in, 1 out for lateness (real time), 2 faulted.
    pub out: &'a [u8],
    /// Bit `j` of entry `i`: agent `i` has given up on agent `j`, as of tick `lost_as_of`.
    pub lost: &'a [u64],
    pub lost_as_of: u64,
    /// The publications the agents saw at this tick (those of tick `k−1`, stale for the dead).
    pub seen: &'a [Option<Publication>],
    /// `true`: agent `i`'s command of tick `k−1` arrived and is the one applied (`false` at
    /// tick 0, for the dead, and for a real-time deadline miss, when the previous one holds).
    pub fresh: &'a [bool],
    /// `true`: the command applied was refused by agent `i`'s guard (so its actuators are in
    /// their safe state), or had a value saturated at its limit.
    pub refused: &'a [bool],
    pub saturated: &'a [bool],
}

/// Anything that watches a run tick by tick.
pub trait Observer {
    fn on_tick(&mut self, view: &TickView<'_>);
}

/// A scenario's plant and agents, closed in one thread.
pub struct ClosedLoop {
    plant: PlantModel,
    agents: Vec<Agent>,
    sensors: Vec<Sensors>,
    sensing: Vec<Sensing>,
    outcomes: Vec<Option<TickOutcome>>,
    held: Vec<Option<Command>>,
    seen: Vec<Option<Publication>>,
    alive: Vec<bool>,
    /// `(tick, agent)` kills still to come.
    kills: Vec<(u64, usize)>,
    /// Lost-neighbour masks reported with the commands now held (tick `k−1`).
    lost: Vec<u64>,
    lost_next: Vec<u64>,
    safe: Vec<bool>,
    fresh: Vec<bool>,
    refused: Vec<bool>,
    saturated: Vec<bool>,
    /// Agents whose controller halted for good: the tick and why.
    halts: Vec<Option<(u64, Halt)>>,
    /// Membership as the runtime's tick would give it (0 in, 2 faulted: dead or halted).
    out: Vec<u8>,
    tick: u64,
}

impl ClosedLoop {
    pub fn new(scenario: &Scenario) -> Result<Self, ScenarioError> {
        let Setup { plant, agents, sensors } = scenario.setup()?;
        let n = agents.len();
        // Placeholders, overwritten at the start of every tick (no noise is drawn for them).
        let sensing = (0..n).map(|i| plant.sense(i, &mut Sensors::new(Default::default(), i))).collect();
        let period = scenario.spec.period;
        let mut kills: Vec<(u64, usize)> = scenario
            .spec
            .faults
            .iter()
            // A frozen agent answers no more either: in one thread the two are the same.
            .filter(|f| matches!(f.kind, FaultKind::Kill | FaultKind::Freeze))
            .map(|f| (f.tick(period), f.agent))
            .collect();
        kills.sort();
        Ok(ClosedLoop {
            plant,
            agents,
            sensors,
            sensing,
            outcomes: vec![None; n],
            held: vec![None; n],
            seen: vec![None; n],
            alive: vec![true; n],
            kills,
            lost: vec![0; n],
            lost_next: vec![0; n],
            safe: vec![false; n],
            fresh: vec![false; n],
            refused: vec![false; n],
            saturated: vec![false; n],
            halts: vec![None; n],
            out: vec![0; n],
            tick: 0,
        })
    }

    pub fn tick_count(&self) -> u64 {
        self.tick
    }

    pub fn plant(&self) -> &PlantModel {
        &self.plant
    }

    pub fn agents(&self) -> &[Agent] {
        &self.agents
    }

    /// Each agent's halt, if its controller halted: the tick and the reason.
    pub fn halts(&self) -> &[Option<(u64, Halt)>] {
        &self.halts
    }

    /// The publications the agents will see at the next tick.
    pub fn seen(&self) -> &[Option<Publication>] {
        &self.seen
    }

    /// Every agent's sensing of the last tick run.
    pub fn sensing(&self) -> &[Sensing] {
        &self.sensing
    }

    /// Runs one tick (see the module doc for the order). Allocation-free.
    pub fn step(&mut self, observer: &mut dyn Observer) -> Result<(), PlantFault> {
        let k = self.tick;
        let time = k as f64 * self.plant.period();
        for i in 0..self.agents.len() {
            self.sensing[i] = self.plant.sense(i, &mut self.sensors[i]);
        }
        while let Some(&(at, agent)) = self.kills.first() {
            if at > k {
                break;
            }
            self.alive[agent] = false;
            self.kills.remove(0);
        }
        // Out this tick: what the runtime's tick message would say (faulted since the last;
        // in one thread nobody is ever late, so out and faulted are the same).
        let out = agent_mask((0..self.out.len()).filter(|&j| self.out[j] != 0));
        for i in 0..self.agents.len() {
            if !self.alive[i] {
                self.outcomes[i] = None;
                continue;
            }
            let obs = Observation { tick: k, time, own: &self.sensing[i], neighbours: &self.seen, out, faulted: out };
            self.outcomes[i] = Some(self.agents[i].tick(&obs));
            self.lost_next[i] = self.agents[i].controller().lost_neighbours();
        }
        observer.on_tick(&TickView {
            tick: k,
            time,
            plant: &self.plant,
            sensing: &self.sensing,
            applied: &self.held,
            safe: &self.safe,
            out: &self.out,
            lost: &self.lost,
            lost_as_of: k.saturating_sub(1),
            seen: &self.seen,
            fresh: &self.fresh,
            refused: &self.refused,
            saturated: &self.saturated,
        });
        self.plant.step(&self.held)?;
        for i in 0..self.agents.len() {
            let halt = self.outcomes[i].and_then(|o| o.halt);
            if let Some(h) = halt {
                // Its halting answer is never applied, nor what it reported with it, as in the
                // runtime; for good: faulted, no more steps, safe from the next tick.
                self.lost_next[i] = self.lost[i];
                if h.latches() {
                    self.halts[i] = Some((k, h));
                    self.alive[i] = false;
                    self.outcomes[i] = None;
                }
            }
            if halt.is_some_and(|h| !h.latches()) {
                // A pause: safe for one tick, still in.
                self.fresh[i] = false;
                self.held[i] = None;
                self.safe[i] = true;
                self.refused[i] = false;
                self.saturated[i] = false;
                continue;
            }
            self.fresh[i] = self.outcomes[i].is_some();
            match &self.outcomes[i] {
                Some(o) => {
                    self.safe[i] = false;
                    self.held[i] = o.command;
                    self.seen[i] = Some(o.publication);
                    self.refused[i] = o.command.is_none();
                    self.saturated[i] = o.saturated != 0;
                }
                None => {
                    self.held[i] = None;
                    self.safe[i] = true;
                    self.out[i] = 2;
                    self.refused[i] = false;
                    self.saturated[i] = false;
                }
            }
        }
        self.lost.copy_from_slice(&self.lost_next);
        self.tick += 1;
        Ok(())
    }

    /// Runs `ticks` ticks.
    pub fn run(&mut self, ticks: u64, observer: &mut dyn Observer) -> Result<(), PlantFault> {
        for _ in 0..ticks {
            self.step(observer)?;
        }
        Ok(())
    }
}

/// An observer that does nothing (throughput runs).
pub struct Quiet;

impl Observer for Quiet {
    fn on_tick(&mut self, _: &TickView<'_>) {}
}
