//! A planar arm's simulated devices: two drives (encoders fed from the model's joint state,
//! torque back to the model) and a wrist Net F/T fed with the model's contact force, turned
//! into the sensor's frame. The same joint and mount conventions as the IO process's
//! configuration, so the path through the devices is the identity up to their resolution.

use super::drive_host::{DriveCommand, DriveHost};
use crate::cia402::SimDriveConfig;
use crate::netft::{SimConfig, SimNetFt, SimStats};
use crate::station::{JointMap, SensorMount};
use nalgebra::Vector2;
use std::net::SocketAddr;

/// The devices of one simulated arm.
#[derive(Debug, Clone)]
pub struct SimArmConfig {
    pub drives: Vec<SimDriveConfig>,
    pub joints: Vec<JointMap>,
    /// Where the drives listen, and the master's socket.
    pub can_local: SocketAddr,
    pub can_peer: SocketAddr,
    pub force: Option<(SimConfig, SensorMount)>,
    /// Frames from the master kept with their arrival time (0: none; the wire report is
    /// always made).
    pub wire_log: usize,
}

/// Running devices of one arm.
pub struct SimArmDevices {
    drives: DriveHost,
    joints: Vec<JointMap>,
    force: Option<(SimNetFt, SensorMount)>,
}

impl SimArmDevices {
    pub fn start(cfg: &SimArmConfig) -> std::io::Result<SimArmDevices> {
        let drives = DriveHost::start_logged(&cfg.drives, cfg.can_local, cfg.can_peer, cfg.wire_log)?;
        let force = match &cfg.force {
            Some((c, m)) => Some((SimNetFt::start(c.clone())?, *m)),
            None => None,
        };
        Ok(SimArmDevices { drives, joints: cfg.joints.clone(), force })
    }

    /// The drives' CAN-over-UDP socket.
    pub fn can_addr(&self) -> SocketAddr {
        self.drives.local_addr()
    }

    /// The sensor's RDT socket.
    pub fn netft_addr(&self) -> Option<SocketAddr> {
        self.force.as_ref().map(|(s, _)| s.rdt_addr())
    }

    /// The model's state now: the encoders read it from here on.
    pub fn feed_joints(&self, q: [f64; 2], qd: [f64; 2]) {
        for (i, m) in self.joints.iter().enumerate() {
            if let Some(io) = self.drives.io(i) {
                let (p, v) = m.motor(q[i], qd[i]);
                io.set_joint(p, v);
            }
        }
    }

    /// The sensor measures the model's contact force (world frame) now and sends its record.
    pub fn measure_force(&self, q: [f64; 2], contact_world: [f64; 2]) {
        if let Some((sensor, mount)) = &self.force {
            let f = mount.to_sensor(q[0] + q[1], Vector2::new(contact_world[0], contact_world[1]));
            sensor.trigger([f.x, f.y, 0.0, 0.0, 0.0, 0.0]);
        }
    }

    /// Joint torques the drives apply now (zero from a drive not in operation enabled).
    pub fn joint_torques(&self) -> [f64; 2] {
        let mut t = [0.0; 2];
        for (i, m) in self.joints.iter().enumerate() {
            if let Some(io) = self.drives.io(i) {
                t[i] = m.joint_torque(io.torque_nm());
            }
        }
        t
    }

    /// Whether every drive's power stage is in operation enabled.
    pub fn enabled(&self) -> bool {
        (0..self.drives.len()).all(|i| self.drives.io(i).is_some_and(|io| io.enabled()))
    }

    /// Each drive's handle (its power and NMT state, torque, EMCYs), in joint order.
    pub fn drive_ios(&self) -> Vec<crate::cia402::DriveIo> {
        (0..self.drives.len()).filter_map(|i| self.drives.io(i).cloned()).collect()
    }

    /// Every drive was brought to NMT pre-operational (the master's orderly end is over).
    pub fn drives_released(&self) -> bool {
        self.drive_ios().iter().all(|io| io.nmt_state() == Some(crate::cia402::cob::NmtState::PreOperational))
    }

    pub fn inject(&self, c: DriveCommand) {
        self.drives.command(c);
    }

    pub fn sensor(&self) -> Option<&SimNetFt> {
        self.force.as_ref().map(|(s, _)| s)
    }

    pub fn sensor_stats(&self) -> Option<SimStats> {
        self.sensor().map(SimNetFt::stats)
    }

    /// Stops the drives' thread; their counters.
    pub fn stop(self) -> Option<super::drive_host::HostReport> {
        self.drives.stop()
    }
}
