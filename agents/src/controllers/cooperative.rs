//! The cooperative payload-transport controller as hosted by the runtime (thesis §4.4, §6.1):
//! configuration, the payload estimate from its own and its neighbours' pins, loss and return
//! of a neighbour by the runtime's word (S11) and the law of [`crate::wmm::cooperative`].

use super::BuildContext;
use crate::interface::{agent_mask, Command, CommandKind, Controller, Diagnostics, Halt, Observation, Publication, Sensing};
use crate::payload::{estimate, AgentShare, GraspMatrix, PayloadLaw, PinMeasurement, PoseReference};
use crate::reference::{PathSpec, PointPath, PosePath};
use crate::wmm::cooperative::{CooperativeGains, CooperativeInputs, CooperativeLaw, CooperativeOutput, PointReference};
use cohort_plant::geometry::rotation;
use cohort_plant::params::{check_non_negative, ParamError, WmmParamsSpec};
use cohort_plant::wmm::dynamics;
use nalgebra::{Matrix2x3, Vector2};
use serde::Deserialize;

/// `[agents.controller]` with `kind = "cooperative"`. Gains are documented in each scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CooperativeSpec {
    /// Desired payload pose `x_o^d(t)` (x, y, psi).
    pub payload_reference: PathSpec,
    /// Desired shoulder-point path of this robot's base.
    pub base_reference: PathSpec,
    /// The agent's estimate of the payload mass and inertia (default: the true values).
    #[serde(default)]
    pub mass_estimate: Option<f64>,
    #[serde(default)]
    pub inertia_estimate: Option<f64>,
    /// Payload law gains `K_op` (1/s²) and `K_ov` (1/s) for x, y, psi.
    pub kp: [f64; 3],
    pub kv: [f64; 3],
    /// EE impedance `K̄` (N/m), `B̄` (N·s/m) and optional target mass `M̄` (kg).
    pub ee_stiffness: f64,
    pub ee_damping: f64,
    #[serde(default)]
    pub ee_mass: Option<f64>,
    /// Base path following in the null space, N/m and N·s/m.
    pub base_stiffness: f64,
    pub base_damping: f64,
    /// Internal-force set-point of every virtual link, N (tension positive).
    #[serde(default)]
    pub internal_force: f64,
    /// The robot model the agent believes in (default: docs/model.md's default robot).
    #[serde(default)]
    pub model: WmmParamsSpec,
}

/// The payload's pose (x, y, ψ) needs at least two grasp points.
const PINS_FOR_A_POSE: usize = 2;

/// The hosted controller: fixed configuration plus the membership it currently believes in.
pub struct CooperativeController {
    index: usize,
    period: f64,
    grasp: Vec<Vector2<f64>>,
    internal_force: f64,
    law: CooperativeLaw,
    payload_reference: PosePath,
    base_reference: PointPath,
    /// `alive[j]`: agent j takes part (in by the runtime's word, and healthy).
    alive: Vec<bool>,
    /// Set when too few partners are left in to carry on.
    halt: Option<Halt>,
    /// Scratch for the pin fit, sized once.
    pins: Vec<PinMeasurement>,
    last: Option<CooperativeOutput>,
    publication: Publication,
}

impl CooperativeController {
    pub fn build(spec: &CooperativeSpec, ctx: &BuildContext<'_>) -> Result<Self, ParamError> {
        let f = |name: &str| format!("{}.{name}", ctx.at);
        let payload =
            ctx.payload.ok_or_else(|| ParamError { field: f("kind"), message: "a cooperative controller needs a payload".into() })?;
        let mass = spec.mass_estimate.unwrap_or(payload.mass);
        let inertia = spec.inertia_estimate.unwrap_or(payload.inertia);
        cohort_plant::params::check_mass(&f("mass_estimate"), mass)?;
        cohort_plant::params::check_inertia(&f("inertia_estimate"), inertia)?;
        for k in 0..3 {
            check_non_negative(&format!("{}[{k}]", f("kp")), spec.kp[k])?;
            check_non_negative(&format!("{}[{k}]", f("kv")), spec.kv[k])?;
        }
        check_non_negative(&f("ee_stiffness"), spec.ee_stiffness)?;
        check_non_negative(&f("ee_damping"), spec.ee_damping)?;
        if let Some(m) = spec.ee_mass {
            cohort_plant::params::check_mass(&f("ee_mass"), m)?;
        }
        check_non_negative(&f("base_stiffness"), spec.base_stiffness)?;
        check_non_negative(&f("base_damping"), spec.base_damping)?;
        cohort_plant::params::check_finite(&f("internal_force"), spec.internal_force)?;
        let model = spec.model.resolve().map_err(|e| e.under(&f("model")))?;
        let grasp = payload.grasp.clone();
        let matrix = GraspMatrix::new(&grasp).map_err(|e| ParamError { field: "plant.payload".into(), message: e.to_string() })?;
        let internal = vec![spec.internal_force; matrix.links().len()];
        let law = CooperativeLaw {
            model,
            payload_law: PayloadLaw::new(mass, inertia, spec.kp, spec.kv),
            grasp: grasp[ctx.index],
            share: matrix.share(ctx.index, &internal),
            gains: CooperativeGains {
                ee_stiffness: spec.ee_stiffness,
                ee_damping: spec.ee_damping,
                ee_mass: spec.ee_mass,
                base_stiffness: spec.base_stiffness,
                base_damping: spec.base_damping,
            },
        };
        Ok(CooperativeController {
            index: ctx.index,
            period: ctx.period,
            pins: Vec::with_capacity(grasp.len()),
            alive: vec![true; grasp.len()],
            grasp,
            internal_force: spec.internal_force,
            law,
            payload_reference: spec.payload_reference.pose(&f("payload_reference"))?,
            base_reference: spec.base_reference.point(&f("base_reference"))?,
            halt: None,
            last: None,
            publication: Publication::default(),
        })
    }

