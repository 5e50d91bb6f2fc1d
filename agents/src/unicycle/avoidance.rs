//! The avoidance function of Leitmann and Skowronski (thesis (5.5)–(5.7); docs/control.md,
//! Unicycle tracking with collision avoidance):
//! `V_a = (min{0, (d² − R²)/(d² − r²)})²` with the shaped distance
//! `d² = ((x − x_o)/α)² + ((y − y_o)/β)²`, its gradient and its Hessian (the Hessian feeds the
//! `θ̇_d` estimate of (5.15)). `R` is the detection radius, `r < R` the avoidance radius.

use cohort_plant::params::{check_finite, check_positive, ParamError};
use nalgebra::{Matrix2, Vector2};
use serde::Deserialize;

fn one() -> f64 {
    1.0
}

/// The configuration form of [`Avoidance`]; `alpha`, `beta` default to 1 (a round region).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AvoidanceSpec {
    /// `R`, m: beyond it the obstacle is not felt.
    pub detection_radius: f64,
    /// `r`, m: the barrier; `V_a` grows without bound as `d → r⁺`.
    pub avoidance_radius: f64,
    /// Shaping of the x axis of the distance (5.5): the region is `α` times longer along x.
    #[serde(default = "one")]
    pub alpha: f64,
    /// Shaping of the y axis.
    #[serde(default = "one")]
    pub beta: f64,
}

impl AvoidanceSpec {
    pub fn resolve(&self) -> Result<Avoidance, ParamError> {
        Avoidance::new(self.detection_radius, self.avoidance_radius, self.alpha, self.beta)
    }
}

/// A validated avoidance region shape (the same for every obstacle it is used with).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Avoidance {
    big_r2: f64,
    small_r2: f64,
    inv_alpha2: f64,
    inv_beta2: f64,
}

impl Avoidance {
    /// Needs `R > r > 0` and `α, β > 0`; errors name the configuration key.
    pub fn new(detection_radius: f64, avoidance_radius: f64, alpha: f64, beta: f64) -> Result<Self, ParamError> {
        check_positive("detection_radius", detection_radius)?;
        check_positive("avoidance_radius", avoidance_radius)?;
        check_positive("alpha", alpha)?;
        check_positive("beta", beta)?;
        if detection_radius <= avoidance_radius {
            return Err(ParamError {
                field: "detection_radius".into(),
                message: format!("must exceed avoidance_radius = {avoidance_radius}, got {detection_radius}"),
            });
        }
        Ok(Avoidance {
            big_r2: detection_radius * detection_radius,
            small_r2: avoidance_radius * avoidance_radius,
            inv_alpha2: 1.0 / (alpha * alpha),
            inv_beta2: 1.0 / (beta * beta),
        })
    }

    pub fn detection_radius(&self) -> f64 {
        self.big_r2.sqrt()
    }

    pub fn avoidance_radius(&self) -> f64 {
        self.small_r2.sqrt()
    }

    /// `Λ (p − p_o)` with `Λ = diag(1/α², 1/β²)`: half the gradient of `d²`.
    #[inline]
    fn scaled(&self, delta: Vector2<f64>) -> Vector2<f64> {
        Vector2::new(delta.x * self.inv_alpha2, delta.y * self.inv_beta2)
    }

    /// The shaped squared distance `d²` of (5.5).
    #[inline]
    pub fn distance_sq(&self, p: Vector2<f64>, obstacle: Vector2<f64>) -> f64 {
        let delta = p - obstacle;
        delta.dot(&self.scaled(delta))
    }

    /// `r < d < R`: the only band where `V_a` and its derivatives are non-zero.
    #[inline]
    pub fn detects(&self, p: Vector2<f64>, obstacle: Vector2<f64>) -> bool {
        let q = self.distance_sq(p, obstacle);
        q > self.small_r2 && q < self.big_r2
    }

