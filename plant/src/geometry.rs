//! Planar geometry helpers shared by every model: unit vectors, perpendiculars, rotations.

use nalgebra::{Matrix2, Vector2};

/// Unit vector at angle `a`: `u(a) = (cos a, sin a)` (docs/model.md, Frames, symbols and signs).
#[inline]
pub fn unit(a: f64) -> Vector2<f64> {
    let (s, c) = a.sin_cos();
    Vector2::new(c, s)
}

/// The vector turned by +90°: `v^⊥ = (−v_y, v_x)`, so `d/dt u(a) = ȧ · u(a)^⊥`.
#[inline]
pub fn perp(v: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-v.y, v.x)
}

/// Planar cross product `a × b = a_x b_y − a_y b_x` (the z component).
#[inline]
pub fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Rotation matrix `R(a)`.
#[inline]
pub fn rotation(a: f64) -> Matrix2<f64> {
    let (s, c) = a.sin_cos();
    Matrix2::new(c, -s, s, c)
}

/// Wraps an angle to `(−π, π]`.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut w = a % two_pi;
    if w <= -std::f64::consts::PI {
        w += two_pi;
    } else if w > std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn perp_of_unit_is_derivative_direction() {
        let a = 0.7;
        let h = 1e-6;
        let fd = (unit(a + h) - unit(a - h)) / (2.0 * h);
        assert!((fd - perp(unit(a))).norm() < 1e-9);
    }

    #[test]
    fn wrap_stays_in_half_open_interval() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5 + 4.0 * PI) - 0.5).abs() < 1e-12);
        assert!((wrap_angle(-0.5 - 6.0 * PI) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn cross_matches_rotation_sense() {
        assert_eq!(cross(Vector2::x(), Vector2::y()), 1.0);
        let r = rotation(PI / 2.0) * Vector2::x();
        assert!((r - Vector2::y()).norm() < 1e-15);
    }
}
