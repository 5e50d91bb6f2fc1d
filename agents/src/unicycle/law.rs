//! The tracking-with-avoidance law of docs/control.md, Unicycle tracking with collision avoidance
//! (thesis (5.9)–(5.16)) for one kinematic unicycle, given its reference point and that point's
//! velocity at this tick; the reference source (a path, a formation slot) lives in `tracking.rs`
//! and `formation.rs`.
//!
//! Terms, exactly those of (5.16) with docs/control.md's sign: `v = K D cos e_θ`,
//! `ω = −K_θ e_θ + θ̇_d`. The thesis law has no reference-velocity feed-forward (`ẋ_d` enters
//! only through `θ̇_d`), so none is added: a path at speed `s` is followed about `s/K` behind.
//! `θ̇_d` is the (5.15) formula `(E × Ė)/D²` with `Ė = ė + Σ ∇²V_a (ṗ − ṗ_o)`, `ẋ_d` exact, and
//! `ṗ`, `ṗ_o` differenced from the positions of the last two ticks: well-defined from the second
//! tick on (zero at the first), and it sees what the plant did, saturation and delay included,
//! which the commanded `v` would not. It is bounded, since `D²` vanishes at equilibria.

use super::avoidance::{resolve_obstacles, Avoidance, AvoidanceSpec, StaticObstacle, StaticObstacleSpec};
use super::UnicycleCommand;
use cohort_plant::geometry::{cross, rotation, wrap_angle};
use cohort_plant::params::{check_finite, check_non_negative, check_positive, ParamError};
use nalgebra::{Vector2, Vector3};
use serde::Deserialize;
use std::f64::consts::FRAC_PI_2;

/// Neighbours whose velocity is estimated; further ones still repel, as if standing still.
pub const MAX_NEIGHBOURS: usize = 16;

/// The most static obstacles one law avoids: each is checked every tick.
pub const MAX_OBSTACLES: usize = 256;

fn default_singular_band() -> f64 {
    0.05
}
fn default_singular_eps() -> f64 {
    0.1
}
fn default_deadlock_turn() -> f64 {
    0.3
}
fn default_deadlock_window() -> f64 {
    0.3
}
fn default_theta_d_dot_max() -> f64 {
    20.0
}

/// Gains and options of the law; the defaults are those of every case study.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LawSpec {
    /// `K`, 1/s, in `v = K D cos e_θ`. There is no reference feed-forward in (5.16), so a path at
    /// speed `s` is followed `≈ s/K` behind: size `K` from the error the case allows.
    pub k: f64,
    /// `K_θ`, 1/s, in `ω = −K_θ e_θ + θ̇_d`: the heading converges like `e^{−K_θ t}`.
    pub k_theta: f64,
    /// Assumption 1: `θ_d` is perturbed while `||e_θ| − π/2| <` this, rad.
    #[serde(default = "default_singular_band")]
    pub singular_band: f64,
    /// Assumption 1: the perturbation `ε`, rad; it moves `e_θ` away from `±π/2`, on its side.
    #[serde(default = "default_singular_eps")]
    pub singular_eps: f64,
    /// Head-on tie-break (thesis Fig 30c), rad: when the pull to the reference and the push of
    /// the obstacles are opposite, the push is turned by this angle so the robot swerves to its
    /// left (negative: right). 0 disables it.
    #[serde(default = "default_deadlock_turn")]
    pub deadlock_turn: f64,
    /// The tie-break fades out linearly as pull and push depart from opposite by this angle, rad.
    #[serde(default = "default_deadlock_window")]
    pub deadlock_window: f64,
    /// Bound on the `θ̇_d` estimate, rad/s: (5.15) divides by `D²`, which vanishes at equilibria.
    #[serde(default = "default_theta_d_dot_max")]
    pub theta_d_dot_max: f64,
    /// Assumption 2: hold the reference (velocity zero) while inside any detection region.
    /// Off by default: a reference passing inside an avoidance region (S2) then traps the robot.
    #[serde(default)]
    pub freeze_in_detection: bool,
}