    /// `V_a`; zero outside the band, including inside `r` ((5.6) as written: the barrier is only
    /// felt from outside, which is where the law keeps the robot).
    pub fn value(&self, p: Vector2<f64>, obstacle: Vector2<f64>) -> f64 {
        let q = self.distance_sq(p, obstacle);
        if q > self.small_r2 && q < self.big_r2 {
            let s = (q - self.big_r2) / (q - self.small_r2);
            s * s
        } else {
            0.0
        }
    }

    /// `∇V_a = 4 (R² − r²)(d² − R²) Λ (p − p_o) / (d² − r²)³` in the band, else zero. It points
    /// towards the obstacle, so the law's `−E` pushes away from it.
    pub fn gradient(&self, p: Vector2<f64>, obstacle: Vector2<f64>) -> Vector2<f64> {
        let delta = p - obstacle;
        let w = self.scaled(delta);
        let q = delta.dot(&w);
        if q > self.small_r2 && q < self.big_r2 {
            let g = q - self.small_r2;
            w * (4.0 * (self.big_r2 - self.small_r2) * (q - self.big_r2) / (g * g * g))
        } else {
            Vector2::zeros()
        }
    }

    /// `∇²V_a = f(d²) Λ + 2 f'(d²) (Λδ)(Λδ)ᵀ` with `f(q) = 4(R² − r²)(q − R²)/(q − r²)³` and
    /// `f'(q) = 4(R² − r²)(3R² − r² − 2q)/(q − r²)⁴`; zero outside the band.
    pub fn hessian(&self, p: Vector2<f64>, obstacle: Vector2<f64>) -> Matrix2<f64> {
        let delta = p - obstacle;
        let w = self.scaled(delta);
        let q = delta.dot(&w);
        if q > self.small_r2 && q < self.big_r2 {
            let c = 4.0 * (self.big_r2 - self.small_r2);
            let g = q - self.small_r2;
            let g3 = g * g * g;
            let f = c * (q - self.big_r2) / g3;
            let f_prime = c * (3.0 * self.big_r2 - self.small_r2 - 2.0 * q) / (g3 * g);
            Matrix2::from_diagonal(&Vector2::new(self.inv_alpha2, self.inv_beta2)) * f + (w * w.transpose()) * (2.0 * f_prime)
        } else {
            Matrix2::zeros()
        }
    }
}

/// A static obstacle as configured: a point with its own avoidance region.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StaticObstacleSpec {
    pub centre: [f64; 2],
    pub detection_radius: f64,
    pub avoidance_radius: f64,
    #[serde(default = "one")]
    pub alpha: f64,
    #[serde(default = "one")]
    pub beta: f64,
}

/// A validated static obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticObstacle {
    pub centre: Vector2<f64>,
    pub region: Avoidance,
}

impl StaticObstacleSpec {
    pub fn resolve(&self) -> Result<StaticObstacle, ParamError> {
        check_finite("centre[0]", self.centre[0])?;
        check_finite("centre[1]", self.centre[1])?;
        let region = Avoidance::new(self.detection_radius, self.avoidance_radius, self.alpha, self.beta)?;
        Ok(StaticObstacle { centre: Vector2::new(self.centre[0], self.centre[1]), region })
    }
}

/// Resolves a list, naming a bad key with its place, e.g. `obstacles[1].avoidance_radius`.
pub fn resolve_obstacles(specs: &[StaticObstacleSpec]) -> Result<Vec<StaticObstacle>, ParamError> {
    specs.iter().enumerate().map(|(k, s)| s.resolve().map_err(|e| e.under(&format!("obstacles[{k}]")))).collect()
}

/// `Σ V_a` over the static obstacles and the neighbours (with the neighbours' region shape).
pub fn total_value(
    p: Vector2<f64>,
    obstacles: &[StaticObstacle],
    neighbours: &[Vector2<f64>],
    neighbour_region: Option<&Avoidance>,
) -> f64 {
    let fixed: f64 = obstacles.iter().map(|o| o.region.value(p, o.centre)).sum();
    let moving: f64 = neighbour_region.map_or(0.0, |a| neighbours.iter().map(|n| a.value(p, *n)).sum());
    fixed + moving
}
