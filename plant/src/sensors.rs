//! What the plant publishes per agent (docs/model.md, Sensors and noise): encoder and
//! localisation readings, the wrist force in world and link-2 frames, the wall contact force;
//! each optionally with seeded Gaussian noise, so a noisy run is still reproducible bit for bit.

use crate::geometry::rotation;
use crate::params::{check_non_negative, ParamError};
use crate::wmm::{Coords, WmmState};
use nalgebra::{Vector2, Vector3, Vector4};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use serde::Deserialize;

/// Standard deviations of the sensor noise; zero means an exact reading.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Base position `x, y`, m.
    pub position: f64,
    /// Every angle (heading, wheel and joint angles), rad.
    pub angle: f64,
    /// Every joint or wheel rate, rad/s (and unicycle speeds, m/s).
    pub velocity: f64,
    /// Each force component, N.
    pub force: f64,
    /// Seed of the noise streams; each agent draws from its own stream.
    pub seed: u64,
}

impl NoiseConfig {
    /// Checks every standard deviation; the first bad one is returned with its name.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_non_negative("noise.position", self.position)?;
        check_non_negative("noise.angle", self.angle)?;
        check_non_negative("noise.velocity", self.velocity)?;
        check_non_negative("noise.force", self.force)
    }

    pub fn is_exact(&self) -> bool {
        self.position == 0.0 && self.angle == 0.0 && self.velocity == 0.0 && self.force == 0.0
    }
}

/// One WMM's sensor readings at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WmmObservation {
    pub q: Coords,
    pub zd: Vector4<f64>,
    /// Force the payload applies to the EE, world frame, N.
    pub pin_force_world: Vector2<f64>,
    /// The same force in the link-2 frame: what the wrist F/T sensor reads, N.
    pub pin_force_link2: Vector2<f64>,
}

/// The fixed-base arm's readings: joint angles and rates, and the wall contact force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmObservation {
    pub q: Vector2<f64>,
    pub qd: Vector2<f64>,
    pub contact_force: Vector2<f64>,
}

/// One agent's sensors: the noise model and its private random stream.
#[derive(Debug, Clone)]
pub struct Sensors {
    noise: NoiseConfig,
    rng: Pcg64Mcg,
}

impl Sensors {
    /// Agent `agent`'s sensors; streams of different agents are independent.
    pub fn new(noise: NoiseConfig, agent: usize) -> Self {
        let stream = noise.seed ^ (agent as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        Sensors { noise, rng: Pcg64Mcg::seed_from_u64(stream) }
    }

    #[inline]
    fn noisy(&mut self, value: f64, std: f64) -> f64 {
        if std == 0.0 {
            value
        } else {
            let n: f64 = self.rng.sample(StandardNormal);
            value + std * n
        }
    }

    /// A WMM reading. Force noise is added in the sensor's own (link-2) frame and the world
    /// reading is that noisy force rotated by the true link angle, as on the real robot.
    pub fn observe_wmm(&mut self, state: &WmmState, pin_force_world: Vector2<f64>) -> WmmObservation {
        let n = self.noise;
        let mut q = state.q;
        q[0] = self.noisy(q[0], n.position);
        q[1] = self.noisy(q[1], n.position);
        for k in 2..7 {
            q[k] = self.noisy(q[k], n.angle);
        }
        let mut zd = state.zd;
        for k in 0..4 {
            zd[k] = self.noisy(zd[k], n.velocity);
        }
        let link2 = rotation(state.q[2] + state.q[5] + state.q[6]);
        let f_local = link2.transpose() * pin_force_world;
        let f_local = Vector2::new(self.noisy(f_local.x, n.force), self.noisy(f_local.y, n.force));
        WmmObservation { q, zd, pin_force_world: link2 * f_local, pin_force_link2: f_local }
    }

    /// A fixed-base arm reading with the contact force (world frame).
    pub fn observe_arm(&mut self, q: Vector2<f64>, qd: Vector2<f64>, contact_force: Vector2<f64>) -> ArmObservation {
        let n = self.noise;
        ArmObservation {
            q: Vector2::new(self.noisy(q.x, n.angle), self.noisy(q.y, n.angle)),
            qd: Vector2::new(self.noisy(qd.x, n.velocity), self.noisy(qd.y, n.velocity)),
            contact_force: Vector2::new(self.noisy(contact_force.x, n.force), self.noisy(contact_force.y, n.force)),
        }
    }

    /// A unicycle pose reading `(x, y, φ)`.
    pub fn observe_pose(&mut self, pose: Vector3<f64>) -> Vector3<f64> {
        let n = self.noise;
        Vector3::new(self.noisy(pose.x, n.position), self.noisy(pose.y, n.position), self.noisy(pose.z, n.angle))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> WmmState {
        let mut s = WmmState::at_rest(0.5, -0.3, 0.4, 0.7, -1.2);
        s.zd = Vector4::new(1.0, -2.0, 0.5, 0.25);
        s
    }

    #[test]
    fn exact_sensors_read_the_truth_and_rotate_the_force() {
        let mut s = Sensors::new(NoiseConfig::default(), 0);
        let f = Vector2::new(3.0, -4.0);
        let o = s.observe_wmm(&state(), f);
        assert_eq!(o.q, state().q);
        assert_eq!(o.zd, state().zd);
        assert!((o.pin_force_world - f).norm() < 1e-14);
        assert!((o.pin_force_link2.norm() - 5.0).abs() < 1e-14);
        // Link 2 points along φ+θ1+θ2 = −0.1 rad; in its frame the force turns by +0.1 rad.
        let expect = rotation(0.1) * f;
        assert!((o.pin_force_link2 - expect).norm() < 1e-14);
    }

    #[test]
    fn noise_is_seeded_per_agent_and_has_the_configured_spread() {
        let noise = NoiseConfig { position: 0.01, angle: 0.0, velocity: 0.0, force: 0.5, seed: 42 };
        let draw = |agent| {
            let mut s = Sensors::new(noise, agent);
            (0..4000).map(|_| s.observe_wmm(&state(), Vector2::zeros())).collect::<Vec<_>>()
        };
        let a = draw(0);
        assert_eq!(a, draw(0), "same seed and agent must reproduce exactly");
        assert_ne!(a[0].q, draw(1)[0].q, "agents must have independent streams");
        let xs: Vec<f64> = a.iter().map(|o| o.q[0] - 0.5).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let std = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
        assert!(mean.abs() < 1e-3 && (std - 0.01).abs() < 1e-3, "mean {mean}, std {std}");
        assert!(a.iter().all(|o| o.q[2] == 0.4), "zero angle noise leaves angles exact");
        let fs: f64 = a.iter().map(|o| o.pin_force_link2.x.powi(2)).sum::<f64>() / a.len() as f64;
        assert!((fs.sqrt() - 0.5).abs() < 0.03, "force std {}", fs.sqrt());
    }

    #[test]
    fn negative_noise_is_rejected_by_name() {
        let bad = NoiseConfig { force: -1.0, ..NoiseConfig::default() };
        assert_eq!(bad.validate().unwrap_err().field, "noise.force");
    }
}