impl LawSpec {
    /// Defaults for everything but the two gains.
    pub fn with_gains(k: f64, k_theta: f64) -> Self {
        LawSpec {
            k,
            k_theta,
            singular_band: default_singular_band(),
            singular_eps: default_singular_eps(),
            deadlock_turn: default_deadlock_turn(),
            deadlock_window: default_deadlock_window(),
            theta_d_dot_max: default_theta_d_dot_max(),
            freeze_in_detection: false,
        }
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        check_positive("k", self.k)?;
        check_positive("k_theta", self.k_theta)?;
        check_below("singular_band", self.singular_band, FRAC_PI_2 / 2.0)?;
        check_below("singular_eps", self.singular_eps, FRAC_PI_2 / 2.0)?;
        check_finite("deadlock_turn", self.deadlock_turn)?;
        check_below("deadlock_turn", self.deadlock_turn.abs(), FRAC_PI_2)?;
        check_below("deadlock_window", self.deadlock_window, std::f64::consts::PI)?;
        check_positive("theta_d_dot_max", self.theta_d_dot_max)
    }
}

fn check_below(field: &str, value: f64, max: f64) -> Result<(), ParamError> {
    check_non_negative(field, value)?;
    if value < max {
        Ok(())
    } else {
        Err(ParamError { field: field.into(), message: format!("must be below {max}, got {value}") })
    }
}

/// What the law computed at the last tick, for the record and the tests.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LawTrace {
    /// The reference point used (the frozen one under Assumption 2).
    pub reference: Vector2<f64>,
    /// `e = p − p_d`.
    pub e: Vector2<f64>,
    /// `Σ ∇V_a`, after the head-on tie-break.
    pub gradient: Vector2<f64>,
    /// `E = e + Σ ∇V_a` and `D = |E|`.
    pub big_e: Vector2<f64>,
    pub d: f64,
    /// `θ_d` as used (after Assumption 1), and `e_θ = θ − θ_d` wrapped to `(−π, π]`.
    pub theta_d: f64,
    pub e_theta: f64,
    /// The (5.15) estimate of `θ̇_d`.
    pub theta_d_dot: f64,
    /// Assumption 1 perturbed `θ_d` this tick.
    pub perturbed: bool,
    /// Weight of the head-on tie-break, 0 (off) to 1 (pull and push exactly opposite).
    pub deadlock_weight: f64,
    /// Inside some detection region (`r < d < R`).
    pub detecting: bool,
    /// Assumption 2 held the reference this tick.
    pub frozen: bool,
}

/// The law with its obstacles and the little state it needs: the previous positions, from
/// which it estimates velocities (its own and the neighbours') for (5.15).
#[derive(Debug, Clone)]
pub struct TrackingLaw {
    spec: LawSpec,
    obstacles: Vec<StaticObstacle>,
    neighbour_region: Option<Avoidance>,
    previous: Option<(f64, Vector2<f64>)>,
    previous_neighbours: [Vector2<f64>; MAX_NEIGHBOURS],
    previous_count: usize,
    frozen: Option<Vector2<f64>>,
    trace: LawTrace,
}

impl TrackingLaw {
    /// `neighbours: None` ignores the neighbours (no cooperative avoidance).
    pub fn new(spec: LawSpec, obstacles: Vec<StaticObstacle>, neighbours: Option<Avoidance>) -> Result<Self, ParamError> {
        spec.validate()?;
        Ok(TrackingLaw {
            spec,
            obstacles,
            neighbour_region: neighbours,
            previous: None,
            previous_neighbours: [Vector2::zeros(); MAX_NEIGHBOURS],
            previous_count: 0,
            frozen: None,
            trace: LawTrace::default(),
        })
    }

