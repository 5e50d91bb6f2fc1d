//! One robot's devices, seen from the IO process: a CiA 402 master over a CAN transport and a
//! Net F/T client, with the joint and sensor conventions that make their readings the plant's.

use super::config::{ArmStationConfig, TransportConfig};
use super::mapping::{JointMap, SensorMount};
use super::wait::wait_readable;
use super::{FAULT_DRIVE, FAULT_FORCE, FAULT_HEARTBEAT, FAULT_NOT_ENABLED, FAULT_PDO, FAULT_TORQUE};
use crate::can::{CanFrame, CanTransport, CannelloniUdp, SocketCanTransport, TransportCounters};
use crate::cia402::{Master, MasterCounters, NodePhase};
use crate::netft::{Counters as NetFtCounters, NetFtClient};
use nalgebra::Vector2;
use std::time::{Duration, Instant};

/// Joint state and contact force at one period, in the model's conventions.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmSample {
    pub q: [f64; 2],
    pub qd: [f64; 2],
    /// World-frame force of the environment on the end effector, N.
    pub force: [f64; 2],
    /// Every drive answered this period's SYNC before the deadline.
    pub drives_fresh: bool,
    /// A force record arrived this period.
    pub force_fresh: bool,
    /// `FAULT_*` flags; any of them and the drives are being quick-stopped.
    pub faults: u32,
}

/// What the station counted.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StationCounters {
    pub periods: u64,
    /// Periods whose drive answers were not all in by the deadline.
    pub late_answers: u64,
    /// Periods without a new force record.
    pub force_missing: u64,
    pub master: MasterCounters,
    pub can: TransportCounters,
    pub netft: NetFtCounters,
}

/// The devices of one robot. See the module documentation.
pub struct ArmStation {
    master: Master,
    transport: Box<dyn CanTransport + Send>,
    force: Option<(NetFtClient, SensorMount)>,
    tare: u32,
    joints: Vec<JointMap>,
    answer_timeout: Duration,
    epoch: Instant,
    rx: Vec<CanFrame>,
    tx: Vec<CanFrame>,
    sync_at: Duration,
    last: ArmSample,
    counters: StationCounters,
}

impl ArmStation {
    /// Opens the transport and the sensor socket; nothing is sent yet.
    pub fn open(cfg: &ArmStationConfig) -> Result<ArmStation, String> {
        if cfg.drives.joints.len() != 2 || cfg.drives.master.drives.len() != 2 {
            return Err(format!("an arm needs 2 drives, one per joint; got {}", cfg.drives.master.drives.len()));
        }
        let master = Master::new(cfg.drives.master.clone()).map_err(|e| format!("drives: {e:?}"))?;
        let transport: Box<dyn CanTransport + Send> = match &cfg.drives.transport {
            TransportConfig::SocketCan { interface } => Box::new(SocketCanTransport::open(interface).map_err(|e| format!("{interface}: {e}"))?),
            TransportConfig::Cannelloni { local, remote } => Box::new(CannelloniUdp::bind(*local, *remote).map_err(|e| format!("cannelloni {local} → {remote}: {e}"))?),
        };
        let force = match &cfg.force {
            Some(f) => Some((NetFtClient::new(f.client).map_err(|e| format!("Net F/T {}: {e}", f.client.sensor))?, f.mount)),
            None => None,
        };
        Ok(ArmStation {
            master,
            transport,
            force,
            tare: cfg.force.as_ref().map_or(0, |f| f.tare),
            joints: cfg.drives.joints.clone(),
            answer_timeout: cfg.answer_timeout,
            epoch: Instant::now(),
            rx: Vec::with_capacity(64),
            tx: Vec::with_capacity(64),
            sync_at: Duration::ZERO,
            last: ArmSample::default(),
            counters: StationCounters::default(),
        })
    }

    /// Configures and enables the drives and starts the force stream, one step per `period`,
    /// until all are up or `timeout` passes (then: why not).
    pub fn bring_up(&mut self, period: Duration, timeout: Duration) -> Result<(), String> {
        let begin = Instant::now();
        if let Some((c, _)) = &mut self.force {
            let _ = c.start(begin);
            if self.tare > 0 {
                c.tare(self.tare);
            }
        }
        loop {
            let now = Instant::now();
            self.send(now, None, true);
            let sample = self.collect(now + period.min(self.answer_timeout));
            let force_up = self.force.as_ref().is_none_or(|(c, _)| c.latest().is_some() && !c.tare_pending());
            if self.master.all_enabled() && sample.drives_fresh && force_up {
                // Periods count from here: start-up is not late.
                self.counters = StationCounters::default();
                return Ok(());
            }
            if let Some(n) = self.master.nodes().find(|n| matches!(n.phase, NodePhase::Failed(_))) {
                return Err(format!("drive node {} failed during start-up: {:?}", n.node_id, n.phase));
            }
            if now.duration_since(begin) > timeout {
                let states: Vec<String> = self.master.nodes().map(|n| format!("node {}: {:?}, {:?}", n.node_id, n.phase, n.feedback.state)).collect();
                let force = if force_up { "force sensor streaming" } else { "no data from the force sensor" };
                return Err(format!("devices not up within {:.1} s ({}; {force})", timeout.as_secs_f64(), states.join("; ")));
            }
            let next = now + period;
            let left = next.saturating_duration_since(Instant::now());
            std::thread::sleep(left);
        }
    }

