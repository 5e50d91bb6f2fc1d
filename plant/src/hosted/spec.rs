//! The plant's part of a scenario file: which physical system, its payload, wall and noise,
//! and each robot's true parameters and initial state. Unknown keys are rejected by serde;
//! every value is checked when the plant is built, and errors name the field.

use crate::collective::{Collective, CollectiveConfig, CollectiveState, PayloadParams, PayloadState, DEFAULT_SUBSTEPS};
use crate::params::{check_finite, check_inertia, check_length, check_mass, check_positive, ArmParamsSpec, ParamError, WmmParamsSpec};
use crate::sensors::NoiseConfig;
use crate::unicycle::{Unicycle, UnicycleLimits, UnicyclePose};
use crate::wall::WallSpec;
use crate::wmm::{self, Coords, WmmState};
use nalgebra::{Vector2, Vector3, Vector4};
use serde::Deserialize;

use super::model::PlantModel;
use super::CommandKind;

/// Which physical system a scenario simulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    /// WMMs, free or pinned to one payload.
    Collective,
    /// Kinematic unicycles.
    Unicycles,
    /// One fixed-base 2R arm, optionally against a wall.
    Arm,
}

impl PlantKind {
    /// How many values one robot's sensing has ([`super::Sensing::values`]).
    pub fn sensing_len(self) -> usize {
        match self {
            PlantKind::Collective => 15,
            PlantKind::Arm => 6,
            PlantKind::Unicycles => 3,
        }
    }

    /// The command kind every agent of such a plant must send.
    pub fn command_kind(self) -> CommandKind {
        match self {
            PlantKind::Collective => CommandKind::WmmTorques,
            PlantKind::Unicycles => CommandKind::UnicycleVelocity,
            PlantKind::Arm => CommandKind::ArmTorques,
        }
    }
}

/// Which arm inverse-kinematics branch closes a robot's pin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Elbow {
    Positive,
    Negative,
}

/// The most integration steps a control period may take: beyond it a period's physics would
/// outlast any real-time budget (and a huge count would hang the plant).
pub const MAX_SUBSTEPS: usize = 1000;

/// `[plant]`: the shared physical world.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    pub kind: PlantKind,
    /// Integration substeps per control period (default: the model's).
    #[serde(default)]
    pub substeps: Option<usize>,
    #[serde(default)]
    pub payload: Option<PayloadSpec>,
    #[serde(default)]
    pub wall: Option<WallSpec>,
    #[serde(default)]
    pub noise: NoiseConfig,
}

/// `[plant.payload]`: mass, shape (bar, disc or explicit grasp points) and initial pose.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadSpec {
    pub mass: f64,
    /// Inertia about the CM; default from the shape (bar `m l²/12`, disc `m r²/2`).
    #[serde(default)]
    pub inertia: Option<f64>,
    /// A bar of this length along the payload's y axis, held at both ends (two robots).
    #[serde(default)]
    pub bar: Option<f64>,
    /// A disc of this radius held at N points evenly spaced on its rim.
    #[serde(default)]
    pub disc: Option<f64>,
    /// Angle of the first rim grasp point, rad.
    #[serde(default)]
    pub disc_start: f64,
    /// Explicit grasp points in the payload frame, one per robot.
    #[serde(default)]
    pub grasp: Option<Vec<[f64; 2]>>,
    /// Initial pose `[x, y, ψ]`.
    pub pose: [f64; 3],
    #[serde(default)]
    pub velocity: [f64; 3],
}

impl PayloadSpec {
    /// The payload's parameters for `n` robots.
    pub fn params(&self, n: usize) -> Result<PayloadParams, ParamError> {
        check_mass("plant.payload.mass", self.mass)?;
        let shapes = usize::from(self.bar.is_some()) + usize::from(self.disc.is_some()) + usize::from(self.grasp.is_some());
        if shapes != 1 {
            return Err(ParamError { field: "plant.payload".into(), message: "give exactly one of `bar`, `disc` or `grasp`".into() });
        }
        let mut p = if let Some(l) = self.bar {
            check_length("plant.payload.bar", l)?;
            if n != 2 {
                return Err(ParamError { field: "plant.payload.bar".into(), message: format!("a bar is held by 2 robots, got {n}") });
            }
            PayloadParams::bar(self.mass, l)
        } else if let Some(r) = self.disc {
            check_length("plant.payload.disc", r)?;
            check_finite("plant.payload.disc_start", self.disc_start)?;
            PayloadParams::disc(self.mass, r, n, self.disc_start)
        } else {
            let g = self.grasp.as_ref().expect("counted above");
            let inertia = self
                .inertia
                .ok_or_else(|| ParamError { field: "plant.payload.inertia".into(), message: "needed with explicit grasp points".into() })?;
            PayloadParams { mass: self.mass, inertia, grasp: g.iter().map(|a| Vector2::new(a[0], a[1])).collect() }
        };
        if let Some(i) = self.inertia {
            check_inertia("plant.payload.inertia", i)?;
            p.inertia = i;
        }
        for (k, v) in self.pose.iter().chain(self.velocity.iter()).enumerate() {
            check_finite(&format!("plant.payload.{}", if k < 3 { "pose" } else { "velocity" }), *v)?;
        }
        Ok(p)
    }
}