    /// From configuration parts, naming bad keys as `law.k`, `obstacles[0].centre[1]`, `neighbours.alpha`.
    pub fn from_specs(spec: &LawSpec, obstacles: &[StaticObstacleSpec], neighbours: Option<&AvoidanceSpec>) -> Result<Self, ParamError> {
        spec.validate().map_err(|e| e.under("law"))?;
        if obstacles.len() > MAX_OBSTACLES {
            return Err(ParamError {
                field: "obstacles".into(),
                message: format!("{} obstacles; a law avoids at most {MAX_OBSTACLES}", obstacles.len()),
            });
        }
        let obstacles = resolve_obstacles(obstacles)?;
        let region = neighbours.map(|n| n.resolve().map_err(|e| e.under("neighbours"))).transpose()?;
        TrackingLaw::new(*spec, obstacles, region)
    }

    pub fn spec(&self) -> &LawSpec {
        &self.spec
    }

    pub fn obstacles(&self) -> &[StaticObstacle] {
        &self.obstacles
    }

    pub fn neighbour_region(&self) -> Option<&Avoidance> {
        self.neighbour_region.as_ref()
    }

    pub fn trace(&self) -> &LawTrace {
        &self.trace
    }

    /// Forgets the velocity history and any frozen reference (a scenario reset).
    pub fn reset(&mut self) {
        self.previous = None;
        self.previous_count = 0;
        self.frozen = None;
        self.trace = LawTrace::default();
    }

    /// One tick: `pose = (x, y, θ)` at time `t`, the reference point and its velocity, and the
    /// neighbours' published positions (same order every tick: index `j` is always the same
    /// robot, which is what lets their velocities be estimated). A non-finite input gives `(0, 0)`.
    pub fn command(
        &mut self,
        t: f64,
        pose: Vector3<f64>,
        reference: Vector2<f64>,
        reference_velocity: Vector2<f64>,
        neighbours: &[Vector2<f64>],
    ) -> UnicycleCommand {
        if !(t.is_finite()
            && pose.iter().all(|v| v.is_finite())
            && reference.iter().chain(reference_velocity.iter()).all(|v| v.is_finite()))
        {
            return UnicycleCommand::default();
        }
        let p = Vector2::new(pose.x, pose.y);
        // Velocities by finite difference over the last period: what the plant really did,
        // saturation included, which the commanded values would not tell.
        let dt = self.previous.map_or(0.0, |(t0, _)| t - t0);
        let fresh = dt > 0.0;
        let own_velocity = match self.previous {
            Some((_, p0)) if fresh => (p - p0) / dt,
            _ => Vector2::zeros(),
        };
        let same_neighbours = fresh && neighbours.len() == self.previous_count;

        let region = self.neighbour_region;
        let detecting = self.obstacles.iter().any(|o| o.region.detects(p, o.centre))
            || region.is_some_and(|a| neighbours.iter().any(|n| finite(n) && a.detects(p, *n)));
        let frozen = self.spec.freeze_in_detection && detecting;
        let (p_d, v_d) = if frozen {
            (*self.frozen.get_or_insert(reference), Vector2::zeros())
        } else {
            self.frozen = None;
            (reference, reference_velocity)
        };

        let e = p - p_d;
        let e_dot = own_velocity - v_d;
        let (mut gradient, mut gradient_dot) = self.repulsion(p, own_velocity, neighbours, same_neighbours.then_some(dt));
        self.previous = Some((t, p));
        self.previous_count = neighbours.len();
        for (slot, n) in self.previous_neighbours.iter_mut().zip(neighbours) {
            *slot = *n;
        }

        // Head-on tie-break: turn the push while it opposes the pull (the turn's own rate is
        // left out of Ė, one of the estimate errors Assumption 3 allows).
        let deadlock_weight = deadlock_weight(e, gradient, self.spec.deadlock_window);
        if deadlock_weight > 0.0 && self.spec.deadlock_turn != 0.0 {
            let turn = rotation(-self.spec.deadlock_turn * deadlock_weight);
            gradient = turn * gradient;
            gradient_dot = turn * gradient_dot;
        }
        let big_e = e + gradient;
        let big_e_dot = e_dot + gradient_dot;
        let d = big_e.norm();

        // θ_d and its estimate, (5.11) and (5.15); at E = 0 the direction is undefined: keep the
        // last.
        let (mut theta_d, theta_d_dot) = if d > 0.0 && d.is_finite() {
            let rate = cross(big_e, big_e_dot) / (d * d);
            let rate = if rate.is_finite() { rate.clamp(-self.spec.theta_d_dot_max, self.spec.theta_d_dot_max) } else { 0.0 };
            ((-big_e.y).atan2(-big_e.x), rate)
        } else {
            (self.trace.theta_d, 0.0)
        };
        let mut e_theta = wrap_angle(pose.z - theta_d);
        let shift = singular_shift(e_theta, self.spec.singular_band, self.spec.singular_eps);
        if shift != 0.0 {
            theta_d += shift;
            e_theta = wrap_angle(pose.z - theta_d);
        }

        let omega = -self.spec.k_theta * e_theta + theta_d_dot;
        let v = if d.is_finite() { self.spec.k * d * e_theta.cos() } else { 0.0 };
        self.trace = LawTrace {
            reference: p_d,
            e,
            gradient,
            big_e,
            d,
            theta_d,
            e_theta,
            theta_d_dot,
            perturbed: shift != 0.0,
            deadlock_weight,
            detecting,
            frozen,
        };
        UnicycleCommand { v, omega }
    }
}

