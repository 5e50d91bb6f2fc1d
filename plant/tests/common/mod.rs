//! Shared test fixtures: a deterministic random source and closed-chain set-ups.
#![allow(dead_code)]

use cohort_plant::collective::{CollectiveConfig, CollectiveState, PayloadParams, PayloadState};
use cohort_plant::wmm::Elbow;
use nalgebra::Vector4;

/// Small deterministic generator (SplitMix64) so tests need no extra crates and never flake.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    pub fn vec4(&mut self, scale: f64) -> Vector4<f64> {
        Vector4::new(self.uniform(-scale, scale), self.uniform(-scale, scale), self.uniform(-scale, scale), self.uniform(-scale, scale))
    }
}

/// The S5 set-up: two default WMMs holding a 2 kg, 0.4 m bar along y at (0.5, 0), bases at
/// (0, ±0.5) facing +x, elbows mirrored.
pub fn two_robot_bar() -> (CollectiveConfig, CollectiveState) {
    let config = CollectiveConfig::with_payload(2, PayloadParams::bar(2.0, 0.4));
    let state = CollectiveState::closed_chain(
        &config,
        PayloadState::at_rest(0.5, 0.0, 0.0),
        &[(0.0, 0.5, 0.0), (0.0, -0.5, 0.0)],
        &[Elbow::Negative, Elbow::Positive],
    )
    .expect("S5 grasp is reachable");
    (config, state)
}

/// N default WMMs around a disc payload of radius 0.3 m, each base 0.9 m from the centre,
/// facing it; the payload is rotated by `psi` so no symmetry makes the test easy.
pub fn ring(n: usize, psi: f64) -> (CollectiveConfig, CollectiveState) {
    let config = CollectiveConfig::with_payload(n, PayloadParams::disc(2.0 * n as f64 / 2.0, 0.3, n, 0.0));
    let bases: Vec<(f64, f64, f64)> = (0..n)
        .map(|i| {
            let a = psi + std::f64::consts::TAU * i as f64 / n as f64;
            (0.9 * a.cos(), 0.9 * a.sin(), a + std::f64::consts::PI)
        })
        .collect();
    let elbows = vec![Elbow::Positive; n];
    let state =
        CollectiveState::closed_chain(&config, PayloadState::at_rest(0.0, 0.0, psi), &bases, &elbows).expect("ring grasp is reachable");
    (config, state)
}

/// Gives every robot and the payload a lively random velocity (the collective projects it
/// onto the pins when built).
pub fn shake(state: &mut CollectiveState, rng: &mut Rng, scale: f64) {
    for a in state.agents.iter_mut() {
        a.zd = rng.vec4(scale);
    }
    if let Some(p) = state.payload.as_mut() {
        p.velocity = nalgebra::Vector3::new(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.5, 0.5));
    }
}
