//! Kinematic unicycle, thesis (5.1) and docs/model.md, The kinematic unicycle: `ẋ = v cos φ`,
//! `ẏ = v sin φ`, `φ̇ = ω`.
//!
//! With the inputs held over a step the motion is a circular arc (or a segment), so the step is
//! integrated exactly: the chapter 5 cases then measure the controller, not integration error.

use crate::geometry::rotation;
use crate::params::ParamError;
use nalgebra::Vector2;
use serde::Deserialize;

/// Below this turn per step `ω·dt` the arc factors come from their series, which never divide.
const SERIES_BELOW: f64 = 1e-2;

/// Position of the axle centre and heading; the heading is kept continuous (not wrapped) so that
/// logs and differences of it have no jumps. Wrap it with `geometry::wrap_angle` when comparing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UnicyclePose {
    pub x: f64,
    pub y: f64,
    pub phi: f64,
}

impl UnicyclePose {
    pub fn new(x: f64, y: f64, phi: f64) -> Self {
        UnicyclePose { x, y, phi }
    }

    pub fn position(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }

    /// Rejects a pose a configuration could not mean, naming the coordinate.
    pub fn validate(&self) -> Result<(), ParamError> {
        crate::params::check_finite("x", self.x)?;
        crate::params::check_finite("y", self.y)?;
        crate::params::check_finite("phi", self.phi)
    }
}

/// Actuator limits `|v| ≤ v_max`, `|ω| ≤ ω_max`; `f64::INFINITY` means unlimited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnicycleLimits {
    v_max: f64,
    omega_max: f64,
}

impl Default for UnicycleLimits {
    fn default() -> Self {
        UnicycleLimits::NONE
    }
}

impl UnicycleLimits {
    /// No saturation at all.
    pub const NONE: UnicycleLimits = UnicycleLimits { v_max: f64::INFINITY, omega_max: f64::INFINITY };

    /// `None` or `+∞` leaves an input unlimited; anything else must be a positive number, since a
    /// zero or negative limit would silently freeze the robot.
    pub fn new(v_max: Option<f64>, omega_max: Option<f64>) -> Result<Self, ParamError> {
        Ok(UnicycleLimits { v_max: limit("v_max", v_max)?, omega_max: limit("omega_max", omega_max)? })
    }

    pub fn v_max(&self) -> f64 {
        self.v_max
    }

    pub fn omega_max(&self) -> f64 {
        self.omega_max
    }
}

fn limit(field: &str, value: Option<f64>) -> Result<f64, ParamError> {
    match value {
        None => Ok(f64::INFINITY),
        Some(v) if v == f64::INFINITY => Ok(v),
        Some(v) => crate::params::check_positive(field, v).map(|()| v),
    }
}

/// The configuration form of [`UnicycleLimits`]: both keys optional, unknown keys rejected.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnicycleLimitsSpec {
    pub v_max: Option<f64>,
    pub omega_max: Option<f64>,
}

impl UnicycleLimitsSpec {
    pub fn resolve(&self) -> Result<UnicycleLimits, ParamError> {
        UnicycleLimits::new(self.v_max, self.omega_max)
    }
}

/// What one step actually applied, so the runtime can log saturation and rejected commands.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UnicycleStep {
    /// The inputs integrated, after rejection and saturation.
    pub v: f64,
    pub omega: f64,
    /// The input exceeded its limit and was clipped to it.
    pub v_clipped: bool,
    pub omega_clipped: bool,
    /// A non-finite `v` or `ω` was commanded; `(0, 0)` was applied instead.
    pub rejected: bool,
}

/// One unicycle: its pose and its limits.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Unicycle {
    pose: UnicyclePose,
    limits: UnicycleLimits,
}

impl Unicycle {
    pub fn new(pose: UnicyclePose, limits: UnicycleLimits) -> Result<Self, ParamError> {
        pose.validate()?;
        Ok(Unicycle { pose, limits })
    }

    pub fn pose(&self) -> UnicyclePose {
        self.pose
    }

    pub fn limits(&self) -> UnicycleLimits {
        self.limits
    }

    /// Places the robot (a scenario reset); a non-finite pose is refused and the old one kept.
    pub fn set_pose(&mut self, pose: UnicyclePose) -> Result<(), ParamError> {
        pose.validate()?;
        self.pose = pose;
        Ok(())
    }

    /// The inputs the plant would apply for a command, without moving.
    pub fn saturate(&self, v: f64, omega: f64) -> UnicycleStep {
        if !v.is_finite() || !omega.is_finite() {
            return UnicycleStep { rejected: true, ..UnicycleStep::default() };
        }
        let (v_c, v_clipped) = clip(v, self.limits.v_max);
        let (omega_c, omega_clipped) = clip(omega, self.limits.omega_max);
        UnicycleStep { v: v_c, omega: omega_c, v_clipped, omega_clipped, rejected: false }
    }

    /// Holds `(v, ω)` for `dt` seconds. A non-finite or negative `dt` moves nothing, so a bad
    /// clock can never put NaN into the state.
    pub fn step(&mut self, v: f64, omega: f64, dt: f64) -> UnicycleStep {
        let applied = self.saturate(v, omega);
        if dt.is_finite() && dt > 0.0 {
            self.pose = arc(self.pose, applied.v, applied.omega, dt);
        }
        applied
    }
}

fn clip(value: f64, max: f64) -> (f64, bool) {
    if value > max {
        (max, true)
    } else if value < -max {
        (-max, true)
    } else {
        (value, false)
    }
}

/// The exact solution for inputs held over `dt`: the chord of the arc in the start frame is
/// `v·dt·(sin θ/θ, (1 − cos θ)/θ)` with `θ = ω·dt`, and both factors stay finite as `θ → 0`.
pub fn arc(pose: UnicyclePose, v: f64, omega: f64, dt: f64) -> UnicyclePose {
    let theta = omega * dt;
    let (along, across) = if theta.abs() < SERIES_BELOW {
        let t2 = theta * theta;
        // sin θ/θ and (1 − cos θ)/θ to θ⁷; the first omitted terms are below 1e-21.
        let along = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0));
        let across = theta / 2.0 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0)));
        (along, across)
    } else {
        let half = 0.5 * theta;
        let s = half.sin();
        (theta.sin() / theta, 2.0 * s * s / theta)
    };
    let chord = rotation(pose.phi) * Vector2::new(along, across) * (v * dt);
    UnicyclePose { x: pose.x + chord.x, y: pose.y + chord.y, phi: pose.phi + theta }
}
