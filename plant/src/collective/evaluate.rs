//! One evaluation of the collective's equations of motion at a state: accelerations of every
//! robot and the payload, and the pin forces, solved together (docs/model.md, Dynamics; How the
//! pin forces are solved).

use super::config::{CollectiveConfig, PayloadState};
use super::pins::{self, PinRow};
use super::PlantFault;
use crate::geometry::rotation;
use crate::wmm::{dynamics, friction_torque, WmmState};
use nalgebra::{Matrix2x4, Matrix3, SVector, Vector2, Vector3, Vector4};

/// Time derivative of one robot's integrated state.
#[derive(Debug, Clone, Copy, Default)]
pub struct AgentRate {
    pub qd: SVector<f64, 7>,
    pub zdd: Vector4<f64>,
    /// Actuator power `τ·ż`, W.
    pub actuator_power: f64,
    /// Friction dissipation `żᵀ D ż`, W.
    pub friction_power: f64,
}

/// Time derivative of the payload state.
#[derive(Debug, Clone, Copy, Default)]
pub struct PayloadRate {
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
}

/// Per-agent working memory of one evaluation, kept for reports and projections.
#[derive(Debug, Clone, Copy, Default)]
pub struct AgentScratch {
    pub jacobian: Matrix2x4<f64>,
    pub ee: Vector2<f64>,
    pub ee_velocity: Vector2<f64>,
    /// `R(ψ) a_i`, the grasp lever in the world frame.
    pub lever: Vector2<f64>,
    /// Absolute angle of link 2, for the wrist-frame force.
    pub link2_angle: f64,
    pub kinetic_energy: f64,
}

/// `diag(m_o, m_o, I_o)`.
pub fn payload_mass(config: &CollectiveConfig) -> Matrix3<f64> {
    match &config.payload {
        Some(p) => Matrix3::from_diagonal(&Vector3::new(p.mass, p.mass, p.inertia)),
        None => Matrix3::zeros(),
    }
}

/// Evaluates accelerations and pin forces at `(agents, payload)` under `torques`, writing the
/// rates into `rates` and the solve into `scratch`. Allocation-free.
pub fn evaluate(
    config: &CollectiveConfig,
    agents: &[WmmState],
    payload: Option<&PayloadState>,
    torques: &[Vector4<f64>],
    scratch: &mut [AgentScratch],
    pins: &mut [PinRow],
    rates: &mut [AgentRate],
) -> Result<Option<PayloadRate>, PlantFault> {
    let psi = payload.map_or(0.0, |p| p.pose.z);
    let psi_dot = payload.map_or(0.0, |p| p.velocity.z);
    let rot = rotation(psi);
    for (i, ((s, pin), st)) in scratch.iter_mut().zip(pins.iter_mut()).zip(agents).enumerate() {
        let p = &config.agents[i];
        let dy = dynamics(p, &st.q, &st.zd);
        let chol = dy.mass.cholesky().ok_or(PlantFault::SingularMass { agent: i })?;
        let d_zd = friction_torque(p, &st.zd);
        let a_free = chol.solve(&(torques[i] - dy.bias - d_zd));
        let rate = &mut rates[i];
        rate.zdd = a_free;
        rate.qd = qdot(&dy.motion, &st.zd);
        rate.actuator_power = torques[i].dot(&st.zd);
        rate.friction_power = d_zd.dot(&st.zd);
        s.jacobian = dy.jacobian;
        s.ee = dy.ee;
        s.ee_velocity = dy.ee_velocity;
        s.link2_angle = st.q[2] + st.q[5] + st.q[6];
        s.kinetic_energy = dy.kinetic_energy;
        pin.force = Vector2::zeros();
        if let Some(pl) = &config.payload {
            let lever = rot * pl.grasp[i];
            let y = chol.solve(&dy.jacobian.transpose());
            let a = dy.jacobian * y;
            s.lever = lever;
            pin.y = y;
            pin.a_inv = a.try_inverse().ok_or(PlantFault::SingularPin { agent: i })?;
            pin.g = PinRow::grasp_map(lever);
            // Grasp-point acceleration with ẍ_o = 0 is −ψ̇² R a_i; what the free robot's EE does
            // on its own (J a + J̇ż) must be made up by the pin force.
            pin.c = -lever * (psi_dot * psi_dot) - dy.jdot_zd - dy.jacobian * a_free;
        }
    }
    let Some(payload) = payload else { return Ok(None) };
    let mass = payload_mass(config);
    let acc = pins::solve(pins, &mass, &Vector3::zeros()).ok_or(PlantFault::SingularPayload)?;
    for (pin, rate) in pins.iter().zip(rates.iter_mut()) {
        rate.zdd += pin.y * pin.force;
    }
    Ok(Some(PayloadRate { velocity: payload.velocity, acceleration: acc }))
}

/// `q̇ = S ż`, read off the motion already computed (base CM velocity and heading rate).
fn qdot(m: &crate::wmm::WmmMotion, zd: &Vector4<f64>) -> SVector<f64, 7> {
    let v = m.base_cm.velocity(zd);
    let w = (m.g_base * zd)[0];
    SVector::<f64, 7>::from([v.x, v.y, w, zd[0], zd[1], zd[2], zd[3]])
}
