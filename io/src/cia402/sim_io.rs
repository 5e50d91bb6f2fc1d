//! The handle between a simulated drive and the plant: joint state in (what the encoder
//! reads), torque out (what the drive applies). Lock-free relaxed atomics, cheap to clone, so
//! the plant and the drive can live in different threads or processes' shims.

use super::cob::NmtState;
use super::power::PowerState;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU32, AtomicU64, Ordering::Relaxed};
use std::sync::Arc;

#[derive(Default)]
struct IoShared {
    position: AtomicU64,
    velocity: AtomicU64,
    torque_nm: AtomicU64,
    torque_permille: AtomicI32,
    enabled: AtomicBool,
    /// Bit 24: published; bits 16..=23 the NMT state byte; bits 0..=15 the statusword.
    state: AtomicU32,
    emcys_sent: AtomicU64,
}

/// Shared handle between a simulated drive and the plant: joint state in, torque out.
/// Lock-free (relaxed atomics); cheap to clone.
#[derive(Clone, Default)]
pub struct DriveIo(Arc<IoShared>);

impl DriveIo {
    /// Feed the joint state the encoder reads (rad, rad/s at the motor).
    pub fn set_joint(&self, position_rad: f64, velocity_rad_s: f64) {
        self.0.position.store(position_rad.to_bits(), Relaxed);
        self.0.velocity.store(velocity_rad_s.to_bits(), Relaxed);
    }
    /// Joint position last fed in.
    pub fn position(&self) -> f64 {
        f64::from_bits(self.0.position.load(Relaxed))
    }
    /// Joint velocity last fed in.
    pub fn velocity(&self) -> f64 {
        f64::from_bits(self.0.velocity.load(Relaxed))
    }
    /// Torque the drive applies now, N·m (0 unless operation enabled).
    pub fn torque_nm(&self) -> f64 {
        f64::from_bits(self.0.torque_nm.load(Relaxed))
    }
    /// Torque the drive applies now, ‰ of rated torque.
    pub fn torque_permille(&self) -> i16 {
        self.0.torque_permille.load(Relaxed) as i16
    }
    /// The drive's side: what it applies now.
    pub(super) fn publish(&self, permille: i32, nm: f64, enabled: bool) {
        self.0.torque_permille.store(permille, Relaxed);
        self.0.torque_nm.store(nm.to_bits(), Relaxed);
        self.0.enabled.store(enabled, Relaxed);
    }
    /// Power stage in operation enabled.
    pub fn enabled(&self) -> bool {
        self.0.enabled.load(Relaxed)
    }
    /// The drive's side, after each step: its statusword, NMT state and EMCYs sent so far.
    pub(super) fn publish_state(&self, statusword: u16, nmt: NmtState, emcys_sent: u64) {
        self.0.state.store(1 << 24 | (nmt as u32) << 16 | u32::from(statusword), Relaxed);
        self.0.emcys_sent.store(emcys_sent, Relaxed);
    }
    /// The drive's power state, as its statusword says (`None` before its first step).
    pub fn power_state(&self) -> Option<PowerState> {
        let s = self.0.state.load(Relaxed);
        (s >> 24 != 0).then(|| PowerState::from_statusword(s as u16)).flatten()
    }
    /// The drive's NMT state (`None` before its first step).
    pub fn nmt_state(&self) -> Option<NmtState> {
        let s = self.0.state.load(Relaxed);
        (s >> 24 != 0).then(|| NmtState::from_byte((s >> 16) as u8)).flatten()
    }
    /// EMCY messages the drive has sent.
    pub fn emcys_sent(&self) -> u64 {
        self.0.emcys_sent.load(Relaxed)
    }
}
