//! The record's columns, named once from the scenario (plant kind, robot count, references,
//! payload links), before any tick: the [`Recorder`](crate::recorder::Recorder) fills rows in
//! exactly this order. Names are `group.field` (`payload.x`, `agent0.pin_force.y`, `agent0.command[2]`), which the
//! MCAP lays out as nested ROS 2 fields; per robot
//! the sensed and published values are in the layout of the robot kind's codec.

use crate::criteria::{BasePoint, References};
use crate::ScenarioSpec;
use cohort_plant::hosted::PlantKind;
use cohort_record::Column;

/// Published values per agent, in the layout of `Publication::values`.
pub use cohort_agents::interface::PUBLICATION_LEN as PUBLISHED_LEN;

/// Every column of a run of `spec`, in row order, each with its unit and meaning (the MCAP
/// schema's comments). `links`: the payload's grasp links (internal-force pairs), `refs`:
/// each agent's references.
pub fn columns(spec: &ScenarioSpec, refs: &[References], links: &[(usize, usize)]) -> Vec<Column> {
    let n = spec.agents.len();
    let mut c = vec![Column::new("time", "s, the tick's time since the run's start (log_time is the wall clock)")];
    let mut add = |name: String, unit: &str| c.push(Column::new(name, unit));
    let point = |add: &mut dyn FnMut(String, &str), name: &str, what: &str| {
        add(format!("{name}.x"), &format!("m, {what}, world x"));
        add(format!("{name}.y"), &format!("m, {what}, world y"));
    };
    match spec.plant.kind {
        PlantKind::Collective => {
            let payload = spec.plant.payload.is_some();
            if payload {
                point(&mut add, "payload", "payload centre of mass");
                add("payload.psi".into(), "rad, payload heading");
                if refs.first().is_some_and(|r| r.payload.is_some()) {
                    point(&mut add, "payload_ref", "payload reference");
                    add("payload_ref.psi".into(), "rad, payload reference heading");
                }
                for (a, b) in links {
                    add(
                        format!("internal.link{a}_{b}"),
                        &format!("N, internal force (tension) of the virtual link between grasp points {a} and {b}"),
                    );
                }
            }
            for (i, r) in refs.iter().enumerate().take(n) {
                let a = format!("agent{i}");
                add(format!("{a}.x"), "m, base centre of mass, world x");
                add(format!("{a}.y"), "m, base centre of mass, world y");
                add(format!("{a}.phi"), "rad, base heading");
                add(format!("{a}.theta1"), "rad, shoulder joint angle");
                add(format!("{a}.theta2"), "rad, elbow joint angle");
                point(&mut add, &format!("{a}.ee"), "end effector (grasp pin)");
                point(&mut add, &format!("{a}.shoulder"), "shoulder (look-ahead point)");
                point(&mut add, &format!("{a}.axle"), "axle centre");
                if let Some((_, p)) = &r.base {
                    let label = if *p == BasePoint::Shoulder { "shoulder" } else { "axle" };
                    point(&mut add, &format!("{a}.{label}_ref"), &format!("{label} reference"));
                }
                if (payload && r.payload.is_some()) || (!payload && r.ee.is_some()) {
                    point(&mut add, &format!("{a}.ee_ref"), "end-effector reference");
                }
                add(format!("{a}.pin_force.x"), "N, force of the payload on the end effector, world x");
                add(format!("{a}.pin_force.y"), "N, force of the payload on the end effector, world y");
            }
        }
        PlantKind::Unicycles => {
            for (i, r) in refs.iter().enumerate().take(n) {
                add(format!("agent{i}.x"), "m, robot position, world x");
                add(format!("agent{i}.y"), "m, robot position, world y");
                add(format!("agent{i}.phi"), "rad, robot heading");
                if r.tracking.is_some() {
                    point(&mut add, &format!("agent{i}.ref"), "tracking reference");
                }
            }
        }
        PlantKind::Arm => {
            for (name, unit) in [
                ("q1", "rad, shoulder joint angle"),
                ("q2", "rad, elbow joint angle"),
                ("qd1", "rad/s, shoulder joint rate"),
                ("qd2", "rad/s, elbow joint rate"),
                ("ee.x", "m, end effector, world x"),
                ("ee.y", "m, end effector, world y"),
                ("contact.x", "N, wall contact force on the end effector, world x"),
                ("contact.y", "N, wall contact force on the end effector, world y"),
            ] {
                add(format!("agent0.{name}"), unit);
            }
        }
    }
    // What each agent observed, so `cohort replay` can feed it to the controllers again.
    let (sensed, commands) = layouts(spec.plant.kind);
    for i in 0..n {
        for k in 0..spec.plant.kind.sensing_len() {
            add(format!("agent{i}.sensed[{k}]"), sensed);
        }
        for k in 0..PUBLISHED_LEN {
            add(format!("agent{i}.published[{k}]"), PUBLISHED);
        }
    }
    for i in 0..n {
        for k in 0..spec.plant.kind.command_kind().len() {
            add(format!("agent{i}.command[{k}]"), commands);
        }
        // Per tick, what the actuators hold: their safe state; a fresh command (else the
        // previous one holds); a refused one (safe state); one saturated at its limits; how
        // many neighbours the agent had dropped when it computed the command held; and its
        // membership (0 in, 1 out for lateness, 2 faulted).
        for (f, unit) in [
            ("safe", "1: the actuators hold their safe state this tick"),
            ("fresh", "1: a command computed for this tick (0: the previous one holds)"),
            ("refused", "1: the command was refused (not finite or malformed): safe state"),
            ("saturated", "1: the command was saturated at the actuator limits"),
            ("neighbours_lost", "count of neighbours the agent had dropped for this command"),
            ("out", "membership: 0 in, 1 out for lateness, 2 faulted"),
        ] {
            add(format!("agent{i}.{f}"), unit);
        }
    }
    c
}

const PUBLISHED: &str =
    "what the agent told its neighbours: [tick, x m, y m, phi rad, vx m/s, vy m/s, ee x m, ee y m, ee vx m/s, ee vy m/s, healthy 1/0]";

/// The robot kind's sensing and command layouts, in words with units.
fn layouts(kind: PlantKind) -> (&'static str, &'static str) {
    match kind {
        PlantKind::Collective => (
            "the robot's sensing: q = [x m, y m, phi rad, theta_R rad, theta_L rad, theta1 rad, theta2 rad], zd = [theta_R rate, theta_L rate, theta1 rate, theta2 rate] rad/s, pin force world [x, y] N, pin force in link 2 [x, y] N",
            "motor torques [tau_R, tau_L, tau_1, tau_2], N m",
        ),
        PlantKind::Arm => ("the arm's sensing: q [rad, rad], qd [rad/s, rad/s], contact force [x, y] N", "joint torques [tau_1, tau_2], N m"),
        PlantKind::Unicycles => ("the robot's sensing: pose [x m, y m, phi rad]", "[v m/s, omega rad/s]"),
    }
}
