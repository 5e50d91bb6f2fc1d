//! Kinematic unicycles (thesis chapter 5; docs/control.md, Unicycle tracking with collision
//! avoidance; Formation and leader–follower): trajectory tracking with collision avoidance after
//! Mastellone et al., cooperative avoidance among robots, and formations.
//!
//! Every controller is pure: the time, the robot's pose and its neighbours' published positions
//! in, `(v, ω)` out, to be saturated by the plant. Deterministic; nothing allocates per tick.
//! The reference paths are the crate's general [`crate::reference`] signals.

pub mod avoidance;
pub mod formation;
pub mod law;
pub mod tracking;

pub use avoidance::{Avoidance, AvoidanceSpec, StaticObstacle, StaticObstacleSpec};
pub use formation::{AnchorSpec, FormationConfig, FormationController};
pub use law::{LawSpec, LawTrace, TrackingLaw};
pub use tracking::{TrackingConfig, TrackingController};

/// Forward speed `v` (m/s) and turn rate `ω` (rad/s), before the plant's saturation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UnicycleCommand {
    pub v: f64,
    pub omega: f64,
}

impl UnicycleCommand {
    /// `[v, ω]`: the values of a `CommandKind::UnicycleVelocity` command.
    pub fn values(&self) -> [f64; 2] {
        [self.v, self.omega]
    }
}
