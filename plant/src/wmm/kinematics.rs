//! Forward kinematics of a WMM at position and velocity level.
//!
//! Every body point is `p = C + Σ offsets`, each offset rotating with a rate that is a constant
//! linear map of `ż`. So each point has a velocity Jacobian `J_p` (2×4) with `ṗ = J_p ż` and a
//! velocity-product acceleration `J̇_p ż` (the acceleration when `z̈ = 0`); `H` and `h` are
//! built from these, one rigid body at a time.

use super::{idx, Coords};
use crate::geometry::{perp, unit};
use crate::params::WmmParams;
use nalgebra::{Matrix2x4, RowVector4, SMatrix, Vector2, Vector4};

/// Position, velocity Jacobian and velocity-product acceleration of one body point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMotion {
    pub position: Vector2<f64>,
    /// `∂ṗ/∂ż`: world velocity of the point per unit independent velocity.
    pub jacobian: Matrix2x4<f64>,
    /// `J̇_p ż`: the point's acceleration when `z̈ = 0`.
    pub bias_acceleration: Vector2<f64>,
}

impl PointMotion {
    /// The point's world velocity for independent velocities `zd`.
    pub fn velocity(&self, zd: &Vector4<f64>) -> Vector2<f64> {
        self.jacobian * zd
    }

    /// A point fixed to a body rotating at rate `g·ż`, offset by `offset` from this point.
    #[inline]
    fn offset(&self, offset: Vector2<f64>, g: &RowVector4<f64>, rate: f64) -> PointMotion {
        PointMotion {
            position: self.position + offset,
            jacobian: self.jacobian + perp(offset) * g,
            bias_acceleration: self.bias_acceleration - offset * (rate * rate),
        }
    }
}

/// Motion of every body point of one WMM, plus the body rotation rates as maps of `ż`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WmmMotion {
    pub base_cm: PointMotion,
    pub axle: PointMotion,
    pub wheel_right: PointMotion,
    pub wheel_left: PointMotion,
    /// The shoulder joint, the look-ahead point `P_a` the base path follower steers.
    pub shoulder: PointMotion,
    pub link1_cm: PointMotion,
    pub elbow: PointMotion,
    pub link2_cm: PointMotion,
    pub ee: PointMotion,
    /// `φ̇ = g_base · ż`.
    pub g_base: RowVector4<f64>,
    /// Absolute rate of link 1, `φ̇ + θ̇_1 = g_link1 · ż`.
    pub g_link1: RowVector4<f64>,
    /// Absolute rate of link 2, `φ̇ + θ̇_1 + θ̇_2 = g_link2 · ż`.
    pub g_link2: RowVector4<f64>,
}

/// Computes every point's motion at `(q, ż)`; allocation-free, three `sin_cos` calls.
pub fn motion(p: &WmmParams, q: &Coords, zd: &Vector4<f64>) -> WmmMotion {
    let c = p.r / (2.0 * p.b);
    let g_v = RowVector4::new(p.r / 2.0, p.r / 2.0, 0.0, 0.0);
    let g_base = RowVector4::new(c, -c, 0.0, 0.0);
    let g_link1 = g_base + RowVector4::new(0.0, 0.0, 1.0, 0.0);
    let g_link2 = g_link1 + RowVector4::new(0.0, 0.0, 0.0, 1.0);
    let v = (g_v * zd)[0];
    let w = (g_base * zd)[0];
    let w1 = (g_link1 * zd)[0];
    let w2 = (g_link2 * zd)[0];

    let phi = q[idx::PHI];
    let a1 = phi + q[idx::THETA_1];
    let a2 = a1 + q[idx::THETA_2];
    let u0 = unit(phi);
    let n0 = perp(u0);
    let u1 = unit(a1);
    let u2 = unit(a2);

    // The CM moves as the axle (forward speed v along u0) plus the lever d·u0 turning at φ̇.
    let base_cm = PointMotion {
        position: Vector2::new(q[idx::X], q[idx::Y]),
        jacobian: u0 * g_v + (n0 * p.d) * g_base,
        bias_acceleration: n0 * (w * v) - u0 * (p.d * w * w),
    };
    let axle = base_cm.offset(-u0 * p.d, &g_base, w);
    let wheel_right = axle.offset(-n0 * p.b, &g_base, w);
    let wheel_left = axle.offset(n0 * p.b, &g_base, w);
    let shoulder = base_cm.offset(u0 * p.l_a, &g_base, w);
    let l = &p.links;
    let link1_cm = shoulder.offset(u1 * l.l_c1, &g_link1, w1);
    let elbow = shoulder.offset(u1 * l.l_1, &g_link1, w1);
    let link2_cm = elbow.offset(u2 * l.l_c2, &g_link2, w2);
    let ee = elbow.offset(u2 * l.l_2, &g_link2, w2);
    WmmMotion { base_cm, axle, wheel_right, wheel_left, shoulder, link1_cm, elbow, link2_cm, ee, g_base, g_link1, g_link2 }
}

