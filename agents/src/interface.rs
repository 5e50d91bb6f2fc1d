//! The one interface every controller presents to the runtime (state vs command, as in
//! ros2_control): an [`Observation`] in, a fixed-size [`Command`] out, plus a [`Publication`]
//! for the neighbours. Commands are checked by [`CommandGuard`] before they may leave: a value
//! over its limit is saturated at the limit and counted, as a drive does; only what cannot be
//! applied at all (not finite, the wrong kind, none) is refused.

pub use cohort_plant::hosted::{Command, CommandKind, Sensing};
use std::fmt;

/// Why a command was refused; the refusal is reported and the actuator goes to its safe state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    NotFinite {
        index: usize,
    },
    WrongKind {
        expected: CommandKind,
        got: CommandKind,
    },
    /// The controller could not compute a command (e.g. a singular configuration).
    NoCommand,
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Refusal::NotFinite { index } => write!(f, "command value {index} is not finite"),
            Refusal::WrongKind { expected, got } => write!(f, "command of kind {got:?} where {expected:?} is expected"),
            Refusal::NoCommand => write!(f, "the controller produced no command"),
        }
    }
}

/// Checks every command against its kind and per-value magnitude limits before it is sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandGuard {
    pub kind: CommandKind,
    /// `|values[i]| <= limits[i]` after the guard; `f64::INFINITY` for none.
    pub limits: [f64; 4],
}

/// A command the guard let through, and which of its values it saturated (bit `i`: value `i`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guarded {
    pub command: Command,
    pub saturated: u8,
}

impl CommandGuard {
    pub fn new(kind: CommandKind, limits: [f64; 4]) -> Self {
        CommandGuard { kind, limits }
    }

    /// Refuses a command of the wrong kind or with a non-finite value; saturates each value
    /// over its limit at the limit (keeping its sign).
    pub fn check(&self, c: &Command) -> Result<Guarded, Refusal> {
        if c.kind != self.kind {
            return Err(Refusal::WrongKind { expected: self.kind, got: c.kind });
        }
        let mut out = *c;
        let mut saturated = 0u8;
        for index in 0..c.kind.len() {
            let (value, limit) = (c.values[index], self.limits[index]);
            if !value.is_finite() {
                return Err(Refusal::NotFinite { index });
            }
            if value.abs() > limit {
                out.values[index] = limit.copysign(value);
                saturated |= 1 << index;
            }
        }
        Ok(Guarded { command: out, saturated })
    }
}

/// What an agent tells its neighbours each tick; fixed size so it can live in shared memory.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Publication {
    /// The tick whose observation this describes.
    pub tick: u64,
    /// Base pose `(x, y, φ)` (for unicycles: the robot pose).
    pub pose: [f64; 3],
    /// Base point velocity, m/s.
    pub velocity: [f64; 2],
    /// EE position and velocity (WMM and arm); zero otherwise.
    pub ee: [f64; 2],
    pub ee_velocity: [f64; 2],
    /// `false` once the agent has put itself into its safe state.
    pub healthy: bool,
}

/// How many plain values a [`Publication`] has ([`Publication::values`]).
pub const PUBLICATION_LEN: usize = 11;

impl Publication {
    /// The one plain layout of a publication, as the record keeps it and replay reads it:
    /// tick, pose (3), velocity (2), EE (2), EE velocity (2), healthy (1 or 0).
    pub fn values(&self) -> [f64; PUBLICATION_LEN] {
        let [x, y, phi] = self.pose;
        let ([vx, vy], [ex, ey], [evx, evy]) = (self.velocity, self.ee, self.ee_velocity);
        [self.tick as f64, x, y, phi, vx, vy, ex, ey, evx, evy, f64::from(u8::from(self.healthy))]
    }

    /// The inverse of [`Publication::values`]; `None` for a row that holds no publication
    /// (a NaN tick: nothing heard yet) or is too short.
    pub fn from_values(v: &[f64]) -> Option<Publication> {
        let v: &[f64; PUBLICATION_LEN] = v.get(..PUBLICATION_LEN)?.try_into().ok()?;
        (!v[0].is_nan()).then(|| Publication {
            tick: v[0] as u64,
            pose: [v[1], v[2], v[3]],
            velocity: [v[4], v[5]],
            ee: [v[6], v[7]],
            ee_velocity: [v[8], v[9]],
            healthy: v[10] != 0.0,
        })
    }
}

/// Everything an agent may use at tick `tick`: its own sensors, its neighbours' latest
/// publications (indexed by agent; `None` until first heard; its own slot is ignored) and
/// which agents the runtime holds out.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    pub tick: u64,
    /// `tick × period`, s.
    pub time: f64,
    pub own: &'a Sensing,
    pub neighbours: &'a [Option<Publication>],
    /// Bit `j`: the runtime holds agent `j` out this tick (faulted, dead, or late past its
    /// hold budget). The runtime's word on membership: a controller drops exactly these
    /// neighbours, and takes one back when its bit clears.
    pub out: u64,
    /// Bit `j`: agent `j` is out for good (faulted or dead); a subset of `out`.
    pub faulted: u64,
}

