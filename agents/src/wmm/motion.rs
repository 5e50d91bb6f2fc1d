//! WMM motion control (thesis §6.2; docs/control.md, WMM motion control): the base follows
//! the tracking law, the arm tracks its EE reference, and a dynamic inner loop turns the desired `ż` into
//! torques via `H z̈ + h = τ`.
//!
//! One tick, all on the agent's own model:
//! 1. base: the tracking law on the axle centre `P0 = C − d·u(φ)` with heading `φ` (the point that moves
//!    as a unicycle: docs/model.md, Rolling without slipping) toward the base reference,
//!    avoiding obstacles and neighbours' axle points → `(v, ω)`, saturated → wheel-rate
//!    references `r θ̇_R = v + bω`, `r θ̇_L = v − bω` (slew-limited);
//! 2. arm: EE velocity `u = ṗ_d + K_ee (p_d − p_EE)` (`p_d` kept within the arm's reach), minus
//!    what the wheel references contribute, solved for `θ̇_1, θ̇_2` through the arm's 2×2
//!    Jacobian columns (damped least squares near the stretched or folded singularity);
//! 3. inner loop: `z̈_d = Δż_ref/Δt + K_z (ż_ref − ż)`, bounded, `τ = H z̈_d + h + D ż`.
//!
//! Deterministic and allocation-free per tick; non-finite inputs give `None`, never NaN.

use super::cooperative::PointReference;
use crate::unicycle::{TrackingLaw, UnicycleCommand};
use cohort_plant::params::{check_non_negative, check_positive, ParamError};
use cohort_plant::wmm::{dynamics, friction_torque, idx, Coords, WmmDynamics};
use cohort_plant::WmmParams;
use nalgebra::{Matrix2, Matrix2x4, Vector2, Vector3, Vector4};
use serde::Deserialize;

fn unbounded() -> f64 {
    f64::INFINITY
}
fn default_singular_band() -> f64 {
    0.05
}
fn default_damping() -> f64 {
    0.05
}
fn default_elbow_margin() -> f64 {
    0.5
}
fn unbounded4() -> [f64; 4] {
    [f64::INFINITY; 4]
}

/// Gains and bounds of the arm resolution and the inner loop (`[agents.controller.gains]`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionGains {
    /// `K_ee`, 1/s: EE position feedback in `ṗ_d + K_ee (p_d − p_EE)`; the EE error decays like
    /// `e^{−K_ee t}` while the arm is not saturated.
    pub ee: f64,
    /// `K_z`, 1/s: inner velocity loop `z̈_d = ff + K_z (ż_ref − ż)`; keep it well above the tracking law's
    /// `K`, `K_θ` so the base behaves as the kinematic unicycle the law assumes.
    pub velocity: f64,
    /// Saturation of the tracking law's `v`, m/s (the thesis's law is kinematic and has none); `v` and `ω`
    /// are scaled together (see [`saturate`]), so the robot only goes slower, on the same curve.
    #[serde(default = "unbounded")]
    pub v_max: f64,
    /// Saturation of the tracking law's `ω`, rad/s, jointly with `v`.
    #[serde(default = "unbounded")]
    pub omega_max: f64,
    /// Bound on each arm joint-rate reference, rad/s; the pair is scaled down together, so the
    /// commanded EE direction is kept.
    #[serde(default = "unbounded")]
    pub arm_rate_max: f64,
    /// The EE target is kept where the arm reaches it with `|θ_2| ∈ [margin, π − margin]`, rad:
    /// a reference beyond (the base held back by an obstacle) is projected onto that annulus
    /// about the shoulder, so the arm never stretches nor folds; tracking resumes once in reach.
    #[serde(default = "default_elbow_margin")]
    pub elbow_margin: f64,
    /// Damped least squares starts when the arm Jacobian's smallest singular value falls below
    /// this, m/rad; above it the solve is exact.
    #[serde(default = "default_singular_band")]
    pub singular_band: f64,
    /// The damping `λ` reached at `σ_min = 0`, m/rad: `λ² = λ_max² (1 − (σ_min/band)²)`.
    #[serde(default = "default_damping")]
    pub damping: f64,
    /// Bound on each component of `z̈_d`, rad/s² (`[θ̈_R, θ̈_L, θ̈_1, θ̈_2]`): the torque budget.
    /// The wheel-rate references are slew-limited to the same bound. The tracking law's `ω` swings fast
    /// and has corners (Assumption 1, the tie-break) that would otherwise spike `τ`.
    #[serde(default = "unbounded4")]
    pub accel_max: [f64; 4],
}

