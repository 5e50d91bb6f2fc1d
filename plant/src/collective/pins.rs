//! The pin-constraint solve of the closed chain in O(N) (docs/model.md, How the pin forces are
//! solved).
//!
//! Each agent contributes `z̈_i = a_i + Y_i F_i` (with `Y_i = H_i⁻¹ J_iᵀ`), the payload
//! `M_o ẍ_o = w − Σ G_iᵀ F_i`, and each pin asks `J_i z̈_i − G_i ẍ_o = r_i`. Eliminating the
//! forces, `F_i = A_i⁻¹ (G_i ẍ_o + c_i)` with `A_i = J_i Y_i` and `c_i = r_i − J_i a_i`, leaves
//! one 3×3 system for the payload: `(M_o + Σ G_iᵀ A_i⁻¹ G_i) ẍ_o = w − Σ G_iᵀ A_i⁻¹ c_i`.
//! That is the Schur complement "block diagonal plus rank 3", solved without the dense KKT.
//! The same solve, with other right-hand sides, projects positions and velocities onto the pins.

use crate::geometry::perp;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix4x2, Vector2, Vector3};

/// One agent's share of the pin system, refreshed at every evaluation.
#[derive(Debug, Clone, Copy, Default)]
pub struct PinRow {
    /// `H⁻¹ Jᵀ`: how a pin force moves the agent's accelerations.
    pub y: Matrix4x2<f64>,
    /// `(J H⁻¹ Jᵀ)⁻¹`: the EE's apparent mass (inverse mobility) at the pin.
    pub a_inv: Matrix2<f64>,
    /// `G_i = [I₂ | (R a_i)^⊥]`: payload velocity → velocity of grasp point i.
    pub g: Matrix2x3<f64>,
    /// The right-hand side `c_i` of the current solve.
    pub c: Vector2<f64>,
    /// The solved pin force on the EE (world frame); an impulse or displacement multiplier
    /// in the projection solves.
    pub force: Vector2<f64>,
}

impl PinRow {
    /// `G_i` for a grasp lever `R(ψ) a_i` (world frame).
    pub fn grasp_map(lever: Vector2<f64>) -> Matrix2x3<f64> {
        let l = perp(lever);
        Matrix2x3::new(1.0, 0.0, l.x, 0.0, 1.0, l.y)
    }
}

/// Solves the pin system for the payload unknown and every row's force.
/// `payload_mass` is `diag(m_o, m_o, I_o)`; `wrench` the external wrench on the payload.
/// Returns `None` when the payload system is singular (it never is for valid parameters).
pub fn solve(rows: &mut [PinRow], payload_mass: &Matrix3<f64>, wrench: &Vector3<f64>) -> Option<Vector3<f64>> {
    let mut k = *payload_mass;
    let mut rhs = *wrench;
    for row in rows.iter() {
        let gt_ainv = row.g.transpose() * row.a_inv;
        k += gt_ainv * row.g;
        rhs -= gt_ainv * row.c;
    }
    let x = k.cholesky()?.solve(&rhs);
    for row in rows.iter_mut() {
        row.force = row.a_inv * (row.g * x + row.c);
    }
    Some(x)
}
