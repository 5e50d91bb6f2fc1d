//! Formations and leader–follower (thesis §5.4; docs/control.md, Formation and leader–follower):
//! a robot's reference is the formation's anchor (a reference point known in advance, or the
//! leader's published pose) plus its own offset turned with the formation heading; the tracking law then
//! tracks it, the other robots being moving obstacles. Each robot computes only its own slot:
//! decentralised.

use super::avoidance::{AvoidanceSpec, StaticObstacleSpec};
use super::law::{LawSpec, LawTrace, TrackingLaw};
use super::UnicycleCommand;
use crate::reference::{PathSpec, PosePath};
use cohort_plant::geometry::{cross, perp, rotation, wrap_angle};
use cohort_plant::params::{check_finite, ParamError};
use nalgebra::{Vector2, Vector3};
use serde::Deserialize;

/// Below this anchor speed, m/s, a tangent heading is undefined and the last one is held.
const TANGENT_MIN_SPEED: f64 = 1e-9;

/// Where the formation is: `anchor = "leader"`, or `[anchor.path]` with a reference.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum AnchorSpec {
    /// The leader's published pose `(x, y, φ)`, handed to every step; heading `φ`.
    Leader,
    /// A reference point known in advance, `x`, `y`, with heading `psi`, or the direction of the
    /// point's velocity when `tangent_heading` (then `psi` must be left out).
    Path {
        reference: PathSpec,
        #[serde(default)]
        tangent_heading: bool,
    },
}

/// Configuration of a [`FormationController`]; unknown keys rejected.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationConfig {
    /// With a `leader` anchor: the leader's agent index (its publications are the anchor).
    #[serde(default)]
    pub leader: Option<usize>,
    pub anchor: AnchorSpec,
    /// This robot's place in the formation frame (x ahead, y to the left of the heading), m.
    pub offset: [f64; 2],
    pub law: LawSpec,
    #[serde(default)]
    pub obstacles: Vec<StaticObstacleSpec>,
    /// The region around each other robot (the leader included); absent: no robot avoidance.
    #[serde(default)]
    pub neighbours: Option<AvoidanceSpec>,
}

#[derive(Debug, Clone)]
enum Anchor {
    Leader,
    Path { path: PosePath, tangent: bool },
}

/// The tracking law on a formation slot.
#[derive(Debug, Clone)]
pub struct FormationController {
    anchor: Anchor,
    offset: Vector2<f64>,
    law: TrackingLaw,
    /// The last leader pose heard and when (its velocity is differenced from it).
    leader: Option<(f64, Vector3<f64>)>,
    heading: f64,
}

/// The slot of a robot: `anchor + R(heading) offset`.
pub fn slot(anchor: Vector2<f64>, heading: f64, offset: Vector2<f64>) -> Vector2<f64> {
    anchor + rotation(heading) * offset
}

impl FormationController {
    pub fn new(config: &FormationConfig) -> Result<Self, ParamError> {
        let anchor = match &config.anchor {
            AnchorSpec::Leader => Anchor::Leader,
            AnchorSpec::Path { reference, tangent_heading } => {
                if *tangent_heading {
                    // Reuse the point check: it refuses a heading where the tangent is asked for.
                    reference.point("anchor.path.reference")?;
                }
                Anchor::Path { path: reference.pose("anchor.path.reference")?, tangent: *tangent_heading }
            }
        };
        check_finite("offset[0]", config.offset[0])?;
        check_finite("offset[1]", config.offset[1])?;
        let law = TrackingLaw::from_specs(&config.law, &config.obstacles, config.neighbours.as_ref())?;
        Ok(FormationController { anchor, offset: Vector2::new(config.offset[0], config.offset[1]), law, leader: None, heading: 0.0 })
    }

    /// One tick: own pose `(x, y, θ)` at `t`, the other robots' published positions (fixed
    /// order), and, with a leader anchor, the leader's pose as published (`None` when not heard
    /// this tick: the last one is held, still; never heard: the robot stands still).
    pub fn step(&mut self, t: f64, pose: Vector3<f64>, neighbours: &[Vector2<f64>], leader: Option<Vector3<f64>>) -> UnicycleCommand {
        let (anchor, anchor_velocity, heading, heading_rate) = match &self.anchor {
            Anchor::Leader => {
                let heard = leader.filter(|l| l.iter().all(|v| v.is_finite()));
                let (now, velocity, rate) = match (heard, self.leader) {
                    (Some(l), Some((t0, l0))) if t > t0 => {
                        let dt = t - t0;
                        (l, (l.xy() - l0.xy()) / dt, wrap_angle(l.z - l0.z) / dt)
                    }
                    (Some(l), _) => (l, Vector2::zeros(), 0.0),
                    (None, Some((_, l0))) => (l0, Vector2::zeros(), 0.0),
                    (None, None) => return UnicycleCommand::default(),
                };
                if heard.is_some() {
                    self.leader = Some((t, now));
                }
                (now.xy(), velocity, now.z, rate)
            }
            Anchor::Path { path, tangent } => {
                let s = path.at(t);
                let (heading, rate) = if !*tangent {
                    (s.position.z, s.velocity.z)
                } else {
                    let (v, a) = (s.velocity.xy(), s.acceleration.xy());
                    let speed2 = v.norm_squared();
                    if speed2 > TANGENT_MIN_SPEED * TANGENT_MIN_SPEED {
                        (v.y.atan2(v.x), cross(v, a) / speed2)
                    } else {
                        (self.heading, 0.0)
                    }
                };
                (s.position.xy(), s.velocity.xy(), heading, rate)
            }
        };
        self.heading = heading;
        let arm = rotation(heading) * self.offset;
        let reference = anchor + arm;
        let reference_velocity = anchor_velocity + perp(arm) * heading_rate;
        self.law.command(t, pose, reference, reference_velocity, neighbours)
    }

    pub fn offset(&self) -> Vector2<f64> {
        self.offset
    }

    /// The formation heading used at the last tick.
    pub fn heading(&self) -> f64 {
        self.heading
    }

    pub fn law(&self) -> &TrackingLaw {
        &self.law
    }

    /// The last tick's law values; `trace().reference` is the slot.
    pub fn trace(&self) -> &LawTrace {
        self.law.trace()
    }

    pub fn reset(&mut self) {
        self.law.reset();
        self.leader = None;
        self.heading = 0.0;
    }
}
