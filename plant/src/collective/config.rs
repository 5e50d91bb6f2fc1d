//! What a collective is made of: the robots, the optional payload and its grasp points, and
//! how finely a control period is integrated. Validated once, before any step.

use crate::params::{check_finite, check_non_negative, check_positive, ParamError, WmmParams};
use nalgebra::Vector2;

/// A planar rigid payload gripped through passive pins (docs/model.md, Payload).
#[derive(Debug, Clone, PartialEq)]
pub struct PayloadParams {
    /// Mass `m_o`, kg.
    pub mass: f64,
    /// Inertia `I_o` about its CM, kg·m².
    pub inertia: f64,
    /// Grasp point `a_i` of agent `i`, in the payload frame, m.
    pub grasp: Vec<Vector2<f64>>,
}

impl PayloadParams {
    /// A uniform bar of length `length` along the payload's y axis, held at both ends:
    /// the two-robot payload of the thesis (agent 0 at `+l/2`, agent 1 at `−l/2`).
    pub fn bar(mass: f64, length: f64) -> Self {
        PayloadParams {
            mass,
            inertia: mass * length * length / 12.0,
            grasp: vec![Vector2::new(0.0, length / 2.0), Vector2::new(0.0, -length / 2.0)],
        }
    }

    /// A uniform disc of `radius` held at `n` points evenly spaced on its rim, agent 0 at angle
    /// `start`: the scaled payload of the beyond-the-thesis cases.
    pub fn disc(mass: f64, radius: f64, n: usize, start: f64) -> Self {
        let grasp = (0..n)
            .map(|i| {
                let a = start + std::f64::consts::TAU * i as f64 / n as f64;
                Vector2::new(radius * a.cos(), radius * a.sin())
            })
            .collect();
        PayloadParams { mass, inertia: 0.5 * mass * radius * radius, grasp }
    }

    fn validate(&self, agents: usize) -> Result<(), ParamError> {
        crate::params::check_mass("payload.mass", self.mass)?;
        crate::params::check_inertia("payload.inertia", self.inertia)?;
        if self.grasp.len() != agents {
            return Err(ParamError {
                field: "payload.grasp".into(),
                message: format!("needs one grasp point per agent ({agents}), got {}", self.grasp.len()),
            });
        }
        for (i, a) in self.grasp.iter().enumerate() {
            check_finite(&format!("payload.grasp[{i}].x"), a.x)?;
            check_finite(&format!("payload.grasp[{i}].y"), a.y)?;
        }
        Ok(())
    }
}

/// The collective: N ≥ 1 WMMs, free or all pinned to one payload.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectiveConfig {
    /// Each robot's true parameters (they may differ between robots).
    pub agents: Vec<WmmParams>,
    /// The shared payload; `None` for robots that drive freely.
    pub payload: Option<PayloadParams>,
    /// Control period `T`, s: one [`super::Collective::step`] advances time by this much.
    pub period: f64,
    /// RK4 substeps per control period.
    pub substeps: usize,
}

/// Default substeps per 1 ms period: RK4 at 0.5 ms keeps energy to ~1e-9 over 10 s.
pub const DEFAULT_SUBSTEPS: usize = 2;

impl CollectiveConfig {
    /// `n` default robots with no payload, at the default 1 ms period.
    pub fn free(n: usize) -> Self {
        CollectiveConfig { agents: vec![WmmParams::default(); n], payload: None, period: 1e-3, substeps: DEFAULT_SUBSTEPS }
    }

    /// `n` default robots holding `payload`, at the default 1 ms period.
    pub fn with_payload(n: usize, payload: PayloadParams) -> Self {
        CollectiveConfig { payload: Some(payload), ..Self::free(n) }
    }

    /// Checks every field; the first bad one is returned with its name.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.agents.is_empty() {
            return Err(ParamError { field: "agents".into(), message: "needs at least one robot".into() });
        }
        for (i, p) in self.agents.iter().enumerate() {
            p.validate().map_err(|e| e.under(&format!("agents[{i}]")))?;
        }
        if let Some(payload) = &self.payload {
            payload.validate(self.agents.len())?;
        }
        check_positive("period", self.period)?;
        check_non_negative("substeps", self.substeps as f64)?;
        if self.substeps == 0 {
            return Err(ParamError { field: "substeps".into(), message: "must be >= 1, got 0".into() });
        }
        Ok(())
    }
}

/// Pose and velocity of the payload: `x_o = (x, y, ψ)` and `ẋ_o`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadState {
    pub pose: nalgebra::Vector3<f64>,
    pub velocity: nalgebra::Vector3<f64>,
}

impl PayloadState {
    /// The payload at rest at `(x, y, ψ)`.
    pub fn at_rest(x: f64, y: f64, psi: f64) -> Self {
        PayloadState { pose: nalgebra::Vector3::new(x, y, psi), velocity: nalgebra::Vector3::zeros() }
    }

    /// World position of a point given in the payload frame.
    pub fn point(&self, local: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.pose.x, self.pose.y) + crate::geometry::rotation(self.pose.z) * local
    }
}
