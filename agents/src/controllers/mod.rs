//! Every controller the runtime can host, chosen by `kind` in a scenario's
//! `[agents.controller]` table, and built behind the one [`Controller`] interface.

pub mod cooperative;
pub mod hybrid_impedance;
pub mod unicycle;
pub mod wmm_motion;

use crate::interface::Controller;
use cohort_plant::collective::PayloadParams;
use cohort_plant::obstacle::ObstacleZone;
use cohort_plant::params::ParamError;
use serde::Deserialize;

pub use cooperative::{CooperativeController, CooperativeSpec};

/// `[agents.controller]`: which law, with its configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ControllerSpec {
    /// Cooperative payload transport by WMMs (thesis §4.4, §6.1).
    Cooperative(CooperativeSpec),
    /// Hybrid impedance force control of the fixed-base arm against a wall (thesis §7.5).
    HybridImpedance(crate::force::HybridImpedanceConfig),
    /// A unicycle tracking a path with collision avoidance (thesis §5.2–5.3).
    UnicycleTracking(crate::unicycle::TrackingConfig),
    /// A unicycle holding a formation slot or following a leader (thesis §5.4).
    Formation(crate::unicycle::FormationConfig),
    /// A free WMM: base on the tracking law with avoidance, arm on its EE path, computed torque (thesis §6.2).
    WmmMotion(wmm_motion::WmmMotionSpec),
}

/// What a controller may know a priori besides its own configuration.
#[derive(Debug, Clone, Copy)]
pub struct BuildContext<'a> {
    /// This agent's index among all agents.
    pub index: usize,
    pub agents: usize,
    /// Control period, s.
    pub period: f64,
    /// The payload as designed (grasp points, nominal mass), if any.
    pub payload: Option<&'a PayloadParams>,
    /// The obstacles known in advance.
    pub obstacles: &'a [ObstacleZone],
    /// Where this controller's table is, for error messages (e.g. `agents[1].controller`).
    pub at: &'a str,
    /// The agent's command limits: its guard saturates anything beyond them (and counts it);
    /// velocity controllers also shape their own commands to them.
    pub limits: [f64; 4],
}

impl ControllerSpec {
    pub fn build(&self, ctx: &BuildContext<'_>) -> Result<Box<dyn Controller>, ParamError> {
        Ok(match self {
            ControllerSpec::Cooperative(s) => Box::new(CooperativeController::build(s, ctx)?),
            ControllerSpec::HybridImpedance(c) => Box::new(hybrid_impedance::HybridImpedanceController::build(c, ctx)?),
            ControllerSpec::UnicycleTracking(c) => Box::new(unicycle::UnicycleTracking::build(c, ctx)?),
            ControllerSpec::Formation(c) => Box::new(unicycle::UnicycleFormation::build(c, ctx)?),
            ControllerSpec::WmmMotion(s) => Box::new(wmm_motion::WmmMotionController::build(s, ctx)?),
        })
    }
}
