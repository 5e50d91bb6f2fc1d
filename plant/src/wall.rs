//! The wall of the force-control case (docs/model.md, The fixed-base 2R arm and the wall; thesis
//! §7.5): the half-plane `x ≥ x_w`, a unilateral spring–damper along its normal.
//!
//! The force is clamped at zero so a fast retreat never makes the wall pull the end effector back.

use crate::params::{check_finite, check_non_negative, ParamError};
use nalgebra::Vector2;
use serde::Deserialize;

/// A validated wall; fields are private so an unchecked stiffness never reaches the physics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    x_w: f64,
    k_e: f64,
    b_e: f64,
}

impl Wall {
    /// Default stiffness, N/m (docs/model.md, The fixed-base 2R arm and the wall).
    pub const DEFAULT_K_E: f64 = 5000.0;
    /// Default damping, N·s/m (docs/model.md, The fixed-base 2R arm and the wall).
    pub const DEFAULT_B_E: f64 = 50.0;

    pub fn new(x_w: f64, k_e: f64, b_e: f64) -> Result<Self, ParamError> {
        check_finite("x_w", x_w)?;
        check_non_negative("k_e", k_e)?;
        check_non_negative("b_e", b_e)?;
        Ok(Wall { x_w, k_e, b_e })
    }

    /// A wall at `x_w` with the default stiffness and damping.
    pub fn at(x_w: f64) -> Result<Self, ParamError> {
        Wall::new(x_w, Wall::DEFAULT_K_E, Wall::DEFAULT_B_E)
    }

    pub fn x_w(&self) -> f64 {
        self.x_w
    }

    pub fn k_e(&self) -> f64 {
        self.k_e
    }

    pub fn b_e(&self) -> f64 {
        self.b_e
    }

    /// How far a point at `x` is inside the wall, `max(0, x − x_w)`.
    #[inline]
    pub fn penetration(&self, x: f64) -> f64 {
        (x - self.x_w).max(0.0)
    }

    /// The normal force `F_x` on a point at `x` moving at `ẋ`: `−max(0, k_e δ + b_e δ̇)` while
    /// `δ = x − x_w > 0`, else zero. Never positive.
    #[inline]
    pub fn normal_force(&self, x: f64, x_dot: f64) -> f64 {
        let delta = x - self.x_w;
        if delta > 0.0 {
            -(self.k_e * delta + self.b_e * x_dot).max(0.0)
        } else {
            0.0
        }
    }

    /// The world-frame force on a contact point; the wall is frictionless, so only `F_x`.
    #[inline]
    pub fn force(&self, point: Vector2<f64>, velocity: Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.normal_force(point.x, velocity.x), 0.0)
    }
}

/// The configuration form of [`Wall`]: `x_w` required, the rest default to docs/model.md, The
/// fixed-base 2R arm and the wall.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    pub x_w: f64,
    pub k_e: Option<f64>,
    pub b_e: Option<f64>,
}

impl WallSpec {
    pub fn resolve(&self) -> Result<Wall, ParamError> {
        Wall::new(self.x_w, self.k_e.unwrap_or(Wall::DEFAULT_K_E), self.b_e.unwrap_or(Wall::DEFAULT_B_E))
    }
}