/// Positions of the named points of one WMM (forward kinematics only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WmmPoints {
    pub base_cm: Vector2<f64>,
    pub axle: Vector2<f64>,
    pub wheel_right: Vector2<f64>,
    pub wheel_left: Vector2<f64>,
    pub shoulder: Vector2<f64>,
    pub link1_cm: Vector2<f64>,
    pub elbow: Vector2<f64>,
    pub link2_cm: Vector2<f64>,
    pub ee: Vector2<f64>,
}

/// Forward kinematics of every point (docs/model.md, Geometry), without velocities.
pub fn positions(p: &WmmParams, q: &Coords) -> WmmPoints {
    let phi = q[idx::PHI];
    let a1 = phi + q[idx::THETA_1];
    let a2 = a1 + q[idx::THETA_2];
    let u0 = unit(phi);
    let n0 = perp(u0);
    let base_cm = Vector2::new(q[idx::X], q[idx::Y]);
    let axle = base_cm - u0 * p.d;
    let shoulder = base_cm + u0 * p.l_a;
    let l = &p.links;
    let elbow = shoulder + unit(a1) * l.l_1;
    WmmPoints {
        base_cm,
        axle,
        wheel_right: axle - n0 * p.b,
        wheel_left: axle + n0 * p.b,
        shoulder,
        link1_cm: shoulder + unit(a1) * l.l_c1,
        elbow,
        link2_cm: elbow + unit(a2) * l.l_c2,
        ee: elbow + unit(a2) * l.l_2,
    }
}

/// `S(q)` (7×4) with `q̇ = S ż`: thesis (4.11) for the base rows, identity for the rest.
pub fn s_matrix(p: &WmmParams, q: &Coords) -> SMatrix<f64, 7, 4> {
    let c = p.r / (2.0 * p.b);
    let (s, co) = q[idx::PHI].sin_cos();
    let mut m = SMatrix::<f64, 7, 4>::zeros();
    m[(0, 0)] = c * (p.b * co - p.d * s);
    m[(0, 1)] = c * (p.b * co + p.d * s);
    m[(1, 0)] = c * (p.b * s + p.d * co);
    m[(1, 1)] = c * (p.b * s - p.d * co);
    m[(2, 0)] = c;
    m[(2, 1)] = -c;
    for k in 0..4 {
        m[(3 + k, k)] = 1.0;
    }
    m
}

/// The Pfaffian constraints `A(q) q̇ = 0` (thesis (4.10), widened to the arm's columns):
/// no lateral slip of the axle, and rolling without slip of each wheel.
pub fn constraint_matrix(p: &WmmParams, q: &Coords) -> SMatrix<f64, 3, 7> {
    let (s, c) = q[idx::PHI].sin_cos();
    SMatrix::<f64, 3, 7>::from_row_slice(&[
        -s, c, -p.d, 0.0, 0.0, 0.0, 0.0, //
        -c, -s, -p.b, p.r, 0.0, 0.0, 0.0, //
        -c, -s, p.b, 0.0, p.r, 0.0, 0.0,
    ])
}