/// The membership bits of agents `indices` (bit `j` for agent `j`; an index beyond 63 names no
/// bit: a scenario has at most 64 agents, none is folded onto another).
pub fn agent_mask(indices: impl IntoIterator<Item = usize>) -> u64 {
    indices.into_iter().fold(0, |m, j| m | 1u64.checked_shl(j as u32).unwrap_or(0))
}

impl Observation<'_> {
    /// Agent `j` is out (see [`Observation::out`]).
    pub fn is_out(&self, j: usize) -> bool {
        j < 64 && self.out & (1 << j) != 0
    }

    /// Agent `j` is out for good (see [`Observation::faulted`]).
    pub fn is_faulted(&self, j: usize) -> bool {
        j < 64 && self.faulted & (1 << j) != 0
    }
}

/// Why a controller cannot go on with the collective it has. A halt for good
/// ([`Halt::latches`]) makes the runtime fault the agent and name the reason, so a lone
/// survivor never just refuses in silence; a pause only makes its actuators safe while it
/// lasts, and the agent stays in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Halt {
    /// Too few partners are left in for good: one grasp point cannot give the payload's pose.
    TooFewPartners,
    /// Too few partners are in right now, but some are only out for lateness and may come
    /// back: pause (safe state) until they do.
    PartnersOut,
    /// The devices behind the agent's readings faulted (its IO process is stopping the
    /// drives): no command can be trusted from such a reading.
    DevicesFaulted,
}

impl Halt {
    /// The reason's code on the wire (never 0: 0 means no halt).
    pub const fn code(self) -> u32 {
        match self {
            Halt::TooFewPartners => 1,
            Halt::DevicesFaulted => 2,
            Halt::PartnersOut => 3,
        }
    }

    pub fn from_code(code: u32) -> Option<Halt> {
        [Halt::TooFewPartners, Halt::DevicesFaulted, Halt::PartnersOut].into_iter().find(|h| h.code() == code)
    }

    /// `true`: for good (the agent is faulted); `false`: a pause.
    pub const fn latches(self) -> bool {
        !matches!(self, Halt::PartnersOut)
    }
}

impl fmt::Display for Halt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Halt::TooFewPartners => write!(f, "too few partners left in to carry the payload (one grasp point cannot give its pose)"),
            Halt::DevicesFaulted => write!(f, "its devices faulted (the IO process is stopping its drives)"),
            Halt::PartnersOut => write!(f, "paused: too few partners in until those out for lateness are back"),
        }
    }
}

/// A controller hosted by the runtime: deterministic, allocation-free in [`Controller::step`].
pub trait Controller: Send {
    /// The command for this tick, or `None` when no safe command exists (reported as a refusal).
    fn step(&mut self, obs: &Observation<'_>) -> Option<Command>;
    /// What to publish for the neighbours after this tick's step.
    fn publication(&self) -> Publication;
    /// The command kind this controller produces.
    fn kind(&self) -> CommandKind;
    /// Bit `j` set: this agent has given up on neighbour `j` (out, or unhealthy).
    fn lost_neighbours(&self) -> u64 {
        0
    }
    /// Asked when [`Controller::step`] gave no command: `Some` when the controller cannot go
    /// on at all (the agent is then faulted with this reason), `None` for a one-tick refusal.
    fn halted(&self) -> Option<Halt> {
        None
    }
    /// Named values of the last step worth recording (errors, set-points), fixed capacity.
    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::default()
    }
}

/// Up to eight named scalars a controller exposes per tick for records and plots.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Diagnostics {
    pub len: usize,
    pub names: [&'static str; 8],
    pub values: [f64; 8],
}

impl Diagnostics {
    pub fn push(&mut self, name: &'static str, value: f64) {
        if self.len < 8 {
            self.names[self.len] = name;
            self.values[self.len] = value;
            self.len += 1;
        }
    }

    pub fn iter(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        self.names[..self.len].iter().copied().zip(self.values[..self.len].iter().copied())
    }
}

/// The outcome of one agent tick: what may be sent, and what was refused or saturated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutcome {
    /// The checked command; `None` when refused (the actuator then takes its safe state).
    pub command: Option<Command>,
    pub refusal: Option<Refusal>,
    /// The controller halted (no command, and none will come): the agent is to be faulted.
    pub halt: Option<Halt>,
    /// Bit `i`: value `i` of the command was saturated at its limit.
    pub saturated: u8,
    pub publication: Publication,
}

/// A controller behind its command guard: the piece every agent process runs each tick.
pub struct Agent {
    controller: Box<dyn Controller>,
    guard: CommandGuard,
    refusals: u64,
    saturations: u64,
}

impl Agent {
    pub fn new(controller: Box<dyn Controller>, limits: [f64; 4]) -> Self {
        let guard = CommandGuard::new(controller.kind(), limits);
        Agent { controller, guard, refusals: 0, saturations: 0 }
    }

