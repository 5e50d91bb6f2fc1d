//! One wheeled mobile manipulator (docs/model.md, One wheeled mobile manipulator): kinematics of
//! every body point, the nonholonomic velocity map `S(q)`, and the reduced dynamics
//! `H z̈ + h = τ + Jᵀ F − D ż`.

mod dynamics;
mod inverse;
mod kinematics;
mod odometry;

pub use dynamics::{dynamics, friction_torque, WmmDynamics};
pub use inverse::{arm_inverse_kinematics, Elbow};
pub use kinematics::{constraint_matrix, motion, positions, s_matrix, PointMotion, WmmMotion, WmmPoints};
pub use odometry::Odometry;

use nalgebra::{SVector, Vector4};

/// Full coordinates `q = [x_c, y_c, φ, θ_R, θ_L, θ_1, θ_2]`.
pub type Coords = SVector<f64, 7>;

/// The state of one WMM: configuration and independent velocities `ż = [θ̇_R, θ̇_L, θ̇_1, θ̇_2]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WmmState {
    pub q: Coords,
    pub zd: Vector4<f64>,
}

impl WmmState {
    /// A robot at rest with base pose `(x, y, φ)` and arm angles `(θ_1, θ_2)`, wheels at zero.
    pub fn at_rest(x: f64, y: f64, phi: f64, theta_1: f64, theta_2: f64) -> Self {
        WmmState { q: Coords::from([x, y, phi, 0.0, 0.0, theta_1, theta_2]), zd: Vector4::zeros() }
    }

    /// `true` when every coordinate and velocity is a finite number.
    pub fn is_finite(&self) -> bool {
        self.q.iter().chain(self.zd.iter()).all(|v| v.is_finite())
    }
}

/// Index of each coordinate in [`Coords`], so call sites read as names.
pub mod idx {
    pub const X: usize = 0;
    pub const Y: usize = 1;
    pub const PHI: usize = 2;
    pub const THETA_R: usize = 3;
    pub const THETA_L: usize = 4;
    pub const THETA_1: usize = 5;
    pub const THETA_2: usize = 6;
}
