//! Fixed-base planar 2R arm of thesis §7.5 (docs/model.md, The fixed-base 2R arm and the wall):
//! the Table 1 links on a fixed base, optionally touching a [`Wall`]. `q = [θ_1, θ_2]`, `θ_1`
//! absolute from the world x-axis, `θ_2` relative to link 1.
//!
//! ```text
//! M(q) q̈ + C(q, q̇) = τ + Jᵀ F − D q̇
//! ```
//!
//! The kinematic and dynamic terms are free functions so the force controller can use the very
//! same model (the thesis's computed-torque law needs `M`, `C`, `J`, `J̇ q̇`).

use crate::geometry::{perp, unit};
use crate::params::{check_finite, ArmParams, LinkParams, ParamError};
use crate::wall::Wall;
use nalgebra::{Matrix2, Vector2};

/// RK4 substeps per period by default: at 1 ms (0.25 ms substeps) the energy drift of free
/// motion stays far below docs/model.md's 1e-6 over 10 s, and the wall's 70 rad/s mode is resolved.
pub const DEFAULT_SUBSTEPS: usize = 4;

/// The points of the arm in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPoints {
    pub elbow: Vector2<f64>,
    pub cm_1: Vector2<f64>,
    pub cm_2: Vector2<f64>,
    pub ee: Vector2<f64>,
}

/// Forward kinematics from the base (shoulder) point.
#[inline]
pub fn forward_kinematics(links: &LinkParams, base: Vector2<f64>, q: Vector2<f64>) -> ArmPoints {
    let u1 = unit(q[0]);
    let u12 = unit(q[0] + q[1]);
    let elbow = base + u1 * links.l_1;
    ArmPoints { elbow, cm_1: base + u1 * links.l_c1, cm_2: elbow + u12 * links.l_c2, ee: elbow + u12 * links.l_2 }
}

/// End-effector Jacobian `∂p_EE/∂q`, world frame; independent of the base point.
#[inline]
pub fn ee_jacobian(links: &LinkParams, q: Vector2<f64>) -> Matrix2<f64> {
    let a = perp(unit(q[0])) * links.l_1;
    let b = perp(unit(q[0] + q[1])) * links.l_2;
    let c1 = a + b;
    Matrix2::new(c1.x, b.x, c1.y, b.y)
}

/// End-effector velocity `J q̇`.
#[inline]
pub fn ee_velocity(links: &LinkParams, q: Vector2<f64>, qd: Vector2<f64>) -> Vector2<f64> {
    ee_jacobian(links, q) * qd
}

/// `J̇ q̇`: the part of the EE acceleration that is there even with `q̈ = 0`.
#[inline]
pub fn jdot_qdot(links: &LinkParams, q: Vector2<f64>, qd: Vector2<f64>) -> Vector2<f64> {
    let w1 = qd[0];
    let w12 = qd[0] + qd[1];
    -(unit(q[0]) * (links.l_1 * w1 * w1) + unit(q[0] + q[1]) * (links.l_2 * w12 * w12))
}

/// Joint-space mass matrix (symmetric positive definite for valid links).
#[inline]
pub fn mass_matrix(links: &LinkParams, q: Vector2<f64>) -> Matrix2<f64> {
    let p = links;
    let h = p.m_2 * p.l_1 * p.l_c2 * q[1].cos();
    let m22 = p.m_2 * p.l_c2 * p.l_c2 + p.i_2;
    let m12 = m22 + h;
    let m11 = p.m_1 * p.l_c1 * p.l_c1 + p.i_1 + p.m_2 * p.l_1 * p.l_1 + m22 + 2.0 * h;
    Matrix2::new(m11, m12, m12, m22)
}

/// Coriolis and centrifugal torques `C(q, q̇)` (the Christoffel form of `M`).
#[inline]
pub fn coriolis(links: &LinkParams, q: Vector2<f64>, qd: Vector2<f64>) -> Vector2<f64> {
    let g = links.m_2 * links.l_1 * links.l_c2 * q[1].sin();
    Vector2::new(-g * qd[1] * (2.0 * qd[0] + qd[1]), g * qd[0] * qd[0])
}

