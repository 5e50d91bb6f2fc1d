//! The cooperative payload-transport law of one agent (thesis §4.4 and §6.1.1; docs/control.md,
//! Payload motion law; Grasp description matrix and virtual linkage; Cooperative WMM law):
//! payload motion law → this agent's share by `G⁻¹` → EE impedance about its grasp-point
//! reference with that share as force set-point → base path following in the null space.

use super::operational::OperationalSpace;
use crate::payload::{AgentShare, PayloadEstimate, PayloadLaw, PoseReference};
use cohort_plant::geometry::{perp, rotation};
use cohort_plant::wmm::{dynamics, Coords};
use cohort_plant::WmmParams;
use nalgebra::{Vector2, Vector3, Vector4};

/// A point reference with its first two derivatives (the base path).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PointReference {
    pub position: Vector2<f64>,
    pub velocity: Vector2<f64>,
    pub acceleration: Vector2<f64>,
}

/// Gains of the EE impedance and the base task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CooperativeGains {
    /// Target EE stiffness `K̄`, N/m (about the grasp-point reference).
    pub ee_stiffness: f64,
    /// Target EE damping `B̄`, N·s/m.
    pub ee_damping: f64,
    /// Target EE mass `M̄`, kg; `None` keeps the robot's own `Λ`, so no force feedback is needed.
    pub ee_mass: Option<f64>,
    /// Base (shoulder point) stiffness, N/m, and damping, N·s/m, acting in the null space.
    pub base_stiffness: f64,
    pub base_damping: f64,
}

/// Everything one tick's law needs, already evaluated.
#[derive(Debug, Clone, Copy)]
pub struct CooperativeInputs<'a> {
    pub q: &'a Coords,
    pub zd: &'a Vector4<f64>,
    /// The wrist force (payload on EE), world frame; used only with a target `M̄`.
    pub measured_force: Vector2<f64>,
    pub payload: &'a PayloadEstimate,
    pub payload_reference: &'a PoseReference,
    pub base_reference: &'a PointReference,
}

/// What the law decided this tick, for records and plots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CooperativeOutput {
    pub torque: Vector4<f64>,
    /// `f_i^d`: the force this agent means to apply to the payload, world frame.
    pub desired_force: Vector2<f64>,
    /// The resultant wrench `F_o^d` the agent computed for the whole collective.
    pub payload_wrench: Vector3<f64>,
    /// EE error from its grasp-point reference, m.
    pub ee_error: Vector2<f64>,
    /// Shoulder-point error from the base reference, m.
    pub base_error: Vector2<f64>,
}

/// One agent's cooperative controller core: its model, its share and its gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CooperativeLaw {
    pub model: WmmParams,
    pub payload_law: PayloadLaw,
    /// This agent's grasp point, payload frame.
    pub grasp: Vector2<f64>,
    pub share: AgentShare,
    pub gains: CooperativeGains,
}

impl CooperativeLaw {
    /// `None` only where the robot's EE has lost mobility (singular `J H⁻¹ Jᵀ`).
    pub fn step(&self, x: &CooperativeInputs<'_>) -> Option<CooperativeOutput> {
        let d = dynamics(&self.model, x.q, x.zd);
        let os = OperationalSpace::new(&d)?;
        let est = x.payload;
        let r = x.payload_reference;

        // 1. Payload law (4.44) and this agent's share (4.42), in the payload frame.
        let demand = self.payload_law.demand(r, &est.pose, &est.velocity);
        let rot = rotation(est.pose.z);
        let f_lin = rot.transpose() * Vector2::new(demand.wrench.x, demand.wrench.y);
        let f_local = self.share.force(&Vector3::new(f_lin.x, f_lin.y, demand.wrench.z));
        let desired_force = rot * f_local;

        // 2. Commanded grasp-point acceleration from the commanded payload acceleration.
        let lever = rot * self.grasp;
        let psi_dot = est.velocity.z;
        let a = demand.acceleration;
        let grasp_acc = Vector2::new(a.x, a.y) + perp(lever) * a.z - lever * (psi_dot * psi_dot);

        // 3. EE impedance about the reference grasp point, force set-point F_d = −f_i^d.
        let lever_ref = rotation(r.pose.z) * self.grasp;
        let ee_ref = Vector2::new(r.pose.x, r.pose.y) + lever_ref;
        let ee_ref_vel = Vector2::new(r.velocity.x, r.velocity.y) + perp(lever_ref) * r.velocity.z;
        let e = d.ee - ee_ref;
        let ed = d.ee_velocity - ee_ref_vel;
        let g = &self.gains;
        let spring = e * g.ee_stiffness + ed * g.ee_damping;
        let f_set = -desired_force;
        let task_force = match g.ee_mass {
            // M̄ = Λ: Λ ẍ = Λ ẍ* + F − F_d − B̄ė − K̄e needs no force measurement.
            None => os.lambda * (grasp_acc - d.jdot_zd) + os.bias - f_set - spring,
            // General target mass: the measured force shapes the apparent inertia (thesis (3.13)).
            Some(m) => {
                let acc = grasp_acc + (x.measured_force - f_set - spring) / m;
                os.lambda * (acc - d.jdot_zd) + os.bias - x.measured_force
            }
        };

        // 4. Base path following of the shoulder point, projected into the null space.
        let sh = &d.motion.shoulder;
        let base_error = x.base_reference.position - sh.position;
        let base_rate_error = x.base_reference.velocity - sh.velocity(x.zd);
        let base_force = base_error * g.base_stiffness + base_rate_error * g.base_damping;
        let null_torque = sh.jacobian.transpose() * base_force;

        Some(CooperativeOutput {
            torque: os.torque(&d, &task_force, &null_torque),
            desired_force,
            payload_wrench: demand.wrench,
            ee_error: e,
            base_error,
        })
    }
}
