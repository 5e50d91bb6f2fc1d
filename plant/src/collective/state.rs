//! The integrated state of a collective, and helpers to build closed-chain initial states.

use super::config::{CollectiveConfig, PayloadState};
use crate::wmm::{arm_inverse_kinematics, Coords, Elbow, WmmState};

/// Energy that crossed each robot's boundary since the start, J.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AgentWork {
    /// `∫ τ·ż dt`: work done by the motors.
    pub actuator: f64,
    /// `∫ żᵀ D ż dt`: energy lost to viscous friction.
    pub friction: f64,
}

/// Time, every robot's `(q, ż)`, the payload and the accumulated work.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectiveState {
    /// Simulated time, s.
    pub time: f64,
    pub agents: Vec<WmmState>,
    pub payload: Option<PayloadState>,
    pub work: Vec<AgentWork>,
}

impl CollectiveState {
    /// Free robots (no payload) at the given states.
    pub fn free(agents: Vec<WmmState>) -> Self {
        let n = agents.len();
        CollectiveState { time: 0.0, agents, payload: None, work: vec![AgentWork::default(); n] }
    }

    /// A closed chain at rest: the payload at `payload`, each base at `bases[i] = (x, y, φ)`,
    /// each arm solved so that its EE sits on its grasp point. `None` if a grasp is out of reach.
    pub fn closed_chain(config: &CollectiveConfig, payload: PayloadState, bases: &[(f64, f64, f64)], elbows: &[Elbow]) -> Option<Self> {
        let pl = config.payload.as_ref()?;
        let mut agents = Vec::with_capacity(bases.len());
        for (i, &(x, y, phi)) in bases.iter().enumerate() {
            let mut q = Coords::from([x, y, phi, 0.0, 0.0, 0.0, 0.0]);
            let target = payload.point(pl.grasp.get(i)?);
            let (t1, t2) = arm_inverse_kinematics(config.agents.get(i)?, &q, target, *elbows.get(i)?)?;
            q[5] = t1;
            q[6] = t2;
            agents.push(WmmState { q, zd: nalgebra::Vector4::zeros() });
        }
        let n = agents.len();
        Some(CollectiveState { time: 0.0, agents, payload: Some(payload), work: vec![AgentWork::default(); n] })
    }

    /// Checks the state's shape against the configuration and that every number is finite.
    pub(crate) fn check(&self, config: &CollectiveConfig) -> Result<(), String> {
        let n = config.agents.len();
        if self.agents.len() != n {
            return Err(format!("{} robot states for {n} robots", self.agents.len()));
        }
        if self.work.len() != n {
            return Err(format!("{} work accumulators for {n} robots", self.work.len()));
        }
        if config.payload.is_some() != self.payload.is_some() {
            return Err("payload state present exactly when the configuration has a payload".into());
        }
        for (i, a) in self.agents.iter().enumerate() {
            if !a.is_finite() {
                return Err(format!("agent {i}: state is not finite"));
            }
        }
        if let Some(p) = &self.payload {
            if !p.pose.iter().chain(p.velocity.iter()).all(|v| v.is_finite()) {
                return Err("payload state is not finite".into());
            }
        }
        Ok(())
    }
}