/// `[agents.robot]`: one robot's true parameters and initial state. Which keys apply depends
/// on the plant kind; keys that do not apply are errors, so a mistyped case fails loudly.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// WMM: base pose `[x_c, y_c, φ]`.
    #[serde(default)]
    pub base: Option<[f64; 3]>,
    /// WMM: arm angles `[θ_1, θ_2]` (free robots), or solved from the grasp with `elbow`.
    #[serde(default)]
    pub arm: Option<[f64; 2]>,
    #[serde(default)]
    pub elbow: Option<Elbow>,
    /// WMM: initial `ż`.
    #[serde(default)]
    pub zd: Option<[f64; 4]>,
    /// WMM: parameters that differ from docs/model.md's default robot.
    #[serde(default)]
    pub params: Option<WmmParamsSpec>,
    /// Unicycle: pose `[x, y, φ]`.
    #[serde(default)]
    pub pose: Option<[f64; 3]>,
    /// Unicycle: speed limits.
    #[serde(default)]
    pub v_max: Option<f64>,
    #[serde(default)]
    pub omega_max: Option<f64>,
    /// Fixed-base arm: shoulder position `[x, y]`, joint angles and rates.
    #[serde(default)]
    pub shoulder: Option<[f64; 2]>,
    #[serde(default)]
    pub q: Option<[f64; 2]>,
    #[serde(default)]
    pub qd: Option<[f64; 2]>,
    #[serde(default)]
    pub arm_params: Option<ArmParamsSpec>,
}

/// Fixed-base arm state, resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSpec {
    pub shoulder: Vector2<f64>,
    pub q: Vector2<f64>,
    pub qd: Vector2<f64>,
}

fn required<T: Copy>(v: Option<T>, field: String) -> Result<T, ParamError> {
    v.ok_or(ParamError { field, message: "is required for this plant kind".into() })
}

fn finite_all(field: &str, values: &[f64]) -> Result<(), ParamError> {
    values.iter().try_for_each(|v| check_finite(field, *v))
}

impl RobotSpec {
    fn reject_keys(&self, at: &str, keys: &[(&str, bool)]) -> Result<(), ParamError> {
        match keys.iter().find(|(_, present)| *present) {
            Some((key, _)) => Err(ParamError { field: format!("{at}.{key}"), message: "does not apply to this plant kind".into() }),
            None => Ok(()),
        }
    }
}