impl MotionGains {
    /// Errors name the key, e.g. `gains.ee`.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_positive("gains.ee", self.ee)?;
        check_positive("gains.velocity", self.velocity)?;
        check_limit("gains.v_max", self.v_max)?;
        check_limit("gains.omega_max", self.omega_max)?;
        check_limit("gains.arm_rate_max", self.arm_rate_max)?;
        check_non_negative("gains.elbow_margin", self.elbow_margin)?;
        if self.elbow_margin >= std::f64::consts::FRAC_PI_2 {
            return Err(ParamError {
                field: "gains.elbow_margin".into(),
                message: format!("must be below π/2, got {}", self.elbow_margin),
            });
        }
        check_positive("gains.singular_band", self.singular_band)?;
        check_non_negative("gains.damping", self.damping)?;
        for (k, &a) in self.accel_max.iter().enumerate() {
            check_limit(&format!("gains.accel_max[{k}]"), a)?;
        }
        Ok(())
    }
}

/// A bound: `> 0`, `inf` allowed (none), NaN not.
fn check_limit(field: &str, value: f64) -> Result<(), ParamError> {
    if value > 0.0 {
        Ok(())
    } else {
        Err(ParamError { field: field.into(), message: format!("must be > 0 (inf for none), got {value}") })
    }
}

/// Everything one tick needs: own state, the two references, neighbours' axle points (same
/// order every tick; NaN for those not heard, which the tracking law skips).
#[derive(Debug, Clone, Copy)]
pub struct MotionInputs<'a> {
    pub t: f64,
    pub q: &'a Coords,
    pub zd: &'a Vector4<f64>,
    /// Axle-centre reference (position and velocity; acceleration unused by the tracking law).
    pub base_reference: &'a PointReference,
    pub ee_reference: &'a PointReference,
    pub neighbours: &'a [Vector2<f64>],
}

/// What the law decided this tick, for records, diagnostics and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionOutput {
    /// `τ = [τ_R, τ_L, τ_1, τ_2]`, N·m.
    pub torque: Vector4<f64>,
    /// `ż_ref = [θ̇_R, θ̇_L, θ̇_1, θ̇_2]` references, rad/s.
    pub zd_ref: Vector4<f64>,
    /// `z̈_d`, rad/s², the acceleration `τ` realises on the model.
    pub zdd_d: Vector4<f64>,
    /// The `(v, ω)` the wheel references realise: the tracking law's, saturated, slew-limited.
    pub base: UnicycleCommand,
    /// The commanded EE velocity `u`, m/s.
    pub ee_command: Vector2<f64>,
    /// Axle point and EE, and their errors from the references (`actual − reference`), m.
    pub axle: Vector2<f64>,
    pub ee: Vector2<f64>,
    pub base_error: Vector2<f64>,
    pub ee_error: Vector2<f64>,
    /// Smallest singular value of the arm Jacobian, m/rad (0: stretched or folded).
    pub sigma_min: f64,
    /// The EE reference was out of reach and its projection was tracked instead.
    pub out_of_reach: bool,
}

/// `(v, ω)` scaled by one factor so both are within bounds: the law's curvature `ω/v` is kept,
/// so saturation slows the robot down instead of widening its turns into loops.
pub fn saturate(c: UnicycleCommand, v_max: f64, omega_max: f64) -> UnicycleCommand {
    let scale = 1.0_f64.min(v_max / c.v.abs()).min(omega_max / c.omega.abs());
    UnicycleCommand { v: c.v * scale, omega: c.omega * scale }
}

/// Wheel-rate references `(θ̇_R, θ̇_L)` of a unicycle command (docs/model.md, Rolling without
/// slipping).
pub fn wheel_rates(model: &WmmParams, v: f64, omega: f64) -> Vector2<f64> {
    Vector2::new((v + model.b * omega) / model.r, (v - model.b * omega) / model.r)
}

