//! A WMM's external base-pose input as the IO process serves it: the socket is bound before
//! the drives start, polled once a period, and what it showed — poses taken, how far odometry
//! had drifted from each, the periods on odometry alone — goes to io.json and the summary.

use crate::roles::devices::Endpoints;
use cohort_io::pose::{PoseInput, PoseSource};
use cohort_scenario::AgentIoSpec;
use nalgebra::Vector3;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// One robot's pose input and its tally.
pub struct BasePose {
    input: PoseInput,
    address: SocketAddr,
    /// Largest and last distance (m) and heading difference (rad) of odometry from a pose.
    off_max: (f64, f64),
    off_last: Option<(f64, f64)>,
    /// Periods published from odometry alone while the stream was silent past its timeout.
    ticks_alone: u64,
}

impl BasePose {
    /// The robot's pose input, if its scenario has one (bound now: nothing can stall later).
    /// Its silence timeout is on the clock [`BasePose::poll`] is given: in lock-step, the
    /// ticks' time.
    /// `hardware`: real devices; in hardware in the loop the simulated motion capture sends
    /// from this machine, so `source` (a real rig's sender) is not applied, with a warning.
    pub fn open(spec: &AgentIoSpec, e: &Endpoints, hardware: bool) -> Result<Option<BasePose>, String> {
        let Some(p) = &spec.pose else { return Ok(None) };
        let address = e.pose.ok_or("no pose input address")?;
        let timeout = Duration::from_secs_f64(p.timeout);
        // Checked when the scenario was loaded; an error here names the key all the same.
        let source = p.sender().map_err(|err| format!("agents[{}].io.{}: {}", e.agent, err.field, err.message))?;
        if source.is_some() && !hardware {
            log::warn!(
                "agents[{}].io.pose.source: the simulated motion capture sends from this machine; source applies in hardware mode only",
                e.agent
            );
        }
        let source = source.filter(|_| hardware).map(|(ip, port)| PoseSource { ip, port });
        let input = PoseInput::bind(address, timeout, source).map_err(|err| format!("pose input {address}: {err}"))?;
        Ok(Some(BasePose { input, address, off_max: (0.0, 0.0), off_last: None, ticks_alone: 0 }))
    }

    /// The pose that arrived this period, if any; a period without one while the stream is
    /// silent is counted as on odometry alone.
    pub fn poll(&mut self, now: Instant) -> Option<Vector3<f64>> {
        let got = self.input.poll(now).map(|d| d.pose);
        self.ticks_alone += u64::from(got.is_none() && self.input.silent());
        got
    }

    /// How far odometry was from the pose just taken.
    pub fn note(&mut self, off: (f64, f64)) {
        self.off_max = (self.off_max.0.max(off.0), self.off_max.1.max(off.1.abs()));
        self.off_last = Some(off);
    }

    pub fn json(&self) -> serde_json::Value {
        let c = self.input.counters();
        serde_json::json!({
            "address": self.address.to_string(),
            "received": c.received,
            "malformed": c.malformed,
            "out_of_order": c.out_of_order,
            "restarts": c.restarts,
            "foreign": c.foreign,
            "superseded": c.superseded,
            "silences": c.silences,
            "socket_errors": c.socket_errors,
            "ticks_on_odometry_alone": self.ticks_alone,
            "odometry_off_max_m": self.off_max.0,
            "odometry_off_max_rad": self.off_max.1,
            "odometry_off_last_m": self.off_last.map(|o| o.0),
        })
    }
}
