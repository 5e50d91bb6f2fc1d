//! The payload's pose and velocity from the pin positions the agents know: each agent's own EE
//! and what its neighbours publish (thesis §4.4: "sensed by individual modules with the joint
//! sensors"). A least-squares rigid fit, exact when the measurements are.

use nalgebra::{Vector2, Vector3};

/// One grasp point's measurement: where its EE is, how fast it moves, and the point's
/// coordinates in the payload frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinMeasurement {
    pub grasp: Vector2<f64>,
    pub position: Vector2<f64>,
    pub velocity: Vector2<f64>,
}

/// Pose `(x, y, ψ)` and velocity `(ẋ, ẏ, ψ̇)` of the payload CM.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadEstimate {
    pub pose: Vector3<f64>,
    pub velocity: Vector3<f64>,
}

/// Fits the rigid motion that best maps the grasp points onto the measured pins (2-D
/// Procrustes for the pose, least squares for the twist). Needs two distinct points.
pub fn estimate(pins: &[PinMeasurement]) -> Option<PayloadEstimate> {
    let n = pins.len();
    if n < 2 {
        return None;
    }
    let inv_n = 1.0 / n as f64;
    let a_bar = pins.iter().map(|p| p.grasp).sum::<Vector2<f64>>() * inv_n;
    let p_bar = pins.iter().map(|p| p.position).sum::<Vector2<f64>>() * inv_n;
    let v_bar = pins.iter().map(|p| p.velocity).sum::<Vector2<f64>>() * inv_n;
    let (mut s_dot, mut s_cross) = (0.0, 0.0);
    for p in pins {
        let a = p.grasp - a_bar;
        let q = p.position - p_bar;
        s_dot += a.dot(&q);
        s_cross += a.x * q.y - a.y * q.x;
    }
    if s_dot == 0.0 && s_cross == 0.0 {
        return None;
    }
    let psi = s_cross.atan2(s_dot);
    let rot = cohort_plant::geometry::rotation(psi);
    let origin = p_bar - rot * a_bar;
    // Twist: ṗ_j = v + ω (R a_j)^⊥; ω from the spread about the centroid.
    let (mut num, mut den) = (0.0, 0.0);
    for p in pins {
        let r = rot * (p.grasp - a_bar);
        let dv = p.velocity - v_bar;
        num += r.x * dv.y - r.y * dv.x;
        den += r.norm_squared();
    }
    if den == 0.0 {
        return None;
    }
    let omega = num / den;
    let lever = rot * a_bar;
    let v = v_bar - Vector2::new(-lever.y, lever.x) * omega;
    Some(PayloadEstimate { pose: Vector3::new(origin.x, origin.y, psi), velocity: Vector3::new(v.x, v.y, omega) })
}