/// Distance shoulder–EE of a 2R arm with elbow angle `θ_2` (law of cosines).
pub fn reach(l_1: f64, l_2: f64, theta_2: f64) -> f64 {
    (l_1 * l_1 + l_2 * l_2 + 2.0 * l_1 * l_2 * theta_2.cos()).max(0.0).sqrt()
}

/// The EE target kept in the annulus `ρ_min ≤ |p − p_s| ≤ ρ_max` about the shoulder `p_s`:
/// `p_d` radially projected, with the exact rate of the projection (`ṗ_s` as measured)
/// `ṗ = ṗ_s + ρ (I − r̂ r̂ᵀ)(ṗ_d − ṗ_s)/|p_d − p_s|`. Returns `(p, ṗ, projected)`.
pub fn reachable_target(
    shoulder: Vector2<f64>,
    shoulder_velocity: Vector2<f64>,
    p_d: Vector2<f64>,
    v_d: Vector2<f64>,
    rho_min: f64,
    rho_max: f64,
) -> (Vector2<f64>, Vector2<f64>, bool) {
    let rel = p_d - shoulder;
    let dist = rel.norm();
    let rho = dist.clamp(rho_min, rho_max);
    if rho == dist || dist == 0.0 {
        return (p_d, v_d, false);
    }
    let u = rel / dist;
    let rel_v = v_d - shoulder_velocity;
    let tangential = rel_v - u * u.dot(&rel_v);
    (shoulder + u * rho, shoulder_velocity + tangential * (rho / dist), true)
}

/// Smallest singular value of a 2×2 matrix, from the eigenvalues of `A Aᵀ`.
pub fn smallest_singular_value(a: &Matrix2<f64>) -> f64 {
    let m = a * a.transpose();
    let half_trace = 0.5 * m.trace();
    let disc = (half_trace * half_trace - m.determinant()).max(0.0).sqrt();
    (half_trace - disc).max(0.0).sqrt()
}

/// Arm rates `θ̇_a` with `J_a θ̇_a = u − J_w ż_w` (`J_w`, `J_a`: the EE Jacobian's wheel and arm
/// columns): `θ̇_a = J_aᵀ (J_a J_aᵀ + λ² I)⁻¹ (…)`, `λ = 0` (exact) while `σ_min ≥ band`.
/// Returns the rates and `σ_min`; `None` only for a non-invertible damped system.
pub fn resolve_arm(
    j: &Matrix2x4<f64>,
    wheels: Vector2<f64>,
    ee_velocity: Vector2<f64>,
    band: f64,
    damping: f64,
) -> Option<(Vector2<f64>, f64)> {
    let jw: Matrix2<f64> = j.fixed_view::<2, 2>(0, 0).into();
    let ja: Matrix2<f64> = j.fixed_view::<2, 2>(0, 2).into();
    let rhs = ee_velocity - jw * wheels;
    let sigma = smallest_singular_value(&ja);
    let lambda2 = if sigma < band { damping * damping * (1.0 - (sigma / band).powi(2)) } else { 0.0 };
    let m = ja * ja.transpose() + Matrix2::identity() * lambda2;
    let rates = if lambda2 == 0.0 { ja.try_inverse()? * rhs } else { ja.transpose() * m.try_inverse()? * rhs };
    Some((rates, sigma))
}

/// `τ = H z̈_d + h + D ż`: on the plant `H z̈ + h = τ − D ż` (free robot) this gives `z̈ = z̈_d`
/// exactly when the model is the plant; `D` is the model's own friction estimate.
pub fn computed_torque(model: &WmmParams, d: &WmmDynamics, zd: &Vector4<f64>, zdd_d: &Vector4<f64>) -> Vector4<f64> {
    d.mass * zdd_d + d.bias + friction_torque(model, zd)
}

/// The law with its state: the tracking law's history and the previous `ż_ref` for the feed-forward.
#[derive(Debug, Clone)]
pub struct MotionLaw {
    model: WmmParams,
    base: TrackingLaw,
    gains: MotionGains,
    previous: Option<(f64, Vector4<f64>)>,
}

impl MotionLaw {
    pub fn new(model: WmmParams, base: TrackingLaw, gains: MotionGains) -> Result<Self, ParamError> {
        model.validate().map_err(|e| e.under("model"))?;
        gains.validate()?;
        Ok(MotionLaw { model, base, gains, previous: None })
    }