impl TrackingLaw {
    /// `Σ ∇V_a` and its rate `Σ ∇²V_a (ṗ − ṗ_o)` over the obstacles and the finite neighbours;
    /// a neighbour's velocity is differenced over `dt` when the same list was seen last tick.
    fn repulsion(
        &self,
        p: Vector2<f64>,
        own_velocity: Vector2<f64>,
        neighbours: &[Vector2<f64>],
        dt: Option<f64>,
    ) -> (Vector2<f64>, Vector2<f64>) {
        let mut gradient = Vector2::zeros();
        let mut rate = Vector2::zeros();
        for o in &self.obstacles {
            gradient += o.region.gradient(p, o.centre);
            rate += o.region.hessian(p, o.centre) * own_velocity;
        }
        let Some(a) = self.neighbour_region else { return (gradient, rate) };
        for (j, n) in neighbours.iter().enumerate().filter(|(_, n)| finite(n)) {
            let n_velocity = match (self.previous_neighbours.get(j), dt) {
                (Some(n0), Some(dt)) if j < self.previous_count => (n - n0) / dt,
                _ => Vector2::zeros(),
            };
            let n_velocity = if finite(&n_velocity) { n_velocity } else { Vector2::zeros() };
            gradient += a.gradient(p, *n);
            rate += a.hessian(p, *n) * (own_velocity - n_velocity);
        }
        (gradient, rate)
    }
}

fn finite(v: &Vector2<f64>) -> bool {
    v.x.is_finite() && v.y.is_finite()
}

/// Assumption 1: the shift of `θ_d` that moves `e_θ` by `ε` away from `±π/2` on the side it
/// lies (so `cos e_θ` keeps its sign and `V̇ ≤ 0` still holds); zero outside the band.
pub fn singular_shift(e_theta: f64, band: f64, eps: f64) -> f64 {
    if (e_theta.abs() - FRAC_PI_2).abs() >= band {
        return 0.0;
    }
    let side = if e_theta >= 0.0 { 1.0 } else { -1.0 };
    // e_θ' = e_θ − shift: towards 0 while |e_θ| ≤ π/2, towards ±π beyond.
    if e_theta.abs() <= FRAC_PI_2 {
        side * eps
    } else {
        -side * eps
    }
}

/// How exactly the push `−∇V_a` opposes the pull `−e`: 1 when opposite, falling linearly to 0
/// as they depart from opposite by `window`; 0 when either vanishes.
pub fn deadlock_weight(e: Vector2<f64>, gradient: Vector2<f64>, window: f64) -> f64 {
    let (ne, ng) = (e.norm(), gradient.norm());
    if window <= 0.0 || ne == 0.0 || ng == 0.0 || !(ne * ng).is_finite() {
        return 0.0;
    }
    let away_from_opposite = (-e.dot(&gradient) / (ne * ng)).clamp(-1.0, 1.0).acos();
    (1.0 - away_from_opposite / window).max(0.0)
}
