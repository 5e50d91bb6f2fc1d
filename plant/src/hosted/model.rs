//! One plant, whatever the case study: step it a control period with one command per agent,
//! read each agent's sensors. Commands of the wrong kind or with non-finite values are not
//! applied: that agent's actuators take their safe state, and the step reports it.

use super::{Command, CommandKind, Sensing};
use crate::arm2r::{Arm2r, ArmStep};
use crate::collective::{Collective, PlantFault};
use crate::sensors::Sensors;
use crate::unicycle::Unicycle;
use nalgebra::{Vector2, Vector3, Vector4};

/// The simulated physical system.
/// One per plant process, built once and stepped in place: the size difference of the variants
/// costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum PlantModel {
    Collective { plant: Collective, torques: Vec<Vector4<f64>> },
    Unicycles { robots: Vec<Unicycle>, period: f64, time: f64 },
    Arm { arm: Arm2r, period: f64, time: f64, last: Option<ArmStep> },
}

/// A command the plant may apply: the right kind and every value finite.
fn usable(c: &Command, kind: CommandKind) -> bool {
    c.kind == kind && c.as_slice().iter().all(|v| v.is_finite())
}

/// What one step did besides moving: commands refused and inputs clipped.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantStatus {
    /// Agents whose command was refused (wrong kind, non-finite) and held safe this period.
    pub refused: u32,
    /// Agents whose inputs the plant saturated (unicycle speed limits).
    pub clipped: u32,
}

impl PlantModel {
    pub fn collective(plant: Collective) -> Self {
        let n = plant.config().agents.len();
        PlantModel::Collective { plant, torques: vec![Vector4::zeros(); n] }
    }

    pub fn unicycles(robots: Vec<Unicycle>, period: f64) -> Self {
        PlantModel::Unicycles { robots, period, time: 0.0 }
    }

    pub fn arm(arm: Arm2r, period: f64) -> Self {
        PlantModel::Arm { arm, period, time: 0.0, last: None }
    }

    pub fn agents(&self) -> usize {
        match self {
            PlantModel::Collective { plant, .. } => plant.config().agents.len(),
            PlantModel::Unicycles { robots, .. } => robots.len(),
            PlantModel::Arm { .. } => 1,
        }
    }

    /// The command kind every agent of this plant must send.
    pub fn command_kind(&self) -> CommandKind {
        match self {
            PlantModel::Collective { .. } => CommandKind::WmmTorques,
            PlantModel::Unicycles { .. } => CommandKind::UnicycleVelocity,
            PlantModel::Arm { .. } => CommandKind::ArmTorques,
        }
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        match self {
            PlantModel::Collective { plant, .. } => plant.state().time,
            PlantModel::Unicycles { time, .. } | PlantModel::Arm { time, .. } => *time,
        }
    }

    pub fn period(&self) -> f64 {
        match self {
            PlantModel::Collective { plant, .. } => plant.config().period,
            PlantModel::Unicycles { period, .. } | PlantModel::Arm { period, .. } => *period,
        }
    }

    /// Advances one control period, each agent's command held (`None`: its safe state).
    pub fn step(&mut self, commands: &[Option<Command>]) -> Result<PlantStatus, PlantFault> {
        let n = self.agents();
        if commands.len() != n {
            return Err(PlantFault::TorqueCount { expected: n, got: commands.len() });
        }
        let mut status = PlantStatus::default();
        let kind = self.command_kind();
        let mut clipped = 0;
        let mut accept = |c: &Option<Command>| match c.filter(|c| usable(c, kind)) {
            Some(c) => Some(c),
            None => {
                status.refused += u32::from(c.is_some());
                None
            }
        };
        match self {
            PlantModel::Collective { plant, torques } => {
                for (t, c) in torques.iter_mut().zip(commands) {
                    *t = accept(c).map_or(Vector4::zeros(), |c| Vector4::from(c.values));
                }
                plant.step(torques)?;
            }
            PlantModel::Unicycles { robots, period, time } => {
                for (r, c) in robots.iter_mut().zip(commands) {
                    let (v, w) = accept(c).map_or((0.0, 0.0), |c| (c.values[0], c.values[1]));
                    let s = r.step(v, w, *period);
                    clipped += u32::from(s.v_clipped || s.omega_clipped);
                }
                *time += *period;
            }
            PlantModel::Arm { arm, period, time, last } => {
                let tau = accept(&commands[0]).map_or(Vector2::zeros(), |c| Vector2::new(c.values[0], c.values[1]));
                *last = Some(arm.step(tau, *period));
                *time += *period;
            }
        }
        status.clipped = clipped;
        Ok(status)
    }

    /// Agent `i`'s sensor readings at the current state.
    pub fn sense(&self, i: usize, sensors: &mut Sensors) -> Sensing {
        match self {
            PlantModel::Collective { plant, .. } => {
                let f = plant.report().pin_force_world[i];
                Sensing::Wmm(sensors.observe_wmm(&plant.state().agents[i], f))
            }
            PlantModel::Unicycles { robots, .. } => {
                let p = robots[i].pose();
                Sensing::Unicycle(sensors.observe_pose(Vector3::new(p.x, p.y, p.phi)))
            }
            PlantModel::Arm { arm, .. } => Sensing::Arm(sensors.observe_arm(arm.q(), arm.qd(), arm.contact_force())),
        }
    }
}