    pub fn model(&self) -> &WmmParams {
        &self.model
    }

    pub fn gains(&self) -> &MotionGains {
        &self.gains
    }

    /// The tracking law on the axle point, with its trace (θ_d, e_θ, detecting …).
    pub fn base_law(&self) -> &TrackingLaw {
        &self.base
    }

    /// Forgets every history (a scenario reset).
    pub fn reset(&mut self) {
        self.base.reset();
        self.previous = None;
    }

    /// One tick; `None` on any non-finite input or result (the guard then reports a refusal).
    pub fn step(&mut self, x: &MotionInputs<'_>) -> Option<MotionOutput> {
        let refs = [x.base_reference.position, x.base_reference.velocity, x.ee_reference.position, x.ee_reference.velocity];
        if !(x.t.is_finite()
            && x.q.iter().chain(x.zd.iter()).all(|v| v.is_finite())
            && refs.iter().all(|r| r.iter().all(|v| v.is_finite())))
        {
            return None;
        }
        let g = &self.gains;
        let d = dynamics(&self.model, x.q, x.zd);
        let axle = d.motion.axle.position;
        let pose = Vector3::new(axle.x, axle.y, x.q[idx::PHI]);
        let c = self.base.command(x.t, pose, x.base_reference.position, x.base_reference.velocity, x.neighbours);
        let saturated = saturate(c, g.v_max, g.omega_max);
        let mut wheels = wheel_rates(&self.model, saturated.v, saturated.omega);
        // Wheel references slew-limited to accel_max: what the arm subtracts is then base motion
        // the wheels can follow, not a jump they would lag.
        let dt = self.previous.map_or(0.0, |(t0, _)| x.t - t0);
        if let Some((_, z0)) = self.previous.filter(|_| dt > 0.0) {
            for k in 0..2 {
                let step = g.accel_max[k] * dt;
                wheels[k] = z0[k] + (wheels[k] - z0[k]).clamp(-step, step);
            }
        }
        let (r, b) = (self.model.r, self.model.b);
        let base = UnicycleCommand { v: r * (wheels.x + wheels.y) / 2.0, omega: r * (wheels.x - wheels.y) / (2.0 * b) };

        let l = &self.model.links;
        let (rho_min, rho_max) = (reach(l.l_1, l.l_2, std::f64::consts::PI - g.elbow_margin), reach(l.l_1, l.l_2, g.elbow_margin));
        let sh = &d.motion.shoulder;
        let (p_t, v_t, out_of_reach) =
            reachable_target(sh.position, sh.velocity(x.zd), x.ee_reference.position, x.ee_reference.velocity, rho_min, rho_max);
        let ee_command = v_t + (p_t - d.ee) * g.ee;
        let (mut arm, sigma_min) = resolve_arm(&d.jacobian, wheels, ee_command, g.singular_band, g.damping)?;
        let peak = arm.amax();
        if peak > g.arm_rate_max {
            arm *= g.arm_rate_max / peak;
        }
        let zd_ref = Vector4::new(wheels.x, wheels.y, arm.x, arm.y);

        // Feed-forward: ż_ref differenced over the last tick (zero on the first); then the bound.
        let ff = match self.previous {
            Some((_, z0)) if dt > 0.0 => (zd_ref - z0) / dt,
            _ => Vector4::zeros(),
        };
        let mut zdd_d = ff + (zd_ref - x.zd) * g.velocity;
        for (a, &max) in zdd_d.iter_mut().zip(&g.accel_max) {
            *a = a.clamp(-max, max);
        }
        let torque = computed_torque(&self.model, &d, x.zd, &zdd_d);
        if !(torque.iter().chain(zd_ref.iter()).all(|v| v.is_finite())) {
            return None;
        }
        self.previous = Some((x.t, zd_ref));
        Some(MotionOutput {
            torque,
            zd_ref,
            zdd_d,
            base,
            ee_command,
            axle,
            ee: d.ee,
            base_error: axle - x.base_reference.position,
            ee_error: d.ee - x.ee_reference.position,
            sigma_min,
            out_of_reach,
        })
    }
}