    /// Recomputes this agent's share for the agents still taking part (a membership change,
    /// not the steady state: this allocates once).
    fn redistribute(&mut self) {
        let members: Vec<usize> = (0..self.grasp.len()).filter(|&j| self.alive[j]).collect();
        let points: Vec<Vector2<f64>> = members.iter().map(|&j| self.grasp[j]).collect();
        let me = members.iter().position(|&j| j == self.index).expect("an agent never drops itself");
        self.law.share = match GraspMatrix::new(&points) {
            Ok(m) => m.share(me, &vec![self.internal_force; m.links().len()]),
            // Alone (or with collinear partners): carry the whole resultant force, no moment.
            Err(_) => AgentShare { resultant: Matrix2x3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0), internal: Vector2::zeros() },
        };
    }

    /// The last law output, for records.
    pub fn last_output(&self) -> Option<&CooperativeOutput> {
        self.last.as_ref()
    }
}

impl Controller for CooperativeController {
    fn kind(&self) -> CommandKind {
        CommandKind::WmmTorques
    }

    fn step(&mut self, obs: &Observation<'_>) -> Option<Command> {
        self.halt = None;
        let Sensing::Wmm(own) = obs.own else { return None };
        // Membership by the runtime's word: a neighbour it holds out (faulted, dead, late past
        // its hold budget), or one that says it is unhealthy, is dropped; one back in returns.
        let mut changed = false;
        for j in 0..self.grasp.len() {
            if j == self.index {
                continue;
            }
            let healthy = obs.neighbours.get(j).copied().flatten().is_none_or(|p| p.healthy);
            let member = !obs.is_out(j) && healthy;
            if member != self.alive[j] {
                self.alive[j] = member;
                changed = true;
            }
        }
        if changed {
            self.redistribute();
        }

        let d = dynamics(&self.law.model, &own.q, &own.zd);
        let members = self.alive.iter().filter(|&&a| a).count();
        if members < PINS_FOR_A_POSE {
            // For good when even those out for lateness coming back would not be enough.
            let could_return = (0..self.grasp.len()).filter(|&j| j == self.index || !obs.is_faulted(j)).count();
            self.halt = Some(if could_return < PINS_FOR_A_POSE { Halt::TooFewPartners } else { Halt::PartnersOut });
        }
        self.publication = Publication {
            tick: obs.tick,
            pose: [own.q[0], own.q[1], own.q[2]],
            velocity: d.motion.base_cm.velocity(&own.zd).into(),
            ee: d.ee.into(),
            ee_velocity: d.ee_velocity.into(),
            // A pausing agent is healthy: its partners must keep counting on it.
            healthy: self.halt.is_none_or(|h| !h.latches()),
        };
        if self.halt.is_some() {
            return None;
        }
        let r = self.payload_reference.at(obs.time);
        self.pins.clear();
        for j in 0..self.grasp.len() {
            if j == self.index {
                self.pins.push(PinMeasurement { grasp: self.grasp[j], position: d.ee, velocity: d.ee_velocity });
            } else if self.alive[j] {
                let pin = match obs.neighbours.get(j).copied().flatten() {
                    Some(p) => {
                        // Published one tick ago: bring it forward to now with its own velocity.
                        let age = obs.tick.saturating_sub(p.tick) as f64 * self.period;
                        let v = Vector2::from(p.ee_velocity);
                        PinMeasurement { grasp: self.grasp[j], position: Vector2::from(p.ee) + v * age, velocity: v }
                    }
                    // Not heard from yet (the first tick): where the plan says its pin is.
                    None => {
                        let rot = rotation(r.position.z);
                        let lever = rot * self.grasp[j];
                        PinMeasurement {
                            grasp: self.grasp[j],
                            position: Vector2::new(r.position.x, r.position.y) + lever,
                            velocity: Vector2::new(r.velocity.x, r.velocity.y) + cohort_plant::geometry::perp(lever) * r.velocity.z,
                        }
                    }
                };
                self.pins.push(pin);
            }
        }
        let est = estimate(&self.pins)?;
        let payload_reference = PoseReference { pose: r.position, velocity: r.velocity, acceleration: r.acceleration };
        let b = self.base_reference.at(obs.time);
        let base_reference = PointReference { position: b.position, velocity: b.velocity, acceleration: b.acceleration };
        let out = self.law.step(&CooperativeInputs {
            q: &own.q,
            zd: &own.zd,
            measured_force: own.pin_force_world,
            payload: &est,
            payload_reference: &payload_reference,
            base_reference: &base_reference,
        })?;
        self.last = Some(out);
        Some(Command::wmm(out.torque.into()))
    }

    fn publication(&self) -> Publication {
        self.publication
    }

    fn halted(&self) -> Option<Halt> {
        self.halt
    }

    fn lost_neighbours(&self) -> u64 {
        agent_mask((0..self.alive.len()).filter(|&j| !self.alive[j]))
    }

    fn diagnostics(&self) -> Diagnostics {
        let mut d = Diagnostics::default();
        if let Some(o) = &self.last {
            d.push("desired_force_x", o.desired_force.x);
            d.push("desired_force_y", o.desired_force.y);
            d.push("ee_error", o.ee_error.norm());
            d.push("base_error", o.base_error.norm());
        }
        d
    }
}
