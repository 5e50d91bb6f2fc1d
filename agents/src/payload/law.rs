//! The payload motion law (thesis (4.44); docs/control.md, Payload motion law): the wrench all
//! agents together must apply so the payload follows its reference, computed by every agent from
//! its own estimate.

use cohort_plant::geometry::wrap_angle;
use nalgebra::{Matrix3, Vector3};

/// Desired payload pose `(x, y, ψ)` with its first two derivatives at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseReference {
    pub pose: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
}

/// Gains and the agent's *estimate* of the payload inertia.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadLaw {
    /// `M̂_o = diag(m̂, m̂, Î)`.
    pub mass: Matrix3<f64>,
    /// `K_op`, 1/s², per coordinate.
    pub kp: Vector3<f64>,
    /// `K_ov`, 1/s, per coordinate.
    pub kv: Vector3<f64>,
}

/// The law's output: the commanded payload acceleration and the wrench that realises it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadDemand {
    /// `ẍ_o^d + K_ov ė + K_op e`, world frame.
    pub acceleration: Vector3<f64>,
    /// `F_o^d = M̂_o · acceleration`, world frame (force, moment).
    pub wrench: Vector3<f64>,
}

impl PayloadLaw {
    pub fn new(mass: f64, inertia: f64, kp: [f64; 3], kv: [f64; 3]) -> Self {
        PayloadLaw { mass: Matrix3::from_diagonal(&Vector3::new(mass, mass, inertia)), kp: kp.into(), kv: kv.into() }
    }

    /// `F_o^d = M̂_o (ẍ_d + K_ov (ẋ_d − ẋ) + K_op (x_d − x))`; the planar, gravity-free `C_o` is 0.
    pub fn demand(&self, reference: &PoseReference, pose: &Vector3<f64>, velocity: &Vector3<f64>) -> PayloadDemand {
        let mut e = reference.pose - pose;
        e.z = wrap_angle(e.z);
        let ed = reference.velocity - velocity;
        let acceleration = reference.acceleration + self.kv.component_mul(&ed) + self.kp.component_mul(&e);
        PayloadDemand { acceleration, wrench: self.mass * acceleration }
    }
}
