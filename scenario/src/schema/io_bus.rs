//! Shared CAN buses: which robots' drives are on one bus (and so share its master), and what
//! robots on one bus must agree on.

use super::io_spec::{AgentIoSpec, CanTransportKind, DrivesSpec};
use cohort_plant::params::ParamError;

impl DrivesSpec {
    /// Which bus the drives are on, as a key. In hardware mode the physical one, the
    /// interface (SocketCAN) or gateway (cannelloni `remote`): two masters must never share a
    /// wire, whatever the robots' `bus` names say (those must then agree, see
    /// [`check_bus_names`]). Otherwise the `bus` name, or `None`: a bus of the robot's own.
    pub fn bus_key(&self, hardware: bool) -> Option<String> {
        // Over cannelloni the wire is the gateway's: robots reaching one gateway are on one
        // bus (and so must share the local socket too).
        let physical = match self.transport {
            CanTransportKind::Socketcan => self.interface.as_ref().map(|i| format!("interface {i}")),
            CanTransportKind::Cannelloni => self.remote.as_ref().map(|r| format!("gateway {r}")),
        };
        match (hardware, &self.bus) {
            (true, _) => physical.or_else(|| self.bus.as_ref().map(|b| format!("bus {b:?}"))),
            (false, Some(b)) => Some(format!("bus {b:?}")),
            (false, None) => None,
        }
    }
}

/// In hardware mode, robots on one wire are on one bus: their `bus` names, where given, must
/// be the same, and one name must not span two wires. `robots`: (agent index, its devices, its
/// bus key); the error's field is relative to `agents[i].io`.
pub fn check_bus_names(robots: &[(usize, &AgentIoSpec, Option<String>)]) -> Result<(), (usize, ParamError)> {
    for (k, &(i, r, ref key)) in robots.iter().enumerate() {
        for &(j, o, ref other) in &robots[..k] {
            // One local socket is one master: it cannot serve two gateways.
            let (l, m) = (&r.drives, &o.drives);
            let cannelloni = l.transport == CanTransportKind::Cannelloni && m.transport == CanTransportKind::Cannelloni;
            if cannelloni && l.local.is_some() && l.local == m.local && l.remote != m.remote {
                let message = format!(
                    "agent {j}'s drives use the local socket {} for another gateway: one socket is one master, on one bus",
                    l.local.as_deref().unwrap_or("")
                );
                return Err((i, ParamError { field: "drives.local".into(), message }));
            }
            let (a, b) = (r.drives.bus.as_ref(), o.drives.bus.as_ref());
            let same_wire = key.is_some() && key == other;
            let clash = if same_wire { a.is_some() && b.is_some() && a != b } else { a.is_some() && a == b };
            if clash {
                let message = if same_wire {
                    format!(
                        "agent {j}'s drives are on the same {} but on bus {:?}: one wire is one bus",
                        key.as_deref().unwrap_or(""),
                        b.map_or("", |s| s.as_str())
                    )
                } else {
                    format!(
                        "bus {:?} is agent {j}'s on {}, this robot's is on {}: one bus is one wire",
                        a.map_or("", |s| s.as_str()),
                        other.as_deref().unwrap_or("another wire"),
                        key.as_deref().unwrap_or("another wire")
                    )
                };
                return Err((i, ParamError { field: "drives.bus".into(), message }));
            }
        }
    }
    Ok(())
}

/// Robots on one bus share its master: they must agree on how it is reached and run, and
/// their node ids must differ. `robots`: (agent index, its devices), on one bus; the error's
/// field is relative to `agents[i].io` of the robot that disagrees.
pub fn check_shared_bus(robots: &[(usize, &AgentIoSpec)], bus: &str, hardware: bool) -> Result<(), (usize, ParamError)> {
    let Some(&(_, first)) = robots.first() else { return Ok(()) };
    let (a, d) = (first, &first.drives);
    for &(i, r) in &robots[1..] {
        let e = &r.drives;
        let differs = |field: &str, same: bool| {
            (!same).then(|| {
                (i, ParamError { field: field.into(), message: format!("robots on {bus} must agree on {field} (the bus has one master)") })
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
            differs("drives.torque_limit", e.torque_limit(hardware) == d.torque_limit(hardware)),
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
                        message: format!("node id {n} is agent {other}'s too, on the same {bus}"),
                    },
                ));
            }
            seen.push((n, i));
        }
    }
    Ok(())
}
