//! The chapter 5 unicycle controllers (tracking with avoidance, formation / leader–follower)
//! as hosted controllers: neighbours come from their publications, obstacles from the
//! scenario when the controller's own table names none.

use super::BuildContext;
use crate::interface::{agent_mask, Command, CommandKind, Controller, Diagnostics, Observation, Publication, Sensing};
use crate::unicycle::avoidance::StaticObstacleSpec;
use crate::unicycle::law::MAX_NEIGHBOURS;
use crate::unicycle::{FormationConfig, FormationController, TrackingConfig, TrackingController};
use cohort_plant::obstacle::ObstacleZone;
use cohort_plant::params::ParamError;
use nalgebra::{Vector2, Vector3};

/// The mobile laws see at most [`MAX_NEIGHBOURS`] others (fixed capacity, no allocation): a
/// larger team is refused when it is built, never silently left unavoided.
pub(super) fn check_team(ctx: &BuildContext<'_>) -> Result<(), ParamError> {
    if ctx.agents > MAX_NEIGHBOURS + 1 {
        return Err(ParamError {
            field: ctx.at.to_string(),
            message: format!(
                "this controller avoids at most {MAX_NEIGHBOURS} neighbours; the scenario has {} agents (at most {})",
                ctx.agents,
                MAX_NEIGHBOURS + 1
            ),
        });
    }
    Ok(())
}

/// The scenario's obstacles as the avoidance law takes them (the mobile controllers' default).
pub(super) fn zones(obstacles: &[ObstacleZone]) -> Vec<StaticObstacleSpec> {
    obstacles
        .iter()
        .map(|o| StaticObstacleSpec {
            centre: o.centre,
            detection_radius: o.detection,
            avoidance_radius: o.avoidance,
            alpha: 1.0,
            beta: 1.0,
        })
        .collect()
}

/// Every other agent's published position, in agent order; NaN where not heard yet (the law
/// skips non-finite neighbours). Fixed capacity: no allocation.
fn neighbour_positions(obs: &Observation<'_>, me: usize, out: &mut [Vector2<f64>; MAX_NEIGHBOURS]) -> usize {
    let mut n = 0;
    for (j, p) in obs.neighbours.iter().enumerate() {
        if j == me || n == MAX_NEIGHBOURS {
            continue;
        }
        out[n] = match p {
            Some(p) if p.healthy => Vector2::new(p.pose[0], p.pose[1]),
            _ => Vector2::new(f64::NAN, f64::NAN),
        };
        n += 1;
    }
    n
}

/// `(v, ω)` clamped to the agent's limits: a velocity command beyond them is saturated here,
/// as the drives would, rather than refused.
fn saturated(v: f64, omega: f64, limits: &[f64; 4]) -> Command {
    Command::unicycle(v.clamp(-limits[0], limits[0]), omega.clamp(-limits[1], limits[1]))
}

fn own_pose(obs: &Observation<'_>) -> Option<Vector3<f64>> {
    match obs.own {
        Sensing::Unicycle(p) => Some(*p),
        _ => None,
    }
}

fn publish(tick: u64, pose: Vector3<f64>, last: &Publication, period: f64) -> Publication {
    let velocity = if last.tick + 1 == tick { [(pose.x - last.pose[0]) / period, (pose.y - last.pose[1]) / period] } else { [0.0; 2] };
    Publication { tick, pose: pose.into(), velocity, healthy: true, ..Publication::default() }
}

/// The tracking law on a path known in advance (S1–S3).
pub struct UnicycleTracking {
    index: usize,
    period: f64,
    law: TrackingController,
    neighbours: [Vector2<f64>; MAX_NEIGHBOURS],
    publication: Publication,
    last: [f64; 2],
    limits: [f64; 4],
}

impl UnicycleTracking {
    pub fn build(config: &TrackingConfig, ctx: &BuildContext<'_>) -> Result<Self, ParamError> {
        check_team(ctx)?;
        let mut config = config.clone();
        if config.obstacles.is_empty() {
            config.obstacles = zones(ctx.obstacles);
        }
        let law = TrackingController::new(&config).map_err(|e| e.under(ctx.at))?;
        Ok(UnicycleTracking {
            index: ctx.index,
            period: ctx.period,
            law,
            neighbours: [Vector2::zeros(); MAX_NEIGHBOURS],
            publication: Publication::default(),
            last: [0.0; 2],
            limits: ctx.limits,
        })
    }
}

