//! Builds a run's [`Record`] tick by tick from the closed loop's view: the true state, the
//! references, the commands applied and the forces (the plant process writes the same columns).

use crate::closed_loop::{Observer, TickView};
use crate::criteria::{BasePoint, References};
use crate::Scenario;
use cohort_agents::payload::GraspMatrix;
use cohort_plant::geometry::rotation;
use cohort_plant::hosted::PlantModel;
use cohort_plant::wmm::positions;
pub use cohort_record::Record;
use nalgebra::Vector2;

/// Records every tick of a closed loop into a [`Record`].
pub struct Recorder {
    pub record: Record,
    refs: Vec<References>,
    grasp: Option<GraspMatrix>,
    internal: Vec<f64>,
    applied: Vec<Vector2<f64>>,
    /// Keep one tick in `every` (1: all).
    every: u64,
    row: Vec<f64>,
    /// Rows reserved up front, so recording a run of the scenario's length never allocates.
    capacity: usize,
}

impl Recorder {
    pub fn new(scenario: &Scenario, every: u64) -> Self {
        let s = &scenario.spec;
        let n = s.agents.len();
        let grasp = s.plant.payload.as_ref().and_then(|p| p.params(n).ok()).and_then(|p| GraspMatrix::new(&p.grasp).ok());
        let links = grasp.as_ref().map_or(0, |g| g.links().len());
        Recorder {
            record: Record::default(),
            refs: s.agents.iter().map(|a| crate::criteria::references(&a.controller)).collect(),
            grasp,
            internal: vec![0.0; links],
            applied: vec![Vector2::zeros(); n],
            every: every.max(1),
            row: Vec::new(),
            capacity: (scenario.ticks() / every.max(1)) as usize + 2,
        }
    }

    fn push(&mut self, first: bool, name: impl FnOnce() -> String, value: f64) {
        if first {
            self.record.names.push(name());
            self.record.columns.push(Vec::new());
        }
        self.row.push(value);
    }

