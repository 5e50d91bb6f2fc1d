//! The WMM motion controller of thesis §6.2 (docs/control.md, WMM motion control) as hosted by
//! the runtime: configuration, the neighbours' axle points from their publications, and the law
//! of [`crate::wmm::motion`] (the tracking law on the base, EE tracking by the arm, computed-torque loop).

use super::BuildContext;
use crate::interface::{Command, CommandKind, Controller, Diagnostics, Observation, Publication, Sensing};
use crate::reference::{PathSpec, PointPath};
use crate::unicycle::law::MAX_NEIGHBOURS;
use crate::unicycle::{AvoidanceSpec, LawSpec, StaticObstacleSpec, TrackingLaw};
use crate::wmm::cooperative::PointReference;
use crate::wmm::motion::{MotionGains, MotionInputs, MotionLaw, MotionOutput};
use cohort_plant::geometry::unit;
use cohort_plant::params::{ParamError, WmmParamsSpec};
use nalgebra::Vector2;
use serde::Deserialize;

/// `[agents.controller]` with `kind = "wmm_motion"`. Gains are documented in each scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WmmMotionSpec {
    /// Path of the axle centre `P0`, the point the tracking law steers (and the metrics measure).
    pub base_reference: PathSpec,
    /// Path of the end effector.
    pub ee_reference: PathSpec,
    /// The tracking law's gains and options (`k`, `k_theta`, Assumption 1, tie-break …).
    pub law: LawSpec,
    /// Static obstacles; empty: the scenario's `[[obstacles]]` (round, α = β = 1).
    #[serde(default)]
    pub obstacles: Vec<StaticObstacleSpec>,
    /// The region around each neighbour's axle point; absent: neighbours are ignored.
    #[serde(default)]
    pub neighbours: Option<AvoidanceSpec>,
    /// Arm and inner-loop gains and bounds.
    pub gains: MotionGains,
    /// The robot model the agent believes in (default: docs/model.md's default robot).
    #[serde(default)]
    pub model: WmmParamsSpec,
}

/// The hosted controller: configuration resolved once, fixed-size scratch for neighbours.
pub struct WmmMotionController {
    index: usize,
    law: MotionLaw,
    base_reference: PointPath,
    ee_reference: PointPath,
    neighbours: [Vector2<f64>; MAX_NEIGHBOURS],
    publication: Publication,
    last: Option<MotionOutput>,
}

impl WmmMotionController {
    pub fn build(spec: &WmmMotionSpec, ctx: &BuildContext<'_>) -> Result<Self, ParamError> {
        super::unicycle::check_team(ctx)?;
        let at = |e: ParamError| e.under(ctx.at);
        let model = spec.model.resolve().map_err(|e| at(e.under("model")))?;
        let obstacles = if spec.obstacles.is_empty() { super::unicycle::zones(ctx.obstacles) } else { spec.obstacles.clone() };
        let base = TrackingLaw::from_specs(&spec.law, &obstacles, spec.neighbours.as_ref()).map_err(at)?;
        let law = MotionLaw::new(model, base, spec.gains).map_err(at)?;
        Ok(WmmMotionController {
            index: ctx.index,
            law,
            base_reference: spec.base_reference.point("base_reference").map_err(at)?,
            ee_reference: spec.ee_reference.point("ee_reference").map_err(at)?,
            neighbours: [Vector2::zeros(); MAX_NEIGHBOURS],
            publication: Publication::default(),
            last: None,
        })
    }

    /// The last law output, for records.
    pub fn last_output(&self) -> Option<&MotionOutput> {
        self.last.as_ref()
    }

    /// Every other agent's axle point, in agent order, from its published CM pose and heading
    /// with this agent's own `d` (a homogeneous collective); NaN where not heard or unhealthy.
    fn neighbour_axles(&mut self, obs: &Observation<'_>) -> usize {
        let d = self.law.model().d;
        let mut n = 0;
        for (j, p) in obs.neighbours.iter().enumerate() {
            if j == self.index || n == MAX_NEIGHBOURS {
                continue;
            }
            self.neighbours[n] = match p {
                Some(p) if p.healthy => Vector2::new(p.pose[0], p.pose[1]) - unit(p.pose[2]) * d,
                _ => Vector2::new(f64::NAN, f64::NAN),
            };
            n += 1;
        }
        n
    }
}

fn reference(path: &PointPath, t: f64) -> PointReference {
    let s = path.at(t);
    PointReference { position: s.position, velocity: s.velocity, acceleration: s.acceleration }
}

impl Controller for WmmMotionController {
    fn kind(&self) -> CommandKind {
        CommandKind::WmmTorques
    }

    fn step(&mut self, obs: &Observation<'_>) -> Option<Command> {
        let Sensing::Wmm(own) = obs.own else { return None };
        let n = self.neighbour_axles(obs);
        let base_reference = reference(&self.base_reference, obs.time);
        let ee_reference = reference(&self.ee_reference, obs.time);
        let out = self.law.step(&MotionInputs {
            t: obs.time,
            q: &own.q,
            zd: &own.zd,
            base_reference: &base_reference,
            ee_reference: &ee_reference,
            neighbours: &self.neighbours[..n],
        });
        // Published as cooperative.rs does: `pose` is the CM pose (x_c, y_c, φ), not the axle;
        // healthy even on a refused tick (a non-finite state publishes NaN, which the tracking law skips).
        let d = cohort_plant::wmm::motion(self.law.model(), &own.q, &own.zd);
        self.publication = Publication {
            tick: obs.tick,
            pose: [own.q[0], own.q[1], own.q[2]],
            velocity: d.base_cm.velocity(&own.zd).into(),
            ee: d.ee.position.into(),
            ee_velocity: d.ee.velocity(&own.zd).into(),
            healthy: true,
        };
        self.last = out;
        out.map(|o| Command::wmm(o.torque.into()))
    }

    fn publication(&self) -> Publication {
        self.publication
    }

    fn diagnostics(&self) -> Diagnostics {
        let mut d = Diagnostics::default();
        if let Some(o) = &self.last {
            let t = self.law.base_law().trace();
            d.push("v", o.base.v);
            d.push("omega", o.base.omega);
            d.push("e_theta", t.e_theta);
            d.push("base_error", o.base_error.norm());
            d.push("ee_error", o.ee_error.norm());
            d.push("sigma_min", o.sigma_min);
            d.push("detecting", if t.detecting { 1.0 } else { 0.0 });
            d.push("out_of_reach", if o.out_of_reach { 1.0 } else { 0.0 });
        }
        d
    }
}