impl Controller for UnicycleTracking {
    fn kind(&self) -> CommandKind {
        CommandKind::UnicycleVelocity
    }

    fn step(&mut self, obs: &Observation<'_>) -> Option<Command> {
        let pose = own_pose(obs)?;
        let n = neighbour_positions(obs, self.index, &mut self.neighbours);
        let c = self.law.step(obs.time, pose, &self.neighbours[..n]);
        self.publication = publish(obs.tick, pose, &self.publication, self.period);
        self.last = [c.v, c.omega];
        Some(saturated(c.v, c.omega, &self.limits))
    }

    fn publication(&self) -> Publication {
        self.publication
    }

    fn diagnostics(&self) -> Diagnostics {
        let mut d = Diagnostics::default();
        let t = self.law.trace();
        d.push("theta_d", t.theta_d);
        d.push("e_theta", t.e_theta);
        d.push("v", self.last[0]);
        d.push("omega", self.last[1]);
        d
    }
}

/// Formation / leader–follower (S4): the anchor is a path or the leader's publications.
pub struct UnicycleFormation {
    index: usize,
    period: f64,
    leader: Option<usize>,
    law: FormationController,
    neighbours: [Vector2<f64>; MAX_NEIGHBOURS],
    publication: Publication,
    limits: [f64; 4],
    /// The runtime holds the leader out this tick.
    leader_out: bool,
}

impl UnicycleFormation {
    pub fn build(config: &FormationConfig, ctx: &BuildContext<'_>) -> Result<Self, ParamError> {
        check_team(ctx)?;
        let mut config = config.clone();
        if config.obstacles.is_empty() {
            config.obstacles = zones(ctx.obstacles);
        }
        let is_leader_anchor = matches!(config.anchor, crate::unicycle::AnchorSpec::Leader);
        match (is_leader_anchor, config.leader) {
            (true, Some(l)) if l < ctx.agents && l != ctx.index => {}
            (true, _) => {
                return Err(ParamError {
                    field: format!("{}.leader", ctx.at),
                    message: "a leader anchor needs another agent's index".into(),
                })
            }
            (false, Some(_)) => {
                return Err(ParamError { field: format!("{}.leader", ctx.at), message: "only applies with anchor = \"leader\"".into() })
            }
            (false, None) => {}
        }
        let law = FormationController::new(&config).map_err(|e| e.under(ctx.at))?;
        Ok(UnicycleFormation {
            index: ctx.index,
            period: ctx.period,
            leader: config.leader,
            law,
            neighbours: [Vector2::zeros(); MAX_NEIGHBOURS],
            publication: Publication::default(),
            limits: ctx.limits,
            leader_out: false,
        })
    }
}

impl Controller for UnicycleFormation {
    fn kind(&self) -> CommandKind {
        CommandKind::UnicycleVelocity
    }

    fn step(&mut self, obs: &Observation<'_>) -> Option<Command> {
        let pose = own_pose(obs)?;
        let n = neighbour_positions(obs, self.index, &mut self.neighbours);
        // The leader's publication of the previous tick, only if it is fresh and the runtime
        // has it in; otherwise the law goes on without a leader, and the loss is reported.
        self.leader_out = self.leader.is_some_and(|l| obs.is_out(l));
        let leader = self
            .leader
            .filter(|_| !self.leader_out)
            .and_then(|l| obs.neighbours.get(l).copied().flatten())
            .filter(|p| p.healthy && p.tick + 1 >= obs.tick)
            .map(|p| Vector3::from(p.pose));
        let c = self.law.step(obs.time, pose, &self.neighbours[..n], leader);
        self.publication = publish(obs.tick, pose, &self.publication, self.period);
        Some(saturated(c.v, c.omega, &self.limits))
    }

    fn publication(&self) -> Publication {
        self.publication
    }

    fn lost_neighbours(&self) -> u64 {
        match self.leader {
            Some(l) if self.leader_out => agent_mask([l]),
            _ => 0,
        }
    }
}