impl PlantSpec {
    /// Builds the plant for `robots` (one per agent, in agent order); `at(i)` names robot `i`'s
    /// table in errors (e.g. `agents[1].robot`).
    pub fn build(&self, robots: &[RobotSpec], period: f64, at: &dyn Fn(usize) -> String) -> Result<PlantModel, ParamError> {
        check_positive("period", period)?;
        self.noise.validate().map_err(|e| e.under("plant"))?;
        if robots.is_empty() {
            return Err(ParamError { field: "agents".into(), message: "needs at least one agent".into() });
        }
        if self.kind != PlantKind::Collective && self.payload.is_some() {
            return Err(ParamError { field: "plant.payload".into(), message: "only a collective carries a payload".into() });
        }
        if self.kind != PlantKind::Arm && self.wall.is_some() {
            return Err(ParamError { field: "plant.wall".into(), message: "only the arm plant has a wall".into() });
        }
        if let Some(n) = self.substeps.filter(|n| !(1..=MAX_SUBSTEPS).contains(n)) {
            return Err(ParamError {
                field: "plant.substeps".into(),
                message: format!("must be from 1 to {MAX_SUBSTEPS} integration steps a period, got {n}"),
            });
        }
        match self.kind {
            PlantKind::Collective => self.build_collective(robots, period, at),
            PlantKind::Unicycles => {
                let mut v = Vec::with_capacity(robots.len());
                for (i, r) in robots.iter().enumerate() {
                    let a = at(i);
                    r.reject_keys(
                        &a,
                        &[
                            ("base", r.base.is_some()),
                            ("arm", r.arm.is_some()),
                            ("shoulder", r.shoulder.is_some()),
                            ("q", r.q.is_some()),
                            ("params", r.params.is_some()),
                        ],
                    )?;
                    let p = required(r.pose, format!("{a}.pose"))?;
                    let pose = UnicyclePose::new(p[0], p[1], p[2]);
                    pose.validate().map_err(|e| e.under(&format!("{a}.pose")))?;
                    let limits = UnicycleLimits::new(r.v_max, r.omega_max).map_err(|e| e.under(&a))?;
                    v.push(Unicycle::new(pose, limits).map_err(|e| e.under(&a))?);
                }
                Ok(PlantModel::unicycles(v, period))
            }
            PlantKind::Arm => {
                if robots.len() != 1 {
                    return Err(ParamError {
                        field: "agents".into(),
                        message: format!("the arm plant has one agent, got {}", robots.len()),
                    });
                }
                let r = &robots[0];
                let a = at(0);
                r.reject_keys(&a, &[("base", r.base.is_some()), ("pose", r.pose.is_some()), ("params", r.params.is_some())])?;
                let params = r.arm_params.clone().unwrap_or_default().resolve().map_err(|e| e.under(&format!("{a}.arm_params")))?;
                let shoulder = required(r.shoulder, format!("{a}.shoulder"))?;
                let q = required(r.q, format!("{a}.q"))?;
                let qd = r.qd.unwrap_or([0.0; 2]);
                finite_all(&format!("{a}.shoulder"), &shoulder)?;
                let wall = match &self.wall {
                    Some(w) => Some(w.resolve().map_err(|e| e.under("plant.wall"))?),
                    None => None,
                };
                let mut arm = crate::arm2r::Arm2r::new(params, Vector2::from(shoulder), Vector2::from(q), Vector2::from(qd))
                    .map_err(|e| e.under(&a))?
                    .with_wall(wall);
                if let Some(s) = self.substeps {
                    arm = arm.with_substeps(s).map_err(|e| ParamError { field: "plant.substeps".into(), ..e })?;
                }
                Ok(PlantModel::arm(arm, period))
            }
        }
    }

    fn build_collective(&self, robots: &[RobotSpec], period: f64, at: &dyn Fn(usize) -> String) -> Result<PlantModel, ParamError> {
        let n = robots.len();
        let payload = self.payload.as_ref().map(|p| p.params(n)).transpose()?;
        let mut agents = Vec::with_capacity(n);
        let mut states = Vec::with_capacity(n);
        let payload_state =
            self.payload.as_ref().map(|p| PayloadState { pose: Vector3::from(p.pose), velocity: Vector3::from(p.velocity) });
        for (i, r) in robots.iter().enumerate() {
            let a = at(i);
            r.reject_keys(
                &a,
                &[("pose", r.pose.is_some()), ("v_max", r.v_max.is_some()), ("shoulder", r.shoulder.is_some()), ("q", r.q.is_some())],
            )?;
            let params = r.params.clone().unwrap_or_default().resolve().map_err(|e| e.under(&format!("{a}.params")))?;
            let base = required(r.base, format!("{a}.base"))?;
            finite_all(&format!("{a}.base"), &base)?;
            let mut q = Coords::from([base[0], base[1], base[2], 0.0, 0.0, 0.0, 0.0]);
            match (r.arm, r.elbow, &payload, &payload_state) {
                (Some(arm), None, _, _) => {
                    finite_all(&format!("{a}.arm"), &arm)?;
                    q[5] = arm[0];
                    q[6] = arm[1];
                }
                (None, Some(elbow), Some(pl), Some(ps)) => {
                    let e = if elbow == Elbow::Positive { wmm::Elbow::Positive } else { wmm::Elbow::Negative };
                    let (t1, t2) = wmm::arm_inverse_kinematics(&params, &q, ps.point(&pl.grasp[i]), e).ok_or_else(|| ParamError {
                        field: format!("{a}.base"),
                        message: "the grasp point is out of the arm's reach from this base pose".into(),
                    })?;
                    q[5] = t1;
                    q[6] = t2;
                }
                (None, Some(_), _, _) => {
                    return Err(ParamError { field: format!("{a}.elbow"), message: "solves the arm onto a payload; there is none".into() })
                }
                _ => return Err(ParamError { field: format!("{a}.arm"), message: "give exactly one of `arm` or `elbow`".into() }),
            }
            let zd = r.zd.unwrap_or([0.0; 4]);
            finite_all(&format!("{a}.zd"), &zd)?;
            agents.push(params);
            states.push(WmmState { q, zd: Vector4::from(zd) });
        }
        let config = CollectiveConfig { agents, payload, period, substeps: self.substeps.unwrap_or(DEFAULT_SUBSTEPS) };
        let mut state = CollectiveState::free(states);
        state.payload = payload_state;
        let c = Collective::new(config, state).map_err(|e| ParamError { field: "plant".into(), message: e.to_string() })?;
        Ok(PlantModel::collective(c))
    }
}