    fn collect(&mut self, v: &TickView<'_>, first: bool) {
        let t = v.time;
        self.push(first, || "time".into(), t);
        match v.plant {
            PlantModel::Collective { plant, .. } => {
                let st = plant.state();
                let cfg = plant.config();
                if let Some(p) = st.payload {
                    self.push(first, || "payload.x".into(), p.pose.x);
                    self.push(first, || "payload.y".into(), p.pose.y);
                    self.push(first, || "payload.psi".into(), p.pose.z);
                    if let Some(r) = self.refs.first().and_then(|r| r.payload.as_ref()).map(|path| path.pose(t)) {
                        self.push(first, || "payload_ref.x".into(), r.x);
                        self.push(first, || "payload_ref.y".into(), r.y);
                        self.push(first, || "payload_ref.psi".into(), r.z);
                    }
                    if let Some(g) = self.grasp.as_ref() {
                        for (a, f) in self.applied.iter_mut().zip(&plant.report().pin_force_world) {
                            *a = -f;
                        }
                        g.decompose(p.pose.z, &self.applied, &mut self.internal);
                    }
                    for l in 0..self.internal.len() {
                        let f = self.internal[l];
                        let links = self.grasp.as_ref().map(|g| g.links()[l]).unwrap_or((0, 0));
                        self.push(first, || format!("internal.{}-{}", links.0, links.1), f);
                    }
                }
                for (i, a) in st.agents.iter().enumerate() {
                    let pts = positions(&cfg.agents[i], &a.q);
                    for (name, val) in [("x", a.q[0]), ("y", a.q[1]), ("phi", a.q[2]), ("theta1", a.q[5]), ("theta2", a.q[6])] {
                        self.push(first, || format!("agent{i}.{name}"), val);
                    }
                    for (name, p) in [("ee", pts.ee), ("shoulder", pts.shoulder), ("axle", pts.axle)] {
                        self.push(first, || format!("agent{i}.{name}.x"), p.x);
                        self.push(first, || format!("agent{i}.{name}.y"), p.y);
                    }
                    if let Some((r, point)) = self.refs[i].base.as_ref().map(|(path, point)| (path.position(t), *point)) {
                        let label = if point == BasePoint::Shoulder { "shoulder" } else { "axle" };
                        self.push(first, || format!("agent{i}.{label}_ref.x"), r.x);
                        self.push(first, || format!("agent{i}.{label}_ref.y"), r.y);
                    }
                    if let (Some(r), Some(pl)) = (self.refs[i].payload.as_ref().map(|path| path.pose(t)), cfg.payload.as_ref()) {
                        let ee = Vector2::new(r.x, r.y) + rotation(r.z) * pl.grasp[i];
                        self.push(first, || format!("agent{i}.ee_ref.x"), ee.x);
                        self.push(first, || format!("agent{i}.ee_ref.y"), ee.y);
                    }
                    if cfg.payload.is_none() {
                        if let Some(r) = self.refs[i].ee.as_ref().map(|path| path.position(t)) {
                            self.push(first, || format!("agent{i}.ee_ref.x"), r.x);
                            self.push(first, || format!("agent{i}.ee_ref.y"), r.y);
                        }
                    }
                    let f = plant.report().pin_force_world[i];
                    self.push(first, || format!("agent{i}.pin_force.x"), f.x);
                    self.push(first, || format!("agent{i}.pin_force.y"), f.y);
                }
            }
            PlantModel::Unicycles { robots, .. } => {
                for (i, r) in robots.iter().enumerate() {
                    let p = r.pose();
                    self.push(first, || format!("agent{i}.x"), p.x);
                    self.push(first, || format!("agent{i}.y"), p.y);
                    self.push(first, || format!("agent{i}.phi"), p.phi);
                    if let Some(r) = self.refs[i].tracking.as_ref().map(|path| path.position(t)) {
                        self.push(first, || format!("agent{i}.ref.x"), r.x);
                        self.push(first, || format!("agent{i}.ref.y"), r.y);
                    }
                }
            }
            PlantModel::Arm { arm, .. } => {
                let q = arm.q();
                let qd = arm.qd();
                let ee = arm.points().ee;
                let f = arm.contact_force();
                for (name, val) in [
                    ("q1", q.x),
                    ("q2", q.y),
                    ("qd1", qd.x),
                    ("qd2", qd.y),
                    ("ee.x", ee.x),
                    ("ee.y", ee.y),
                    ("contact.x", f.x),
                    ("contact.y", f.y),
                ] {
                    self.push(first, || format!("agent0.{name}"), val);
                }
            }
        }
        // What each agent observed, so `cohort replay` can feed it to the controllers again.
        for (i, sensing) in v.sensing.iter().enumerate() {
            let (values, len) = sensing.values();
            for (k, &val) in values.iter().take(len).enumerate() {
                self.push(first, || format!("agent{i}.sensed[{k}]"), val);
            }
            let p = v.seen[i];
            let pv = p.map_or([f64::NAN; 11], |p| {
                [
                    p.tick as f64,
                    p.pose[0],
                    p.pose[1],
                    p.pose[2],
                    p.velocity[0],
                    p.velocity[1],
                    p.ee[0],
                    p.ee[1],
                    p.ee_velocity[0],
                    p.ee_velocity[1],
                    f64::from(u8::from(p.healthy)),
                ]
            });
            for (k, &val) in pv.iter().enumerate() {
                self.push(first, || format!("agent{i}.published[{k}]"), val);
            }
        }
        for (i, c) in v.applied.iter().enumerate() {
            for k in 0..v.plant.command_kind().len() {
                let val = c.map_or(0.0, |c| c.values[k]);
                self.push(first, || format!("agent{i}.command[{k}]"), val);
            }
            self.push(first, || format!("agent{i}.safe"), if v.safe[i] { 1.0 } else { 0.0 });
            self.push(first, || format!("agent{i}.fresh"), if v.fresh[i] { 1.0 } else { 0.0 });
        }
    }
}

impl Observer for Recorder {
    fn on_tick(&mut self, v: &TickView<'_>) {
        if !v.tick.is_multiple_of(self.every) {
            return;
        }
        let first = self.record.names.is_empty();
        self.row.clear();
        self.collect(v, first);
        if first {
            for col in self.record.columns.iter_mut() {
                col.reserve(self.capacity);
            }
        }
        for (col, val) in self.record.columns.iter_mut().zip(&self.row) {
            col.push(*val);
        }
    }
}

/// Several observers at once (metrics and a recorder, say).
pub struct Both<'a, A: Observer, B: Observer>(pub &'a mut A, pub &'a mut B);

impl<A: Observer, B: Observer> Observer for Both<'_, A, B> {
    fn on_tick(&mut self, v: &TickView<'_>) {
        self.0.on_tick(v);
        self.1.on_tick(v);
    }
}
