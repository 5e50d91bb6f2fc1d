//! Static disc obstacles (docs/model.md, Obstacles). The plant only measures them: the chapter 5
//! and 6 cases are judged on distances, and nothing in them may actually hit an obstacle.

use crate::params::{check_finite, check_non_negative, ParamError};
use nalgebra::Vector2;
use serde::Deserialize;

/// A disc; validated on construction so clearances are never NaN.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    centre: Vector2<f64>,
    radius: f64,
}

impl Obstacle {
    /// A zero radius is allowed: the scenarios give obstacles as points with avoidance radii.
    pub fn new(centre: Vector2<f64>, radius: f64) -> Result<Self, ParamError> {
        check_finite("centre[0]", centre.x)?;
        check_finite("centre[1]", centre.y)?;
        check_non_negative("radius", radius)?;
        Ok(Obstacle { centre, radius })
    }

    pub fn centre(&self) -> Vector2<f64> {
        self.centre
    }

    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Distance from `point` to the centre: what the avoidance criteria compare with their radii.
    #[inline]
    pub fn centre_distance(&self, point: Vector2<f64>) -> f64 {
        (point - self.centre).norm()
    }

    /// Gap between a round body of `body_radius` at `point` and the disc; negative when they overlap.
    #[inline]
    pub fn clearance(&self, point: Vector2<f64>, body_radius: f64) -> f64 {
        self.centre_distance(point) - self.radius - body_radius
    }
}

/// The obstacle closest to a body and how close it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// Index into the slice given.
    pub index: usize,
    /// The smallest clearance (or centre distance, for [`nearest_centre`]).
    pub distance: f64,
}

/// The smallest clearance over `obstacles`; `None` for an empty slice. Ties go to the lower index.
pub fn nearest(obstacles: &[Obstacle], point: Vector2<f64>, body_radius: f64) -> Option<Nearest> {
    min_by(obstacles, |o| o.clearance(point, body_radius))
}

/// The smallest centre distance over `obstacles`; `None` for an empty slice.
pub fn nearest_centre(obstacles: &[Obstacle], point: Vector2<f64>) -> Option<Nearest> {
    min_by(obstacles, |o| o.centre_distance(point))
}

fn min_by(obstacles: &[Obstacle], f: impl Fn(&Obstacle) -> f64) -> Option<Nearest> {
    let mut best: Option<Nearest> = None;
    for (index, o) in obstacles.iter().enumerate() {
        let distance = f(o);
        if best.is_none_or(|b| distance < b.distance) {
            best = Some(Nearest { index, distance });
        }
    }
    best
}

/// The configuration form of [`Obstacle`]; unknown keys rejected.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    pub centre: [f64; 2],
    #[serde(default)]
    pub radius: f64,
}

impl ObstacleSpec {
    pub fn resolve(&self) -> Result<Obstacle, ParamError> {
        Obstacle::new(Vector2::new(self.centre[0], self.centre[1]), self.radius)
    }
}

/// Resolves a list, naming a bad field with its position, e.g. `obstacles[2].radius`.
pub fn resolve_all(specs: &[ObstacleSpec]) -> Result<Vec<Obstacle>, ParamError> {
    specs.iter().enumerate().map(|(k, s)| s.resolve().map_err(|e| e.under(&format!("obstacles[{k}]")))).collect()
}

/// `[[obstacles]]`: a static obstacle and the two radii of the avoidance law about it.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleZone {
    pub centre: [f64; 2],
    /// Detection radius `R`: avoidance acts inside it, m.
    pub detection: f64,
    /// Avoidance radius `r < R`: never to be entered, m.
    pub avoidance: f64,
}
