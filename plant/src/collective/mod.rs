//! N ≥ 1 WMMs, free or pinned to one planar payload (docs/model.md, The collective and its
//! payload), stepped one control period at a time with RK4 substeps. Accelerations and pin
//! forces are solved together in O(N) ([`pins`]); pin drift is projected away at the end of
//! every period.

mod config;
mod evaluate;
mod integrate;
pub mod pins;
mod state;

pub use config::{CollectiveConfig, PayloadParams, PayloadState, DEFAULT_SUBSTEPS};
pub use evaluate::{AgentRate, PayloadRate};
pub use state::{AgentWork, CollectiveState};

use crate::params::ParamError;
use nalgebra::{Vector2, Vector3, Vector4};
use std::fmt;

/// Why a step could not be taken; the plant process turns this into a fault, never a crash.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantFault {
    /// `torques` did not have one entry per robot.
    TorqueCount { expected: usize, got: usize },
    /// A robot's mass matrix lost positive definiteness (only for non-finite states).
    SingularMass { agent: usize },
    /// A robot's EE lost mobility at its pin (arm singular and base unable to help).
    SingularPin { agent: usize },
    /// The payload's pin system was singular.
    SingularPayload,
    /// The state became non-finite.
    NonFiniteState { agent: usize },
}

impl fmt::Display for PlantFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlantFault::TorqueCount { expected, got } => write!(f, "expected {expected} torque vectors, got {got}"),
            PlantFault::SingularMass { agent } => write!(f, "agent {agent}: mass matrix not positive definite"),
            PlantFault::SingularPin { agent } => write!(f, "agent {agent}: end effector singular at its pin"),
            PlantFault::SingularPayload => write!(f, "payload pin system singular"),
            PlantFault::NonFiniteState { agent } => write!(f, "agent {agent}: state is not finite"),
        }
    }
}

impl std::error::Error for PlantFault {}

/// Why a collective could not be built.
#[derive(Debug, Clone, PartialEq)]
pub enum BuildError {
    Param(ParamError),
    /// The initial state does not match the configuration.
    State(String),
    /// The initial pins are open by more than [`MAX_INITIAL_PIN_GAP`].
    PinsOpen {
        agent: usize,
        gap: f64,
    },
    Fault(PlantFault),
}

impl fmt::Display for BuildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BuildError::Param(e) => write!(f, "{e}"),
            BuildError::State(s) => write!(f, "initial state: {s}"),
            BuildError::PinsOpen { agent, gap } => {
                write!(f, "initial state: agent {agent}'s end effector is {gap:.3e} m from its grasp point")
            }
            BuildError::Fault(e) => write!(f, "initial state: {e}"),
        }
    }
}

impl std::error::Error for BuildError {}

/// The largest initial pin gap that is closed silently, m; larger ones are configuration errors.
pub const MAX_INITIAL_PIN_GAP: f64 = 1e-3;

/// What one step produced, besides the new state: what the wrist sensors measure, the
/// constraint quality and the energy.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepReport {
    /// Force the payload applies to each EE, world frame, N (zero for free robots).
    pub pin_force_world: Vec<Vector2<f64>>,
    /// The same force in each robot's link-2 frame (what a wrist F/T sensor reads), N.
    pub pin_force_link2: Vec<Vector2<f64>>,
    /// Each EE position, m.
    pub ee: Vec<Vector2<f64>>,
    /// Largest pin gap after projection, m.
    pub pin_residual: f64,
    /// Largest pin gap the integrator left before projection, m.
    pub pin_drift: f64,
    /// Largest relative pin velocity after projection, m/s.
    pub pin_velocity_residual: f64,
    /// Kinetic energy of all robots and the payload, J.
    pub kinetic_energy: f64,
    /// Payload acceleration `ẍ_o` under the torques just applied.
    pub payload_acceleration: Option<Vector3<f64>>,
    /// Torque vectors refused this step (non-finite) and replaced by zero.
    pub rejected_torques: usize,
}

/// A collective ready to be stepped: configuration, state, and preallocated working memory so
/// that [`Collective::step`] never touches the heap.
#[derive(Debug, Clone)]
pub struct Collective {
    config: CollectiveConfig,
    state: CollectiveState,
    work: integrate::Workspace,
    torques: Vec<Vector4<f64>>,
    report: StepReport,
}

/// Each robot's `z̈`, each pin's force and the payload's `ẍ_o` (see [`Collective::accelerations`]).
pub type Accelerations = (Vec<Vector4<f64>>, Vec<Vector2<f64>>, Option<Vector3<f64>>);

