//! Hybrid impedance force control of the fixed-base arm (thesis §7.5) as a hosted controller.
//! The measured force comes from the observation, whatever produced it (plant or Net F/T).

use super::BuildContext;
use crate::force::{HybridImpedance, HybridImpedanceConfig, Phase};
use crate::interface::{Command, CommandKind, Controller, Diagnostics, Observation, Publication, Sensing};
use cohort_plant::arm2r::{ee_velocity, forward_kinematics};
use cohort_plant::params::ParamError;
use nalgebra::Vector2;

pub struct HybridImpedanceController {
    law: HybridImpedance,
    config: HybridImpedanceConfig,
    /// The controller's own link model (for the EE it publishes).
    links: cohort_plant::LinkParams,
    publication: Publication,
}

impl HybridImpedanceController {
    /// `config.period` may be left out (0): the scenario's period is used.
    pub fn build(config: &HybridImpedanceConfig, ctx: &BuildContext<'_>) -> Result<Self, ParamError> {
        let mut config = config.clone();
        if config.period == 0.0 {
            config.period = ctx.period;
        } else if config.period != ctx.period {
            return Err(ParamError {
                field: format!("{}.period", ctx.at),
                message: format!("differs from the scenario's period {} s", ctx.period),
            });
        }
        let law = HybridImpedance::new(&config).map_err(|e| e.under(ctx.at))?;
        let links = config.model.resolve().map_err(|e| e.under(&format!("{}.model", ctx.at)))?.links;
        Ok(HybridImpedanceController { law, config, links, publication: Publication::default() })
    }
}

impl Controller for HybridImpedanceController {
    fn kind(&self) -> CommandKind {
        CommandKind::ArmTorques
    }

    fn step(&mut self, obs: &Observation<'_>) -> Option<Command> {
        let Sensing::Arm(own) = obs.own else { return None };
        let ee = forward_kinematics(&self.links, Vector2::from(self.config.base), own.q).ee;
        let v = ee_velocity(&self.links, own.q, own.qd);
        self.publication = Publication { tick: obs.tick, ee: ee.into(), ee_velocity: v.into(), healthy: true, ..Publication::default() };
        let tau = self.law.step(obs.time, own.q, own.qd, own.contact_force).ok()?;
        Some(Command::arm(tau.into()))
    }

    fn publication(&self) -> Publication {
        self.publication
    }

    fn diagnostics(&self) -> Diagnostics {
        let mut d = Diagnostics::default();
        d.push("push_force_filtered", self.law.push_force());
        d.push("in_contact", if self.law.phase() == Phase::Contact { 1.0 } else { 0.0 });
        d
    }
}
