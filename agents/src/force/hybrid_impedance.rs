//! Hybrid impedance force control of the fixed-base 2R arm against a wall (thesis §7.5;
//! docs/control.md, Hybrid impedance force control): force regulated along the wall normal,
//! motion tracked along the wall.
//!
//! Sign conventions (world frame):
//! - `n` is the wall normal pointing into the wall, `t = n⊥` the tangent (for docs/model.md's
//!   wall `x ≥ x_w`, `n = +x`, `t = +y`).
//! - The force input `F_E` is the force the **wall applies to the EE** (what the plant publishes:
//!   `F_x ≤ 0`). The arm's push is `f = −n · F_E ≥ 0` and `F_d` is the push wanted (> 0), so
//!   `F_d − f > 0` means "push harder", i.e. accelerate along `+n`.
//! - Thesis (3.8) writes `M q̈ + C + Jᵀ F_c = τ` with `F_c` the force the EE applies to the
//!   environment, whence its `+Jᵀ F_E` term; in the plant's convention (`M q̈ + C = τ + Jᵀ F_E`)
//!   the same cancellation is `−Jᵀ F_E`.
//!
//! The law, with `e = s_d − s` along the tangent and the measured force filtered (`F̂_E`):
//!
//! ```text
//! u   = t (s̈_d + k_v ė + k_p e) + n u_n
//! u_n = k_f (F_d − f̂) − k_d ẋ_n             (in contact: the force and extra damping terms of (7.5))
//! u_n = k_d (v_approach − ẋ_n)               (approach, until f̂ ≥ threshold; then latched)
//! τ   = M(q) J⁻¹ (u − J̇ q̇) + C(q, q̇) − Jᵀ F̂_E + D q̇
//! ```
//!
//! With the model exact this makes `ẍ_EE = u`: the two directions decouple, the tangential one a
//! critically damped tracker, the normal one a force regulator whose only equilibrium is `f = F_d`.

use super::config::{HybridImpedanceConfig, Resolved};
use super::filter::LowPass;
use cohort_plant::arm2r::{coriolis, ee_jacobian, forward_kinematics, jdot_qdot, mass_matrix};
use cohort_plant::params::ParamError;
use nalgebra::{Matrix2, Vector2};
use std::fmt;

/// Below this `|sin θ_2|` the Jacobian is treated as singular (arm stretched or folded):
/// `J⁻¹` would turn a small `u` into huge torques, so the tick is refused instead.
pub const SINGULAR_SIN_Q2: f64 = 1e-3;

/// Which law runs along the normal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Before the first contact: regulate the normal speed to `approach_speed`.
    Approach,
    /// From the first tick whose filtered push reached `contact_threshold` on: force control.
    Contact,
}

/// Why a tick produced no torque. The state of the controller is left untouched.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepError {
    /// An input was NaN or infinite; `input` names it (`t`, `q[1]`, `qd[0]`, `force[0]`, …).
    NonFinite { input: &'static str },
    /// The arm is at (or within [`SINGULAR_SIN_Q2`] of) a singular configuration.
    Singular { sin_q2: f64 },
    /// Finite inputs still gave a non-finite torque (an overflow).
    NonFiniteTorque,
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::NonFinite { input } => write!(f, "input `{input}` is not a finite number"),
            StepError::Singular { sin_q2 } => write!(f, "singular arm configuration (sin q2 = {sin_q2})"),
            StepError::NonFiniteTorque => write!(f, "the computed torque is not finite"),
        }
    }
}

impl std::error::Error for StepError {}

/// The controller: validated configuration plus its state (force filters, phase).
#[derive(Debug, Clone)]
pub struct HybridImpedance {
    cfg: Resolved,
    filters: [LowPass; 2],
    phase: Phase,
    contact_time: Option<f64>,
    accel: Vector2<f64>,
}

#[inline]
fn finite(input: &'static str, v: f64) -> Result<(), StepError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(StepError::NonFinite { input })
    }
}

impl HybridImpedance {
    /// Validates the configuration (errors name the field) and starts in [`Phase::Approach`].
    pub fn new(config: &HybridImpedanceConfig) -> Result<Self, ParamError> {
        let cfg = config.resolve()?;
        Ok(HybridImpedance { filters: [cfg.filter; 2], cfg, phase: Phase::Approach, contact_time: None, accel: Vector2::zeros() })
    }