    /// Steps the controller and checks its command; a refusal is counted and reported; a
    /// controller that halted is not refused but says why it stopped.
    pub fn tick(&mut self, obs: &Observation<'_>) -> TickOutcome {
        let checked = match self.controller.step(obs) {
            Some(c) => self.guard.check(&c),
            None => match self.controller.halted() {
                Some(h) => {
                    let publication = self.controller.publication();
                    return TickOutcome { command: None, refusal: None, halt: Some(h), saturated: 0, publication };
                }
                None => Err(Refusal::NoCommand),
            },
        };
        let publication = self.controller.publication();
        match checked {
            Ok(g) => {
                self.saturations += u64::from(g.saturated != 0);
                TickOutcome { command: Some(g.command), refusal: None, halt: None, saturated: g.saturated, publication }
            }
            Err(r) => {
                self.refusals += 1;
                TickOutcome { command: None, refusal: Some(r), halt: None, saturated: 0, publication }
            }
        }
    }

    /// Commands refused so far.
    pub fn refusals(&self) -> u64 {
        self.refusals
    }

    /// Commands with a value saturated at its limit so far.
    pub fn saturations(&self) -> u64 {
        self.saturations
    }

    pub fn guard(&self) -> &CommandGuard {
        &self.guard
    }

    pub fn controller(&self) -> &dyn Controller {
        self.controller.as_ref()
    }
}

#[cfg(test)]
mod publication_tests {
    use super::*;

    #[test]
    fn publications_round_trip_through_their_values() {
        let p =
            Publication { tick: 9, pose: [1.0, 2.0, 3.0], velocity: [4.0, -5.0], ee: [6.0, 7.0], ee_velocity: [8.0, 9.5], healthy: true };
        assert_eq!(Publication::from_values(&p.values()), Some(p));
        let sick = Publication { healthy: false, ..p };
        assert_eq!(Publication::from_values(&sick.values()), Some(sick));
        assert_eq!(Publication::from_values(&[f64::NAN; PUBLICATION_LEN]), None, "nothing heard yet");
        assert_eq!(Publication::from_values(&p.values()[..10]), None, "too short");
    }
}

#[cfg(test)]
mod guard_tests {
    use super::*;

    fn torques(v: [f64; 4]) -> Command {
        Command { kind: CommandKind::WmmTorques, values: v }
    }

    #[test]
    fn over_limit_values_are_saturated_with_their_sign_and_flagged() {
        let g = CommandGuard::new(CommandKind::WmmTorques, [40.0, 40.0, 10.0, f64::INFINITY]);
        let out = g.check(&torques([53.0, -41.0, 10.0, -1e9])).unwrap();
        assert_eq!(out.command.values, [40.0, -40.0, 10.0, -1e9], "at the limit, never zeroed");
        assert_eq!(out.saturated, 0b0011, "exactly at the limit is not saturated");
        let calm = g.check(&torques([1.0, -2.0, 3.0, 4.0])).unwrap();
        assert_eq!((calm.command, calm.saturated), (torques([1.0, -2.0, 3.0, 4.0]), 0));
    }

    #[test]
    fn only_what_cannot_be_applied_is_refused() {
        let g = CommandGuard::new(CommandKind::WmmTorques, [40.0; 4]);
        for (bad, index) in [(f64::NAN, 0), (f64::INFINITY, 2), (f64::NEG_INFINITY, 3)] {
            let mut v = [1.0; 4];
            v[index] = bad;
            assert_eq!(g.check(&torques(v)), Err(Refusal::NotFinite { index }), "{bad}");
        }
        let wrong = Command { kind: CommandKind::ArmTorques, values: [0.0; 4] };
        assert!(matches!(g.check(&wrong), Err(Refusal::WrongKind { .. })));
    }

    #[test]
    fn an_agent_counts_saturations_and_refusals_apart() {
        struct Fixed(Vec<Option<Command>>);
        impl Controller for Fixed {
            fn step(&mut self, _: &Observation<'_>) -> Option<Command> {
                self.0.pop().flatten()
            }
            fn publication(&self) -> Publication {
                Publication::default()
            }
            fn kind(&self) -> CommandKind {
                CommandKind::WmmTorques
            }
        }
        // Popped from the end: fine, saturated, non-finite, none.
        let script = vec![None, Some(torques([f64::NAN; 4])), Some(torques([99.0, 0.0, 0.0, 0.0])), Some(torques([1.0; 4]))];
        let mut a = Agent::new(Box::new(Fixed(script)), [40.0; 4]);
        let own = Sensing::Unicycle(nalgebra::Vector3::zeros());
        let obs = Observation { tick: 0, time: 0.0, own: &own, neighbours: &[], out: 0, faulted: 0 };
        let outcomes: Vec<TickOutcome> = (0..4).map(|_| a.tick(&obs)).collect();
        assert_eq!(outcomes[1].saturated, 1);
        assert_eq!(outcomes[1].command.map(|c| c.values[0]), Some(40.0));
        assert!(outcomes[2].command.is_none() && outcomes[3].refusal == Some(Refusal::NoCommand));
        assert_eq!((a.saturations(), a.refusals()), (1, 2));
    }
}