    /// Starts a period at `now`: the joint torques to apply (`None`: zero), or `safe = false`
    /// to quick-stop every drive. Frames that arrived since the last period are handled first.
    pub fn send(&mut self, now: Instant, torques: Option<[f64; 2]>, safe: bool) {
        let t = now.saturating_duration_since(self.epoch);
        self.sync_at = t;
        self.master.set_agent_safe(safe);
        let tau = torques.unwrap_or([0.0; 2]);
        for (i, m) in self.joints.iter().enumerate() {
            self.master.set_torque(i, m.motor_torque(tau[i]));
        }
        self.rx.clear();
        while let Ok(Some(f)) = self.transport.try_recv() {
            self.rx.push(f);
        }
        self.tx.clear();
        self.master.step_into(t, &self.rx, &mut self.tx);
        self.transmit();
    }

    fn transmit(&mut self) {
        for f in &self.tx {
            if self.transport.send(f).is_err() {
                break; // counted by the transport
            }
        }
        let _ = self.transport.flush();
    }

    fn answered(&self) -> bool {
        self.master.nodes().all(|n| {
            n.phase == NodePhase::Operational
                && n.feedback.tpdo1_at.is_some_and(|a| a >= self.sync_at)
                && n.feedback.tpdo2_at.is_some_and(|a| a >= self.sync_at)
        })
    }

    /// Waits until every drive answered this period's SYNC, or `deadline` (at most the answer
    /// timeout after the SYNC), then reads the force sensor and returns the period's sample.
    pub fn collect(&mut self, deadline: Instant) -> ArmSample {
        let deadline = deadline.min(self.epoch + self.sync_at + self.answer_timeout);
        self.counters.periods += 1;
        loop {
            self.rx.clear();
            while let Ok(Some(f)) = self.transport.try_recv() {
                self.rx.push(f);
            }
            let now = Instant::now().saturating_duration_since(self.epoch);
            self.tx.clear();
            self.master.absorb(now, &self.rx, &mut self.tx);
            if !self.tx.is_empty() {
                self.transmit();
            }
            if self.answered() {
                break;
            }
            let fd = self.transport.poll_fd();
            if self.transport.has_buffered() {
                continue;
            }
            match fd {
                Some(fd) => {
                    if !wait_readable(&[fd], deadline) && Instant::now() >= deadline {
                        break;
                    }
                }
                None if Instant::now() < deadline => std::thread::yield_now(),
                None => break,
            }
        }
        self.sample()
    }

    fn sample(&mut self) -> ArmSample {
        let fresh = self.answered();
        if !fresh {
            self.counters.late_answers += 1;
        }
        let mut s = ArmSample { drives_fresh: fresh, force: self.last.force, ..ArmSample::default() };
        for (i, n) in self.master.nodes().enumerate() {
            let (q, qd) = self.joints[i].joint(n.feedback.position_rad, n.feedback.velocity_rad_s);
            s.q[i] = q;
            s.qd[i] = qd;
            let st = n.stop;
            if st.drive_fault || st.node_failed {
                s.faults |= FAULT_DRIVE;
            }
            if st.heartbeat_lost {
                s.faults |= FAULT_HEARTBEAT;
            }
            if st.pdo_stale {
                s.faults |= FAULT_PDO;
            }
            if st.nan_torque {
                s.faults |= FAULT_TORQUE;
            }
        }
        if !self.master.all_enabled() {
            s.faults |= FAULT_NOT_ENABLED;
        }
        if let Some((client, mount)) = &mut self.force {
            let now = Instant::now();
            match client.poll(now) {
                Some(r) => {
                    s.force_fresh = true;
                    let f = mount.to_world(s.q[0] + s.q[1], Vector2::new(r.wrench[0], r.wrench[1]));
                    s.force = [f.x, f.y];
                }
                None => self.counters.force_missing += 1,
            }
            if client.health(now).is_fault() {
                s.faults |= FAULT_FORCE;
            }
        }
        self.last = s;
        s
    }

    /// How long [`collect`](Self::collect) waits for the drives after SYNC. A lock-step run
    /// waits as long as it takes (bounded), so a slow machine cannot make a reading stale.
    pub fn set_answer_timeout(&mut self, timeout: Duration) {
        self.answer_timeout = timeout;
    }

    /// The master, for status and events.
    pub fn master(&mut self) -> &mut Master {
        &mut self.master
    }

    pub fn counters(&self) -> StationCounters {
        StationCounters {
            master: self.master.counters(),
            can: self.transport.counters(),
            netft: self.force.as_ref().map(|(c, _)| c.counters()).unwrap_or_default(),
            ..self.counters
        }
    }

    /// Quick-stops the drives for a few periods (so they see it) and stops the force stream.
    pub fn shut_down(&mut self, period: Duration) {
        for _ in 0..5 {
            self.send(Instant::now(), None, false);
            std::thread::sleep(period);
        }
        if let Some((c, _)) = &mut self.force {
            let _ = c.stop();
        }
    }
}