impl Collective {
    /// Validates the configuration and the initial state, then closes the pins exactly.
    pub fn new(config: CollectiveConfig, initial: CollectiveState) -> Result<Self, BuildError> {
        config.validate().map_err(BuildError::Param)?;
        initial.check(&config).map_err(BuildError::State)?;
        let n = config.agents.len();
        let mut c = Collective {
            work: integrate::Workspace::new(n),
            torques: vec![Vector4::zeros(); n],
            report: StepReport {
                pin_force_world: vec![Vector2::zeros(); n],
                pin_force_link2: vec![Vector2::zeros(); n],
                ee: vec![Vector2::zeros(); n],
                ..StepReport::default()
            },
            config,
            state: initial,
        };
        if c.config.payload.is_some() {
            c.close_initial_pins()?;
        }
        c.finish_period().map_err(BuildError::Fault)?;
        Ok(c)
    }

    pub fn config(&self) -> &CollectiveConfig {
        &self.config
    }

    pub fn state(&self) -> &CollectiveState {
        &self.state
    }

    /// The report of the last step (or of the initial state).
    pub fn report(&self) -> &StepReport {
        &self.report
    }

    /// Advances one control period with `torques[i]` held on robot `i` (zero-order hold).
    pub fn step(&mut self, torques: &[Vector4<f64>]) -> Result<&StepReport, PlantFault> {
        let n = self.config.agents.len();
        if torques.len() != n {
            return Err(PlantFault::TorqueCount { expected: n, got: torques.len() });
        }
        let mut rejected = 0;
        for (dst, src) in self.torques.iter_mut().zip(torques) {
            *dst = if src.iter().all(|v| v.is_finite()) {
                *src
            } else {
                rejected += 1;
                Vector4::zeros()
            };
        }
        let dt = self.config.period / self.config.substeps as f64;
        for _ in 0..self.config.substeps {
            integrate::rk4_substep(&self.config, &mut self.state, &self.torques, &mut self.work, dt)?;
        }
        self.state.time += self.config.period;
        self.finish_period()?;
        self.report.rejected_torques = rejected;
        Ok(&self.report)
    }

    /// Accelerations and pin forces at the current state under `torques`, without stepping:
    /// for cross-checks against other solvers. Returns each robot's `z̈` and the payload's `ẍ_o`.
    pub fn accelerations(&mut self, torques: &[Vector4<f64>]) -> Result<Accelerations, PlantFault> {
        let w = &mut self.work;
        let pr = evaluate::evaluate(
            &self.config,
            &self.state.agents,
            self.state.payload.as_ref(),
            torques,
            &mut w.scratch,
            &mut w.pins,
            &mut w.rates,
        )?;
        let zdd = w.rates.iter().map(|r| r.zdd).collect();
        let forces = w.pins.iter().map(|p| p.force).collect();
        Ok((zdd, forces, pr.map(|p| p.acceleration)))
    }

    /// Evaluates the end-of-period state (forces, energy), projects the pins and fills the report.
    fn finish_period(&mut self) -> Result<(), PlantFault> {
        for (i, a) in self.state.agents.iter().enumerate() {
            if !a.is_finite() {
                return Err(PlantFault::NonFiniteState { agent: i });
            }
        }
        let w = &mut self.work;
        let pr = evaluate::evaluate(
            &self.config,
            &self.state.agents,
            self.state.payload.as_ref(),
            &self.torques,
            &mut w.scratch,
            &mut w.pins,
            &mut w.rates,
        )?;
        let r = &mut self.report;
        r.payload_acceleration = pr.map(|p| p.acceleration);
        let mut energy = 0.0;
        for (i, (s, pin)) in w.scratch.iter().zip(&w.pins).enumerate() {
            r.pin_force_world[i] = pin.force;
            r.pin_force_link2[i] = crate::geometry::rotation(s.link2_angle).transpose() * pin.force;
            r.ee[i] = s.ee;
            energy += s.kinetic_energy;
        }
        if let Some(payload) = self.state.payload.as_mut() {
            let mass = evaluate::payload_mass(&self.config);
            energy += 0.5 * payload.velocity.dot(&(mass * payload.velocity));
            let (drift, residual, vel_residual) = integrate::project_pins(&self.config, &mut self.state.agents, payload, w, &mass)?;
            r.pin_drift = drift;
            r.pin_residual = residual;
            r.pin_velocity_residual = vel_residual;
        }
        r.kinetic_energy = energy;
        Ok(())
    }

    /// Newton iterations of the position projection until the pins close to rounding.
    fn close_initial_pins(&mut self) -> Result<(), BuildError> {
        let payload = self.state.payload.expect("checked by caller");
        let pl = self.config.payload.as_ref().expect("checked by caller");
        for (i, a) in self.state.agents.iter().enumerate() {
            let ee = crate::wmm::positions(&self.config.agents[i], &a.q).ee;
            let gap = (ee - payload.point(&pl.grasp[i])).norm();
            if !(gap <= MAX_INITIAL_PIN_GAP) {
                return Err(BuildError::PinsOpen { agent: i, gap });
            }
        }
        for _ in 0..20 {
            self.finish_period().map_err(BuildError::Fault)?;
            if self.report.pin_residual < 1e-14 && self.report.pin_drift < 1e-12 {
                break;
            }
        }
        Ok(())
    }
}
