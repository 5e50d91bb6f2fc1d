//! One robot's simulated devices: a drive per joint (encoders fed from the model's joint
//! state, torque back to the model) and a wrist Net F/T fed with the model's wrist force,
//! turned into the sensor's frame — what [`crate::robot::DeviceView`] says the robot's devices
//! measure. The same joint and mount conventions as the IO process's configuration, so the
//! path through the devices is the identity up to their resolution. Robots on one bus share
//! its drives' host (one socket, one thread), as drives share a real CAN bus.

use super::drive_host::{DriveCommand, DriveHost, HostReport};
use crate::cia402::SimDriveConfig;
use crate::netft::{SimConfig, SimNetFt, SimStats};
use crate::station::{JointMap, SensorMount, MAX_JOINTS};
use nalgebra::Vector2;
use std::net::SocketAddr;
use std::sync::Arc;

/// The devices of one simulated robot (drives in joint order).
#[derive(Debug, Clone)]
pub struct SimRobotConfig {
    pub drives: Vec<SimDriveConfig>,
    pub joints: Vec<JointMap>,
    /// Where the drives listen, and the master's socket (the bus's: the same for every robot
    /// on it).
    pub can_local: SocketAddr,
    pub can_peer: SocketAddr,
    pub force: Option<(SimConfig, SensorMount)>,
    /// Frames from the master kept with their arrival time (0: none; the wire report is
    /// always made).
    pub wire_log: usize,
}

/// Running devices of one robot.
pub struct SimRobotDevices {
    host: Arc<DriveHost>,
    /// Its drives: `first..first + joints.len()` of the host's.
    first: usize,
    joints: Vec<JointMap>,
    force: Option<(SimNetFt, SensorMount)>,
}

impl SimRobotDevices {
    /// One robot with a bus of its own.
    pub fn start(cfg: &SimRobotConfig) -> std::io::Result<SimRobotDevices> {
        let mut all = Self::start_bus(std::slice::from_ref(cfg))?;
        Ok(all.remove(0))
    }

    /// The robots of one bus, their drives on one host at the first robot's `can_local`.
    pub fn start_bus(robots: &[SimRobotConfig]) -> std::io::Result<Vec<SimRobotDevices>> {
        let Some(first) = robots.first() else { return Ok(Vec::new()) };
        let drives: Vec<SimDriveConfig> = robots.iter().flat_map(|r| r.drives.iter().copied()).collect();
        let log = robots.iter().map(|r| r.wire_log).max().unwrap_or(0);
        let host = Arc::new(DriveHost::start_logged(&drives, first.can_local, first.can_peer, log)?);
        let mut out = Vec::with_capacity(robots.len());
        let mut next = 0;
        for r in robots {
            let force = match &r.force {
                Some((c, m)) => Some((SimNetFt::start(c.clone())?, *m)),
                None => None,
            };
            out.push(SimRobotDevices { host: host.clone(), first: next, joints: r.joints.clone(), force });
            next += r.drives.len();
        }
        Ok(out)
    }

    /// The drives' CAN-over-UDP socket.
    pub fn can_addr(&self) -> SocketAddr {
        self.host.local_addr()
    }

    /// The sensor's RDT socket.
    pub fn netft_addr(&self) -> Option<SocketAddr> {
        self.force.as_ref().map(|(s, _)| s.rdt_addr())
    }

    fn io(&self, k: usize) -> Option<&crate::cia402::DriveIo> {
        (k < self.joints.len()).then(|| self.host.io(self.first + k)).flatten()
    }

    /// The model's joint state now (joint order): the encoders read it from here on.
    pub fn feed_joints(&self, q: &[f64], qd: &[f64]) {
        for (k, (m, (&q, &qd))) in self.joints.iter().zip(q.iter().zip(qd)).enumerate() {
            if let Some(io) = self.io(k) {
                let (p, v) = m.motor(q, qd);
                io.set_joint(p, v);
            }
        }
    }

    /// The sensor measures the model's wrist force (world frame), with link 2 at absolute
    /// angle `link2_angle`, now and sends its record.
    pub fn measure_force(&self, link2_angle: f64, force_world: [f64; 2]) {
        if let Some((sensor, mount)) = &self.force {
            let f = mount.to_sensor(link2_angle, Vector2::new(force_world[0], force_world[1]));
            sensor.trigger([f.x, f.y, 0.0, 0.0, 0.0, 0.0]);
        }
    }

    /// Joint torques the drives apply now (zero from a drive not in operation enabled).
    pub fn joint_torques(&self) -> [f64; MAX_JOINTS] {
        let mut t = [0.0; MAX_JOINTS];
        for (k, m) in self.joints.iter().enumerate() {
            if let Some(io) = self.io(k) {
                t[k] = m.joint_torque(io.torque_nm());
            }
        }
        t
    }

    /// Whether every drive's power stage is in operation enabled.
    pub fn enabled(&self) -> bool {
        (0..self.joints.len()).all(|k| self.io(k).is_some_and(|io| io.enabled()))
    }

    /// Each drive's handle (its power and NMT state, torque, EMCYs), in joint order.
    pub fn drive_ios(&self) -> Vec<crate::cia402::DriveIo> {
        (0..self.joints.len()).filter_map(|k| self.io(k).cloned()).collect()
    }

    /// Every drive was brought to NMT pre-operational (the master's orderly end is over).
    pub fn drives_released(&self) -> bool {
        self.drive_ios().iter().all(|io| io.nmt_state() == Some(crate::cia402::cob::NmtState::PreOperational))
    }

    /// A fault injection for this robot's drive (`index` in its joint order).
    pub fn inject(&self, c: DriveCommand) {
        let shift = |index: usize| index + self.first;
        self.host.command(match c {
            DriveCommand::Fault { index, code } => DriveCommand::Fault { index: shift(index), code },
            DriveCommand::Heartbeat { index, on } => DriveCommand::Heartbeat { index: shift(index), on },
            DriveCommand::Silent { index, silent } => DriveCommand::Silent { index: shift(index), silent },
            DriveCommand::Malformed { index, kind } => DriveCommand::Malformed { index: shift(index), kind },
        });
    }

    pub fn sensor(&self) -> Option<&SimNetFt> {
        self.force.as_ref().map(|(s, _)| s)
    }

    pub fn sensor_stats(&self) -> Option<SimStats> {
        self.sensor().map(SimNetFt::stats)
    }

    /// Which of the host's drives are this robot's (its report's `drives` are the bus's).
    pub fn drive_range(&self) -> std::ops::Range<usize> {
        self.first..self.first + self.joints.len()
    }

    /// Stops the drives' thread once no other robot on the bus holds it: its counters (the
    /// whole bus's), for the robot that stopped it last; `None` for the others.
    pub fn stop(self) -> Option<HostReport> {
        Arc::into_inner(self.host).and_then(DriveHost::stop)
    }
}
