//! A simulated motion-capture system: the model's true base pose as pose datagrams
//! ([`crate::pose`]), one every few plant steps, to the IO process's pose input — and a
//! silence from a given step on, to show the robot carrying on from odometry alone.

use crate::pose::PoseDatagram;
use nalgebra::Vector3;
use std::net::{SocketAddr, UdpSocket};

/// The sender. See the module documentation.
#[derive(Debug)]
pub struct SimPoseSource {
    socket: UdpSocket,
    to: SocketAddr,
    every: u64,
    silent_from: Option<u64>,
    seq: u32,
    sent: u64,
    send_errors: u64,
}

impl SimPoseSource {
    /// Sends to `to` at every `every`-th step (at least 1), none from step `silent_from` on.
    pub fn start(to: SocketAddr, every: u64, silent_from: Option<u64>) -> std::io::Result<SimPoseSource> {
        let socket = UdpSocket::bind(SocketAddr::new(to.ip(), 0))?;
        Ok(SimPoseSource { socket, to, every: every.max(1), silent_from, seq: 0, sent: 0, send_errors: 0 })
    }

    /// Step `k` with the true CM pose `(x_c, y_c, φ)`: its datagram goes out if one is due.
    pub fn step(&mut self, k: u64, pose: Vector3<f64>) {
        if !k.is_multiple_of(self.every) || self.silent_from.is_some_and(|s| k >= s) {
            return;
        }
        // As motion capture gives it: the heading in (−π, π], whatever turns the robot made.
        let pose = Vector3::new(pose.x, pose.y, cohort_plant::geometry::wrap_angle(pose.z));
        let d = PoseDatagram { seq: self.seq, stamp_ns: k, pose };
        self.seq = self.seq.wrapping_add(1);
        match self.socket.send_to(&d.encode(), self.to) {
            Ok(_) => self.sent += 1,
            Err(_) => self.send_errors += 1,
        }
    }

    /// Datagrams sent, and sends that failed.
    pub fn counts(&self) -> (u64, u64) {
        (self.sent, self.send_errors)
    }
}
