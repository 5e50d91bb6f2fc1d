//! The plant as the runtime hosts it: one [`PlantModel`] whatever the case study, driven by
//! fixed-size [`Command`]s and read through per-agent [`Sensing`] (state vs command interfaces).

mod model;
mod spec;

pub use model::{PlantModel, PlantStatus};
pub use spec::{ArmSpec, Elbow as ElbowSpec, PayloadSpec, PlantKind, PlantSpec, RobotSpec};

use crate::sensors::{ArmObservation, WmmObservation};
use nalgebra::{SVector, Vector2, Vector3, Vector4};

/// What a command drives; it fixes how many of [`Command::values`] are used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandKind {
    /// A WMM's motor torques `[τ_R, τ_L, τ_1, τ_2]`, N·m.
    WmmTorques,
    /// A fixed-base arm's joint torques `[τ_1, τ_2]`, N·m.
    ArmTorques,
    /// A unicycle's `[v, ω]`, m/s and rad/s.
    UnicycleVelocity,
}

impl CommandKind {
    /// How many values a command of this kind has (never zero).
    #[allow(clippy::len_without_is_empty)]
    pub fn len(self) -> usize {
        match self {
            CommandKind::WmmTorques => 4,
            CommandKind::ArmTorques | CommandKind::UnicycleVelocity => 2,
        }
    }

    /// The safe command: zero torque, or standing still.
    pub fn safe(self) -> Command {
        Command { kind: self, values: [0.0; 4] }
    }
}

/// A fixed-size command; unused trailing values are zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    pub kind: CommandKind,
    pub values: [f64; 4],
}

impl Command {
    pub fn wmm(tau: [f64; 4]) -> Self {
        Command { kind: CommandKind::WmmTorques, values: tau }
    }

    pub fn arm(tau: [f64; 2]) -> Self {
        Command { kind: CommandKind::ArmTorques, values: [tau[0], tau[1], 0.0, 0.0] }
    }

    pub fn unicycle(v: f64, omega: f64) -> Self {
        Command { kind: CommandKind::UnicycleVelocity, values: [v, omega, 0.0, 0.0] }
    }

    /// The used values.
    pub fn as_slice(&self) -> &[f64] {
        &self.values[..self.kind.len()]
    }
}

/// The most plain values any robot kind's sensing has ([`Sensing::values`]).
pub const MAX_SENSING_LEN: usize = 15;

/// An agent's own sensor readings at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sensing {
    Wmm(WmmObservation),
    Arm(ArmObservation),
    /// A unicycle's pose `(x, y, φ)`.
    Unicycle(Vector3<f64>),
}

impl Sensing {
    /// The inverse of [`Sensing::values`]: `kind`'s readings from the first
    /// [`PlantKind::sensing_len`] values (`None` when there are fewer).
    pub fn from_values(kind: PlantKind, v: &[f64]) -> Option<Sensing> {
        if v.len() < kind.sensing_len() {
            return None;
        }
        Some(match kind {
            PlantKind::Collective => Sensing::Wmm(WmmObservation {
                q: SVector::<f64, 7>::from_column_slice(&v[..7]),
                zd: Vector4::from_column_slice(&v[7..11]),
                pin_force_world: Vector2::new(v[11], v[12]),
                pin_force_link2: Vector2::new(v[13], v[14]),
            }),
            PlantKind::Arm => Sensing::Arm(ArmObservation {
                q: Vector2::new(v[0], v[1]),
                qd: Vector2::new(v[2], v[3]),
                contact_force: Vector2::new(v[4], v[5]),
            }),
            PlantKind::Unicycles => Sensing::Unicycle(Vector3::new(v[0], v[1], v[2])),
        })
    }

    /// The kind of plant whose robots sense this.
    pub fn kind(&self) -> PlantKind {
        match self {
            Sensing::Wmm(_) => PlantKind::Collective,
            Sensing::Arm(_) => PlantKind::Arm,
            Sensing::Unicycle(_) => PlantKind::Unicycles,
        }
    }

    /// The readings as plain values in message order (`q, ż, F_world, F_link2` for a WMM;
    /// `q, q̇, F` for the arm; the pose for a unicycle) and how many are used.
    pub fn values(&self) -> ([f64; MAX_SENSING_LEN], usize) {
        let mut v = [0.0; MAX_SENSING_LEN];
        match self {
            Sensing::Wmm(o) => {
                v[..7].copy_from_slice(o.q.as_slice());
                v[7..11].copy_from_slice(o.zd.as_slice());
                v[11..13].copy_from_slice(o.pin_force_world.as_slice());
                v[13..15].copy_from_slice(o.pin_force_link2.as_slice());
                (v, 15)
            }
            Sensing::Arm(o) => {
                v[..2].copy_from_slice(o.q.as_slice());
                v[2..4].copy_from_slice(o.qd.as_slice());
                v[4..6].copy_from_slice(o.contact_force.as_slice());
                (v, 6)
            }
            Sensing::Unicycle(p) => {
                v[..3].copy_from_slice(p.as_slice());
                (v, 3)
            }
        }
    }
}
