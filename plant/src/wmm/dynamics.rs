//! Reduced dynamics of one WMM: `H(q) z̈ + h(q, ż) = τ + J(q)ᵀ F − D ż` (docs/model.md,
//! Dynamics).
//!
//! Built body by body from [`WmmMotion`]: `H = Σ m J_pᵀ J_p + Σ I g_bᵀ g_b` and
//! `h = Σ m J_pᵀ (J̇_p ż)`. The rotational rates are constant maps of `ż`, so rotation adds
//! nothing to `h`; this equals `Sᵀ(M Ṡ ż + c)` without forming the 7×7 `M`.

use super::kinematics::{motion, PointMotion, WmmMotion};
use super::Coords;
use crate::params::WmmParams;
use nalgebra::{Matrix2x4, Matrix4, RowVector4, Vector2, Vector4};

/// Everything a step or a controller needs about one WMM at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WmmDynamics {
    /// `H(q)`, the reduced mass matrix (symmetric positive definite).
    pub mass: Matrix4<f64>,
    /// `h(q, ż)`, Coriolis and centrifugal terms in reduced coordinates.
    pub bias: Vector4<f64>,
    /// `J(q)`: EE velocity per unit `ż` (2×4).
    pub jacobian: Matrix2x4<f64>,
    /// `J̇ ż`: EE acceleration when `z̈ = 0`.
    pub jdot_zd: Vector2<f64>,
    /// EE position.
    pub ee: Vector2<f64>,
    /// EE velocity `J ż`.
    pub ee_velocity: Vector2<f64>,
    /// `½ żᵀ H ż`.
    pub kinetic_energy: f64,
    /// The point motions these were built from, for callers that need other points.
    pub motion: WmmMotion,
}

#[inline]
fn add_translation(h_mat: &mut Matrix4<f64>, h_vec: &mut Vector4<f64>, m: f64, pm: &PointMotion) {
    let jt = pm.jacobian.transpose();
    *h_mat += (jt * pm.jacobian) * m;
    *h_vec += (jt * pm.bias_acceleration) * m;
}

#[inline]
fn add_rotation(h_mat: &mut Matrix4<f64>, inertia: f64, g: &RowVector4<f64>) {
    *h_mat += (g.transpose() * g) * inertia;
}

/// Computes `H`, `h`, `J`, `J̇ż` and the kinetic energy at `(q, ż)`; allocation-free.
pub fn dynamics(p: &WmmParams, q: &Coords, zd: &Vector4<f64>) -> WmmDynamics {
    let mo = motion(p, q, zd);
    let mut h_mat = Matrix4::<f64>::zeros();
    let mut h_vec = Vector4::<f64>::zeros();
    let l = &p.links;
    add_translation(&mut h_mat, &mut h_vec, p.m_b, &mo.base_cm);
    add_translation(&mut h_mat, &mut h_vec, p.m_w, &mo.wheel_right);
    add_translation(&mut h_mat, &mut h_vec, p.m_w, &mo.wheel_left);
    add_translation(&mut h_mat, &mut h_vec, l.m_1, &mo.link1_cm);
    add_translation(&mut h_mat, &mut h_vec, l.m_2, &mo.link2_cm);
    // Base and both wheels yaw with φ̇; each wheel also spins about its axle.
    add_rotation(&mut h_mat, p.i_b + 2.0 * p.i_wd, &mo.g_base);
    h_mat[(0, 0)] += p.i_w;
    h_mat[(1, 1)] += p.i_w;
    add_rotation(&mut h_mat, l.i_1, &mo.g_link1);
    add_rotation(&mut h_mat, l.i_2, &mo.g_link2);
    // Symmetrise away rounding so Cholesky and tests see an exactly symmetric matrix.
    let h_mat = (h_mat + h_mat.transpose()) * 0.5;
    let ee_velocity = mo.ee.velocity(zd);
    WmmDynamics {
        mass: h_mat,
        bias: h_vec,
        jacobian: mo.ee.jacobian,
        jdot_zd: mo.ee.bias_acceleration,
        ee: mo.ee.position,
        ee_velocity,
        kinetic_energy: 0.5 * zd.dot(&(h_mat * zd)),
        motion: mo,
    }
}

/// Viscous friction torque `D ż` for the diagonal `D` of the parameters.
pub fn friction_torque(p: &WmmParams, zd: &Vector4<f64>) -> Vector4<f64> {
    Vector4::new(p.friction[0] * zd[0], p.friction[1] * zd[1], p.friction[2] * zd[2], p.friction[3] * zd[3])
}
