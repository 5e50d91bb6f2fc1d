//! The one interface every controller presents to the runtime (state vs command, as in
//! ros2_control): an [`Observation`] in, a fixed-size [`Command`] out, plus a [`Publication`]
//! for the neighbours. Commands are checked by [`CommandGuard`] before they may leave.

pub use cohort_plant::hosted::{Command, CommandKind, Sensing};
use std::fmt;

/// Why a command was refused; the refusal is reported and the actuator goes to its safe state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    NotFinite {
        index: usize,
    },
    OverLimit {
        index: usize,
        value: f64,
        limit: f64,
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
            Refusal::OverLimit { index, value, limit } => write!(f, "command value {index} = {value} exceeds the limit {limit}"),
            Refusal::WrongKind { expected, got } => write!(f, "command of kind {got:?} where {expected:?} is expected"),
            Refusal::NoCommand => write!(f, "the controller produced no command"),
        }
    }
}

/// Checks every command against its kind and per-value magnitude limits before it is sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandGuard {
    pub kind: CommandKind,
    /// `|values[i]| <= limits[i]`; `f64::INFINITY` for none.
    pub limits: [f64; 4],
}

impl CommandGuard {
    pub fn new(kind: CommandKind, limits: [f64; 4]) -> Self {
        CommandGuard { kind, limits }
    }

    pub fn check(&self, c: &Command) -> Result<Command, Refusal> {
        if c.kind != self.kind {
            return Err(Refusal::WrongKind { expected: self.kind, got: c.kind });
        }
        for (index, (&value, &limit)) in c.as_slice().iter().zip(&self.limits).enumerate() {
            if !value.is_finite() {
                return Err(Refusal::NotFinite { index });
            }
            if value.abs() > limit {
                return Err(Refusal::OverLimit { index, value, limit });
            }
        }
        Ok(*c)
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

/// Everything an agent may use at tick `tick`: its own sensors and its neighbours' latest
/// publications (indexed by agent; `None` until first heard; its own slot is ignored).
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    pub tick: u64,
    /// `tick × period`, s.
    pub time: f64,
    pub own: &'a Sensing,
    pub neighbours: &'a [Option<Publication>],
}

/// A controller hosted by the runtime: deterministic, allocation-free in [`Controller::step`].
pub trait Controller: Send {
    /// The command for this tick, or `None` when no safe command exists (reported as a refusal).
    fn step(&mut self, obs: &Observation<'_>) -> Option<Command>;
    /// What to publish for the neighbours after this tick's step.
    fn publication(&self) -> Publication;
    /// The command kind this controller produces.
    fn kind(&self) -> CommandKind;
    /// Bit `j` set: this agent has given up on neighbour `j` (silent or unhealthy).
    fn lost_neighbours(&self) -> u64 {
        0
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

/// The outcome of one agent tick: what may be sent, and what was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutcome {
    /// The checked command; `None` when refused (the actuator then takes its safe state).
    pub command: Option<Command>,
    pub refusal: Option<Refusal>,
    pub publication: Publication,
}

/// A controller behind its command guard: the piece every agent process runs each tick.
pub struct Agent {
    controller: Box<dyn Controller>,
    guard: CommandGuard,
    refusals: u64,
}

impl Agent {
    pub fn new(controller: Box<dyn Controller>, limits: [f64; 4]) -> Self {
        let guard = CommandGuard::new(controller.kind(), limits);
        Agent { controller, guard, refusals: 0 }
    }

    /// Steps the controller and checks its command; a refusal is counted and reported.
    pub fn tick(&mut self, obs: &Observation<'_>) -> TickOutcome {
        let checked = match self.controller.step(obs) {
            Some(c) => self.guard.check(&c),
            None => Err(Refusal::NoCommand),
        };
        let publication = self.controller.publication();
        match checked {
            Ok(c) => TickOutcome { command: Some(c), refusal: None, publication },
            Err(r) => {
                self.refusals += 1;
                TickOutcome { command: None, refusal: Some(r), publication }
            }
        }
    }

    /// Commands refused so far.
    pub fn refusals(&self) -> u64 {
        self.refusals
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
