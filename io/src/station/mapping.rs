//! Joint and sensor-frame conventions between a robot's model and its devices: a drive turns
//! the motor, a gear and a mounting sign sit between it and the joint, and the wrist sensor
//! measures in its own frame, turned with link 2.

use nalgebra::{Rotation2, Vector2};

/// Joint `q = sign · θ_motor / gear + offset`; motor torque `τ_m = sign · τ_joint / gear`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMap {
    /// +1 or −1.
    pub sign: f64,
    /// Motor revolutions per joint revolution (1 for direct drive).
    pub gear: f64,
    /// Joint angle at motor angle zero, rad.
    pub offset: f64,
}

impl Default for JointMap {
    fn default() -> Self {
        JointMap { sign: 1.0, gear: 1.0, offset: 0.0 }
    }
}

impl JointMap {
    /// Joint angle and rate from the motor's.
    pub fn joint(&self, motor_rad: f64, motor_rad_s: f64) -> (f64, f64) {
        (self.sign * motor_rad / self.gear + self.offset, self.sign * motor_rad_s / self.gear)
    }
    /// Motor angle and rate from the joint's (what a simulated encoder reads).
    pub fn motor(&self, joint_rad: f64, joint_rad_s: f64) -> (f64, f64) {
        (self.sign * (joint_rad - self.offset) * self.gear, self.sign * joint_rad_s * self.gear)
    }
    /// Motor torque for a joint torque.
    pub fn motor_torque(&self, joint_nm: f64) -> f64 {
        self.sign * joint_nm / self.gear
    }
    /// Joint torque of a motor torque.
    pub fn joint_torque(&self, motor_nm: f64) -> f64 {
        self.sign * motor_nm * self.gear
    }
}

/// The wrist sensor's x–y axes are link 2's turned by `angle` (planar robots).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorMount {
    pub angle: f64,
}

impl SensorMount {
    /// World-frame force from the sensor's reading, with link 2 at absolute angle `q1 + q2`.
    pub fn to_world(&self, link2_angle: f64, sensor: Vector2<f64>) -> Vector2<f64> {
        Rotation2::new(link2_angle + self.angle) * sensor
    }
    /// What the sensor reads for a world-frame force (a simulated sensor's view).
    pub fn to_sensor(&self, link2_angle: f64, world: Vector2<f64>) -> Vector2<f64> {
        Rotation2::new(link2_angle + self.angle).inverse() * world
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_and_motor_are_inverse() {
        let m = JointMap { sign: -1.0, gear: 50.0, offset: 0.3 };
        let (th, w) = m.motor(1.1, -0.4);
        let (q, qd) = m.joint(th, w);
        assert!((q - 1.1).abs() < 1e-12 && (qd + 0.4).abs() < 1e-12);
        assert!((m.joint_torque(m.motor_torque(7.5)) - 7.5).abs() < 1e-12);
        // Power is the same on both sides of the gear.
        let (tau, qd) = (7.5, 0.8);
        let (_, wm) = m.motor(0.0, qd);
        assert!((m.motor_torque(tau) * wm - tau * qd).abs() < 1e-12);
    }

    #[test]
    fn sensor_frame_round_trips_and_rotates_with_link_2() {
        let s = SensorMount { angle: 0.25 };
        let f = Vector2::new(-10.0, 0.5);
        let back = s.to_world(-0.3, s.to_sensor(-0.3, f));
        assert!((back - f).norm() < 1e-12);
        // Link 2 along +y, sensor aligned with it: a push along world −x reads along sensor +y.
        let z = SensorMount::default();
        let r = z.to_sensor(std::f64::consts::FRAC_PI_2, Vector2::new(-1.0, 0.0));
        assert!((r - Vector2::new(0.0, 1.0)).norm() < 1e-12);
    }
}
