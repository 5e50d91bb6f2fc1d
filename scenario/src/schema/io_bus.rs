//! Shared CAN buses: which robots' drives are on one bus (and so share its master), and what
//! robots on one bus must agree on.

use super::io_spec::{AgentIoSpec, CanTransportKind, DrivesSpec};
use cohort_plant::params::ParamError;

impl DrivesSpec {
    /// Which bus the drives are on, as a key: the `bus` name; unnamed, in hardware mode the
    /// interface or local socket; otherwise `None` (a bus of the robot's own).
    pub fn bus_key(&self, hardware: bool) -> Option<String> {
        if let Some(b) = &self.bus {
            return Some(format!("bus {b}"));
        }
        match (hardware, self.transport) {
            (true, CanTransportKind::Socketcan) => self.interface.as_ref().map(|i| format!("interface {i}")),
            (true, CanTransportKind::Cannelloni) => self.local.as_ref().map(|l| format!("local {l}")),
            _ => None,
        }
    }
}

/// Robots on one bus share its master: they must agree on how it is reached and run, and
/// their node ids must differ. `robots`: (agent index, its devices), on one bus; the error's
/// field is relative to `agents[i].io` of the robot that disagrees.
pub fn check_shared_bus(robots: &[(usize, &AgentIoSpec)]) -> Result<(), (usize, ParamError)> {
    let Some(&(_, first)) = robots.first() else { return Ok(()) };
    let (a, d) = (first, &first.drives);
    for &(i, r) in &robots[1..] {
        let e = &r.drives;
        let differs = |field: &str, same: bool| {
            (!same).then(|| {
                (
                    i,
                    ParamError {
                        field: field.into(),
                        message: format!(
                            "robots on bus {:?} must agree on {field} (the bus has one master)",
                            d.bus.as_deref().unwrap_or("")
                        ),
                    },
                )
            })
        };
        let checks = [
            differs("drives.transport", e.transport == d.transport),
            differs("drives.interface", e.interface == d.interface),
            differs("drives.local", e.local == d.local),
            differs("drives.remote", e.remote == d.remote),
            differs("drives.heartbeat_ms", e.heartbeat_ms == d.heartbeat_ms),
            differs("drives.heartbeat_timeout", e.heartbeat_timeout == d.heartbeat_timeout),
            differs("drives.pdo_timeout", e.pdo_timeout == d.pdo_timeout),
            differs("drives.torque_limit", e.torque_limit() == d.torque_limit()),
            differs("answer_timeout", r.answer_timeout == a.answer_timeout),
        ];
        if let Some(err) = checks.into_iter().flatten().next() {
            return Err(err);
        }
    }
    let mut seen: Vec<(u8, usize)> = Vec::new();
    for &(i, r) in robots {
        for (k, &n) in r.drives.node_ids().iter().enumerate() {
            if let Some(&(_, other)) = seen.iter().find(|(m, _)| *m == n) {
                return Err((
                    i,
                    ParamError {
                        field: format!("drives.nodes[{k}]"),
                        message: format!("node id {n} is agent {other}'s too, on the same bus"),
                    },
                ));
            }
            seen.push((n, i));
        }
    }
    Ok(())
}
