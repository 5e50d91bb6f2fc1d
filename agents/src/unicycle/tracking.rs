//! One unicycle tracking a configured path while avoiding static obstacles and its neighbours
//! (docs/control.md, Unicycle tracking with collision avoidance; thesis §5.2 and §5.3: the
//! neighbours are moving obstacles).

use super::avoidance::{AvoidanceSpec, StaticObstacleSpec};
use super::law::{LawSpec, LawTrace, TrackingLaw};
use super::UnicycleCommand;
use crate::reference::{PathSpec, PointPath};
use cohort_plant::params::ParamError;
use nalgebra::{Vector2, Vector3};
use serde::Deserialize;

/// Configuration of a [`TrackingController`]; unknown keys rejected.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackingConfig {
    /// The reference point `(x_d(t), y_d(t))` (no `psi`: the heading is the law's business).
    pub reference: PathSpec,
    pub law: LawSpec,
    /// Static obstacles, each with its own regions.
    #[serde(default)]
    pub obstacles: Vec<StaticObstacleSpec>,
    /// The region around each neighbour; absent: neighbours are ignored.
    #[serde(default)]
    pub neighbours: Option<AvoidanceSpec>,
}

/// The tracking law on a path known in advance.
#[derive(Debug, Clone)]
pub struct TrackingController {
    path: PointPath,
    law: TrackingLaw,
}

impl TrackingController {
    pub fn new(config: &TrackingConfig) -> Result<Self, ParamError> {
        let path = config.reference.point("reference")?;
        let law = TrackingLaw::from_specs(&config.law, &config.obstacles, config.neighbours.as_ref())?;
        Ok(TrackingController { path, law })
    }

    /// From parts already built (tests, programmatic scenarios).
    pub fn from_parts(path: PointPath, law: TrackingLaw) -> Result<Self, ParamError> {
        path.validate("reference")?;
        Ok(TrackingController { path, law })
    }

    /// One tick: own pose `(x, y, θ)` at `t`, the neighbours' published positions (fixed order).
    pub fn step(&mut self, t: f64, pose: Vector3<f64>, neighbours: &[Vector2<f64>]) -> UnicycleCommand {
        let s = self.path.at(t);
        self.law.command(t, pose, s.position, s.velocity, neighbours)
    }

    pub fn path(&self) -> &PointPath {
        &self.path
    }

    pub fn law(&self) -> &TrackingLaw {
        &self.law
    }

    pub fn trace(&self) -> &LawTrace {
        self.law.trace()
    }

    pub fn reset(&mut self) {
        self.law.reset();
    }
}
