//! Arm inverse kinematics, used to build closed-chain initial configurations that already
//! satisfy the pins (the integrator then only has to keep them).

use super::{idx, Coords};
use crate::geometry::unit;
use crate::params::WmmParams;
use nalgebra::Vector2;

/// Which of the two elbow solutions to take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Elbow {
    /// `θ_2 > 0`: the elbow bends counter-clockwise.
    Positive,
    /// `θ_2 < 0`.
    Negative,
}

/// Arm angles `(θ_1, θ_2)` that put the EE of a robot with base pose `q[0..3]` at `target`,
/// or `None` when the target is out of reach.
pub fn arm_inverse_kinematics(p: &WmmParams, q: &Coords, target: Vector2<f64>, elbow: Elbow) -> Option<(f64, f64)> {
    let phi = q[idx::PHI];
    let shoulder = Vector2::new(q[idx::X], q[idx::Y]) + unit(phi) * p.l_a;
    let d = target - shoulder;
    let (l1, l2) = (p.links.l_1, p.links.l_2);
    let r2 = d.norm_squared();
    let cos2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
    if !(-1.0..=1.0).contains(&cos2) {
        return None;
    }
    let mut theta_2 = cos2.acos();
    if elbow == Elbow::Negative {
        theta_2 = -theta_2;
    }
    let abs_1 = d.y.atan2(d.x) - (l2 * theta_2.sin()).atan2(l1 + l2 * theta_2.cos());
    Some((abs_1 - phi, theta_2))
}