/// Kinetic energy `½ q̇ᵀ M q̇`.
#[inline]
pub fn kinetic_energy(links: &LinkParams, q: Vector2<f64>, qd: Vector2<f64>) -> f64 {
    0.5 * qd.dot(&(mass_matrix(links, q) * qd))
}

/// What one period did, read at its end (the instant the next command is computed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmStep {
    /// The torque integrated: the command, or zero when it was rejected.
    pub torque: Vector2<f64>,
    /// A non-finite torque was commanded; zero torque was applied instead.
    pub torque_rejected: bool,
    /// World-frame force of the wall on the EE at the end of the period (`F_x ≤ 0`, `F_y = 0`).
    pub contact_force: Vector2<f64>,
    /// `max(0, x_EE − x_w)` at the end of the period; zero without a wall.
    pub penetration: f64,
    pub kinetic_energy: f64,
    /// Work since construction (or `set_state`) by the motors, the wall (either sign: it stores
    /// energy) and the friction (never positive); `ΔT` is their sum up to the integration error.
    pub actuator_work: f64,
    pub contact_work: f64,
    pub friction_work: f64,
}

/// Integrated state: joints plus the running work integrals, stepped together by RK4 so the
/// energy balance checks the integrator, not a second quadrature.
#[derive(Debug, Clone, Copy, PartialEq)]
struct State {
    q: Vector2<f64>,
    qd: Vector2<f64>,
    work: [f64; 3],
}

impl State {
    fn axpy(&self, h: f64, d: &State) -> State {
        State {
            q: self.q + d.q * h,
            qd: self.qd + d.qd * h,
            work: [self.work[0] + h * d.work[0], self.work[1] + h * d.work[1], self.work[2] + h * d.work[2]],
        }
    }
}

/// The arm plant: state, friction, optional wall, integrator settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Arm2r {
    params: ArmParams,
    base: Vector2<f64>,
    wall: Option<Wall>,
    substeps: usize,
    state: State,
}

impl Arm2r {
    /// Validates the parameters and the initial state (fields `q[k]`, `qd[k]` on failure).
    pub fn new(params: ArmParams, base: Vector2<f64>, q: Vector2<f64>, qd: Vector2<f64>) -> Result<Self, ParamError> {
        params.validate()?;
        check_finite("base[0]", base.x)?;
        check_finite("base[1]", base.y)?;
        check_state(q, qd)?;
        Ok(Arm2r { params, base, wall: None, substeps: DEFAULT_SUBSTEPS, state: State { q, qd, work: [0.0; 3] } })
    }

    pub fn with_wall(mut self, wall: Option<Wall>) -> Self {
        self.wall = wall;
        self
    }

    /// RK4 substeps per [`step`](Self::step); at least one.
    pub fn with_substeps(mut self, substeps: usize) -> Result<Self, ParamError> {
        if substeps == 0 {
            return Err(ParamError { field: "substeps".into(), message: "must be >= 1, got 0".into() });
        }
        self.substeps = substeps;
        Ok(self)
    }

    pub fn params(&self) -> &ArmParams {
        &self.params
    }

    pub fn base(&self) -> Vector2<f64> {
        self.base
    }

    pub fn wall(&self) -> Option<&Wall> {
        self.wall.as_ref()
    }

    pub fn substeps(&self) -> usize {
        self.substeps
    }

    pub fn q(&self) -> Vector2<f64> {
        self.state.q
    }

    pub fn qd(&self) -> Vector2<f64> {
        self.state.qd
    }

    /// Places the arm (a scenario reset); the work integrals restart from zero.
    pub fn set_state(&mut self, q: Vector2<f64>, qd: Vector2<f64>) -> Result<(), ParamError> {
        check_state(q, qd)?;
        self.state = State { q, qd, work: [0.0; 3] };
        Ok(())
    }

    pub fn points(&self) -> ArmPoints {
        forward_kinematics(&self.params.links, self.base, self.state.q)
    }

