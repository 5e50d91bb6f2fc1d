//! Operational-space quantities of one WMM (thesis §2.1; docs/control.md, Cooperative WMM law):
//! the EE's apparent mass `Λ = (J H⁻¹ Jᵀ)⁻¹`, the dynamically consistent inverse
//! `J̄ = H⁻¹ Jᵀ Λ`, and the null-space projector `Nᵀ = I − Jᵀ J̄ᵀ` through which the base task
//! acts without disturbing the EE.

use cohort_plant::wmm::WmmDynamics;
use nalgebra::{Matrix2, Matrix4, Matrix4x2, Vector2, Vector4};

/// Task/null-space decomposition at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperationalSpace {
    /// `Λ`, the EE's apparent mass, kg.
    pub lambda: Matrix2<f64>,
    /// `J̄ = H⁻¹ Jᵀ Λ`.
    pub jbar: Matrix4x2<f64>,
    /// `Nᵀ = I − Jᵀ J̄ᵀ`: torques that cause no EE acceleration.
    pub null_projector: Matrix4<f64>,
    /// `J̄ᵀ h`: the EE-space share of the Coriolis/centrifugal terms.
    pub bias: Vector2<f64>,
}

impl OperationalSpace {
    /// Builds the decomposition; `None` where `H` or `J H⁻¹ Jᵀ` is singular (EE immobile).
    pub fn new(d: &WmmDynamics) -> Option<Self> {
        let chol = d.mass.cholesky()?;
        let h_inv_jt = chol.solve(&d.jacobian.transpose());
        let lambda = (d.jacobian * h_inv_jt).try_inverse()?;
        let jbar = h_inv_jt * lambda;
        let null_projector = Matrix4::identity() - d.jacobian.transpose() * jbar.transpose();
        Some(OperationalSpace { lambda, jbar, null_projector, bias: jbar.transpose() * d.bias })
    }

    /// `τ = Jᵀ F_task + Nᵀ τ_0` (thesis (2.12)).
    pub fn torque(&self, d: &WmmDynamics, task_force: &Vector2<f64>, null_torque: &Vector4<f64>) -> Vector4<f64> {
        d.jacobian.transpose() * task_force + self.null_projector * null_torque
    }
}
