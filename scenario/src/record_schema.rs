//! The record's columns, named once from the scenario (plant kind, robot count, references,
//! payload links), before any tick: the [`Recorder`](crate::recorder::Recorder) fills rows in
//! exactly this order. Names are `group.field` (`payload.x`, `agent0.pin_force.y`); per robot
//! the sensed and published values are in the layout of the robot kind's codec.

use crate::criteria::{BasePoint, References};
use crate::ScenarioSpec;
use cohort_plant::hosted::PlantKind;

/// Published values per agent, in the layout of `Publication::values`.
pub use cohort_agents::interface::PUBLICATION_LEN as PUBLISHED_LEN;

/// Every column of a run of `spec`, in row order. `links`: the payload's grasp links
/// (internal-force pairs), `refs`: each agent's references.
pub fn columns(spec: &ScenarioSpec, refs: &[References], links: &[(usize, usize)]) -> Vec<String> {
    let n = spec.agents.len();
    let mut c = vec!["time".to_string()];
    match spec.plant.kind {
        PlantKind::Collective => {
            let payload = spec.plant.payload.is_some();
            if payload {
                c.extend(["payload.x", "payload.y", "payload.psi"].map(String::from));
                if refs.first().is_some_and(|r| r.payload.is_some()) {
                    c.extend(["payload_ref.x", "payload_ref.y", "payload_ref.psi"].map(String::from));
                }
                c.extend(links.iter().map(|(a, b)| format!("internal.{a}-{b}")));
            }
            for (i, r) in refs.iter().enumerate().take(n) {
                for name in ["x", "y", "phi", "theta1", "theta2", "ee.x", "ee.y", "shoulder.x", "shoulder.y", "axle.x", "axle.y"] {
                    c.push(format!("agent{i}.{name}"));
                }
                if let Some((_, point)) = &r.base {
                    let label = if *point == BasePoint::Shoulder { "shoulder" } else { "axle" };
                    c.extend([format!("agent{i}.{label}_ref.x"), format!("agent{i}.{label}_ref.y")]);
                }
                if (payload && r.payload.is_some()) || (!payload && r.ee.is_some()) {
                    c.extend([format!("agent{i}.ee_ref.x"), format!("agent{i}.ee_ref.y")]);
                }
                c.extend([format!("agent{i}.pin_force.x"), format!("agent{i}.pin_force.y")]);
            }
        }
        PlantKind::Unicycles => {
            for (i, r) in refs.iter().enumerate().take(n) {
                c.extend(["x", "y", "phi"].map(|f| format!("agent{i}.{f}")));
                if r.tracking.is_some() {
                    c.extend([format!("agent{i}.ref.x"), format!("agent{i}.ref.y")]);
                }
            }
        }
        PlantKind::Arm => {
            for name in ["q1", "q2", "qd1", "qd2", "ee.x", "ee.y", "contact.x", "contact.y"] {
                c.push(format!("agent0.{name}"));
            }
        }
    }
    // What each agent observed, so `cohort replay` can feed it to the controllers again.
    for i in 0..n {
        c.extend((0..spec.plant.kind.sensing_len()).map(|k| format!("agent{i}.sensed[{k}]")));
        c.extend((0..PUBLISHED_LEN).map(|k| format!("agent{i}.published[{k}]")));
    }
    for i in 0..n {
        c.extend((0..spec.plant.kind.command_kind().len()).map(|k| format!("agent{i}.command[{k}]")));
        // Per tick, what the actuators hold: their safe state; a fresh command (else the
        // previous one holds); a refused one (safe state); one saturated at its limits; how
        // many neighbours the agent had dropped when it computed the command held; and its
        // membership (0 in, 1 out for lateness, 2 faulted).
        c.extend(["safe", "fresh", "refused", "saturated", "neighbours_lost", "out"].map(|f| format!("agent{i}.{f}")));
    }
    c
}