    /// Back to the state after [`new`](Self::new).
    pub fn reset(&mut self) {
        self.filters = [self.cfg.filter; 2];
        self.phase = Phase::Approach;
        self.contact_time = None;
        self.accel = Vector2::zeros();
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Time of the tick that switched to [`Phase::Contact`].
    pub fn contact_time(&self) -> Option<f64> {
        self.contact_time
    }

    /// The filtered wall force on the EE, world frame (zero before the first tick).
    pub fn filtered_force(&self) -> Vector2<f64> {
        Vector2::new(self.filters[0].output().unwrap_or(0.0), self.filters[1].output().unwrap_or(0.0))
    }

    /// The filtered push `f̂ = −n · F̂_E`, N.
    pub fn push_force(&self) -> f64 {
        -self.cfg.normal.dot(&self.filtered_force())
    }

    /// The task-space acceleration `u` commanded by the last successful tick, world frame.
    pub fn commanded_accel(&self) -> Vector2<f64> {
        self.accel
    }

    /// Unit normal (into the wall) and tangent the law uses.
    pub fn frame(&self) -> (Vector2<f64>, Vector2<f64>) {
        (self.cfg.normal, self.cfg.tangent)
    }

    /// One tick: time `t` (s), joint angles `q` and rates `qd`, and `force`, the measured force
    /// of the wall on the EE in the world frame (from the plant or any F/T sensor, already
    /// rotated into the world frame). Returns the two joint torques, N·m.
    pub fn step(&mut self, t: f64, q: Vector2<f64>, qd: Vector2<f64>, force: Vector2<f64>) -> Result<Vector2<f64>, StepError> {
        finite("t", t)?;
        finite("q[0]", q[0])?;
        finite("q[1]", q[1])?;
        finite("qd[0]", qd[0])?;
        finite("qd[1]", qd[1])?;
        finite("force[0]", force[0])?;
        finite("force[1]", force[1])?;
        let c = &self.cfg;
        let links = &c.model.links;
        let sin_q2 = q[1].sin();
        if sin_q2.abs() < SINGULAR_SIN_Q2 {
            return Err(StepError::Singular { sin_q2 });
        }

        // Filter on copies so a failed tick leaves the state as it was.
        let mut filters = self.filters;
        let f_hat = Vector2::new(filters[0].update(force[0]), filters[1].update(force[1]));
        let push = -c.normal.dot(&f_hat);
        let mut phase = self.phase;
        if phase == Phase::Approach && push >= c.gains.contact_threshold {
            phase = Phase::Contact;
        }

        let jac = ee_jacobian(links, q);
        let p = forward_kinematics(links, c.base, q).ee;
        let v = jac * qd;
        let g = &c.gains;
        let (s_d, sd_d, sdd_d) = c.reference.at(t);
        let u_t = sdd_d + g.k_v * (sd_d - c.tangent.dot(&v)) + g.k_p * (s_d - c.tangent.dot(&p));
        let v_n = c.normal.dot(&v);
        let u_n = match phase {
            Phase::Approach => g.k_d * (g.approach_speed - v_n),
            Phase::Contact => g.k_f * (c.f_d - push) - g.k_d * v_n,
        };
        let u = c.tangent * u_t + c.normal * u_n;

        let qdd = solve2(&jac, u - jdot_qdot(links, q, qd));
        let friction = Vector2::new(c.model.friction[0] * qd[0], c.model.friction[1] * qd[1]);
        let tau = mass_matrix(links, q) * qdd + coriolis(links, q, qd) - jac.transpose() * f_hat + friction;
        if !(tau[0].is_finite() && tau[1].is_finite()) {
            return Err(StepError::NonFiniteTorque);
        }

        self.filters = filters;
        if phase != self.phase {
            self.contact_time = Some(t);
        }
        self.phase = phase;
        self.accel = u;
        Ok(tau)
    }
}

/// `A⁻¹ b` by Cramer's rule; the caller has excluded a singular `A`.
#[inline]
fn solve2(a: &Matrix2<f64>, b: Vector2<f64>) -> Vector2<f64> {
    let det = a[(0, 0)] * a[(1, 1)] - a[(0, 1)] * a[(1, 0)];
    Vector2::new(a[(1, 1)] * b[0] - a[(0, 1)] * b[1], a[(0, 0)] * b[1] - a[(1, 0)] * b[0]) / det
}