    pub fn kinetic_energy(&self) -> f64 {
        kinetic_energy(&self.params.links, self.state.q, self.state.qd)
    }

    /// The wall's force on the EE in the current state (zero without a wall).
    pub fn contact_force(&self) -> Vector2<f64> {
        self.contact_at(self.state.q, self.state.qd)
    }

    /// Advances one period `dt` with `tau` held constant. A non-finite `dt` or `dt ≤ 0` moves
    /// nothing.
    pub fn step(&mut self, tau: Vector2<f64>, dt: f64) -> ArmStep {
        let torque_rejected = !(tau[0].is_finite() && tau[1].is_finite());
        let torque = if torque_rejected { Vector2::zeros() } else { tau };
        if dt.is_finite() && dt > 0.0 {
            let h = dt / self.substeps as f64;
            for _ in 0..self.substeps {
                self.state = self.rk4(self.state, torque, h);
            }
        }
        let s = &self.state;
        let ee = self.points().ee;
        ArmStep {
            torque,
            torque_rejected,
            contact_force: self.contact_at(s.q, s.qd),
            penetration: self.wall.map_or(0.0, |w| w.penetration(ee.x)),
            kinetic_energy: self.kinetic_energy(),
            actuator_work: s.work[0],
            contact_work: s.work[1],
            friction_work: s.work[2],
        }
    }

    fn contact_at(&self, q: Vector2<f64>, qd: Vector2<f64>) -> Vector2<f64> {
        match &self.wall {
            None => Vector2::zeros(),
            Some(w) => {
                let links = &self.params.links;
                w.force(forward_kinematics(links, self.base, q).ee, ee_velocity(links, q, qd))
            }
        }
    }

    /// Time derivative of the integrated state, with the contact force evaluated at this stage.
    fn derivative(&self, s: &State, tau: Vector2<f64>) -> State {
        let links = &self.params.links;
        let jac = ee_jacobian(links, s.q);
        let f = match &self.wall {
            None => Vector2::zeros(),
            Some(w) => w.force(forward_kinematics(links, self.base, s.q).ee, jac * s.qd),
        };
        let contact = jac.transpose() * f;
        let friction = Vector2::new(-self.params.friction[0] * s.qd[0], -self.params.friction[1] * s.qd[1]);
        let rhs = tau + contact + friction - coriolis(links, s.q, s.qd);
        let qdd = solve_spd2(&mass_matrix(links, s.q), rhs);
        State { q: s.qd, qd: qdd, work: [tau.dot(&s.qd), contact.dot(&s.qd), friction.dot(&s.qd)] }
    }

    fn rk4(&self, s: State, tau: Vector2<f64>, h: f64) -> State {
        let k1 = self.derivative(&s, tau);
        let k2 = self.derivative(&s.axpy(0.5 * h, &k1), tau);
        let k3 = self.derivative(&s.axpy(0.5 * h, &k2), tau);
        let k4 = self.derivative(&s.axpy(h, &k3), tau);
        let mut incr = k1.axpy(2.0, &k2).axpy(2.0, &k3).axpy(1.0, &k4);
        incr.work.iter_mut().for_each(|w| *w /= 6.0);
        incr.q /= 6.0;
        incr.qd /= 6.0;
        s.axpy(h, &incr)
    }
}

fn check_state(q: Vector2<f64>, qd: Vector2<f64>) -> Result<(), ParamError> {
    check_finite("q[0]", q[0])?;
    check_finite("q[1]", q[1])?;
    check_finite("qd[0]", qd[0])?;
    check_finite("qd[1]", qd[1])
}

/// `M⁻¹ b` for a symmetric 2×2 `M` by Cramer's rule: no pivoting is needed as `M` is SPD.
#[inline]
fn solve_spd2(m: &Matrix2<f64>, b: Vector2<f64>) -> Vector2<f64> {
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    Vector2::new(m[(1, 1)] * b[0] - m[(0, 1)] * b[1], m[(0, 0)] * b[1] - m[(1, 0)] * b[0]) / det
}
