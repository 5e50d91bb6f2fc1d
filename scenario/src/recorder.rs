//! Builds a run's [`Record`] tick by tick from the closed loop's view: the true state, the
//! references, the commands applied and the forces (the plant process writes the same columns).

use crate::closed_loop::{Observer, TickView};
use crate::criteria::References;
use crate::record_schema::{self, PUBLISHED_LEN};
use crate::Scenario;
use cohort_agents::payload::GraspMatrix;
use cohort_plant::geometry::rotation;
use cohort_plant::hosted::PlantModel;
use cohort_plant::wmm::positions;
pub use cohort_record::{Column, Record};
use nalgebra::Vector2;

/// Where a recorder's rows go: kept in memory ([`Record`]), or streamed to disk by the
/// caller's sink (a real-time process's flight recorder).
pub trait RowSink {
    fn row(&mut self, row: &[f64]);
}

impl RowSink for Record {
    fn row(&mut self, row: &[f64]) {
        for (col, val) in self.columns.iter_mut().zip(row) {
            col.push(*val);
        }
    }
}

/// The flight recorder: rows queued for the writer thread (a full ring drops and counts).
impl RowSink for cohort_record::RecordStream {
    fn row(&mut self, row: &[f64]) {
        self.push(row);
    }
}

/// Records every tick of a closed loop into its sink.
pub struct Recorder<S: RowSink = Record> {
    pub sink: S,
    width: usize,
    refs: Vec<References>,
    grasp: Option<GraspMatrix>,
    internal: Vec<f64>,
    applied: Vec<Vector2<f64>>,
    /// Keep one tick in `every` (1: all).
    every: u64,
    row: Vec<f64>,
}

fn grasp_of(scenario: &Scenario) -> Option<GraspMatrix> {
    let s = &scenario.spec;
    s.plant.payload.as_ref().and_then(|p| p.params(s.agents.len()).ok()).and_then(|p| GraspMatrix::new(&p.grasp).ok())
}

fn refs_of(scenario: &Scenario) -> Vec<References> {
    scenario.spec.agents.iter().map(|a| crate::criteria::references(&a.controller)).collect()
}

/// The record's columns for `scenario`, with their units (what a streaming sink is created with).
pub fn columns(scenario: &Scenario) -> Vec<Column> {
    let grasp = grasp_of(scenario);
    record_schema::columns(&scenario.spec, &refs_of(scenario), grasp.as_ref().map_or(&[][..], |g| g.links()))
}

/// Everything a streamed record of `scenario` holds: its columns and the 3D scene derived
/// from them, its log times starting now.
pub fn layout(scenario: &Scenario) -> cohort_record::RecordLayout {
    let mut l = cohort_record::RecordLayout::new(&scenario.spec.id, columns(scenario));
    l.derived = crate::scene::channels(scenario);
    l
}

impl Recorder<Record> {
    /// Keeps the record in memory (grows with the run: for in-process runs).
    pub fn new(scenario: &Scenario, every: u64) -> Self {
        let names: Vec<String> = columns(scenario).into_iter().map(|c| c.name).collect();
        let record = Record { columns: names.iter().map(|_| Vec::new()).collect(), names };
        Recorder::with_sink(scenario, every, record)
    }

    pub fn record(&self) -> &Record {
        &self.sink
    }
}

impl<S: RowSink> Recorder<S> {
    /// Sends every recorded row (columns in [`columns`] order) to `sink`.
    pub fn with_sink(scenario: &Scenario, every: u64, sink: S) -> Self {
        let s = &scenario.spec;
        let n = s.agents.len();
        let grasp = grasp_of(scenario);
        let links = grasp.as_ref().map_or(0, |g| g.links().len());
        let refs = refs_of(scenario);
        let width = record_schema::columns(s, &refs, grasp.as_ref().map_or(&[][..], |g| g.links())).len();
        Recorder {
            sink,
            width,
            refs,
            grasp,
            internal: vec![0.0; links],
            applied: vec![Vector2::zeros(); n],
            every: every.max(1),
            row: Vec::with_capacity(width),
        }
    }

    /// The sink, once recording is over.
    pub fn into_sink(self) -> S {
        self.sink
    }

    /// The next value of the row being built, in [`record_schema::columns`] order.
    fn push(&mut self, value: f64) {
        self.row.push(value);
    }

    fn collect(&mut self, v: &TickView<'_>) {
        let t = v.time;
        self.push(t);
        match v.plant {
            PlantModel::Collective { plant, .. } => {
                let st = plant.state();
                let cfg = plant.config();
                if let Some(p) = st.payload {
                    self.push(p.pose.x);
                    self.push(p.pose.y);
                    self.push(p.pose.z);
                    if let Some(r) = self.refs.first().and_then(|r| r.payload.as_ref()).map(|path| path.pose(t)) {
                        self.push(r.x);
                        self.push(r.y);
                        self.push(r.z);
                    }
                    if let Some(g) = self.grasp.as_ref() {
                        for (a, f) in self.applied.iter_mut().zip(&plant.report().pin_force_world) {
                            *a = -f;
                        }
                        g.decompose(p.pose.z, &self.applied, &mut self.internal);
                    }
                    for l in 0..self.internal.len() {
                        self.push(self.internal[l]);
                    }
                }
                for (i, a) in st.agents.iter().enumerate() {
                    let pts = positions(&cfg.agents[i], &a.q);
                    for val in [a.q[0], a.q[1], a.q[2], a.q[5], a.q[6]] {
                        self.push(val);
                    }
                    for p in [pts.ee, pts.shoulder, pts.axle] {
                        self.push(p.x);
                        self.push(p.y);
                    }
                    if let Some(r) = self.refs[i].base.as_ref().map(|(path, _)| path.position(t)) {
                        self.push(r.x);
                        self.push(r.y);
                    }
                    if let (Some(r), Some(pl)) = (self.refs[i].payload.as_ref().map(|path| path.pose(t)), cfg.payload.as_ref()) {
                        let ee = Vector2::new(r.x, r.y) + rotation(r.z) * pl.grasp[i];
                        self.push(ee.x);
                        self.push(ee.y);
                    }
                    if cfg.payload.is_none() {
                        if let Some(r) = self.refs[i].ee.as_ref().map(|path| path.position(t)) {
                            self.push(r.x);
                            self.push(r.y);
                        }
                    }
                    let f = plant.report().pin_force_world[i];
                    self.push(f.x);
                    self.push(f.y);
                }
            }
            PlantModel::Unicycles { robots, .. } => {
                for (i, r) in robots.iter().enumerate() {
                    let p = r.pose();
                    self.push(p.x);
                    self.push(p.y);
                    self.push(p.phi);
                    if let Some(r) = self.refs[i].tracking.as_ref().map(|path| path.position(t)) {
                        self.push(r.x);
                        self.push(r.y);
                    }
                }
            }
            PlantModel::Arm { arm, .. } => {
                let (q, qd, ee, f) = (arm.q(), arm.qd(), arm.points().ee, arm.contact_force());
                for val in [q.x, q.y, qd.x, qd.y, ee.x, ee.y, f.x, f.y] {
                    self.push(val);
                }
            }
        }
        for (i, sensing) in v.sensing.iter().enumerate() {
            let (values, len) = sensing.values();
            for &val in values.iter().take(len) {
                self.push(val);
            }
            let pv = v.seen[i].map_or([f64::NAN; PUBLISHED_LEN], |p| p.values());
            for val in pv {
                self.push(val);
            }
        }
        for (i, c) in v.applied.iter().enumerate() {
            for k in 0..v.plant.command_kind().len() {
                self.push(c.map_or(0.0, |c| c.values[k]));
            }
            self.push(if v.safe[i] { 1.0 } else { 0.0 });
            self.push(if v.fresh[i] { 1.0 } else { 0.0 });
            self.push(if v.refused[i] { 1.0 } else { 0.0 });
            self.push(if v.saturated[i] { 1.0 } else { 0.0 });
            self.push(f64::from(v.lost[i].count_ones()));
            self.push(f64::from(v.out[i]));
        }
    }
}

impl<S: RowSink> Observer for Recorder<S> {
    fn on_tick(&mut self, v: &TickView<'_>) {
        if !v.tick.is_multiple_of(self.every) {
            return;
        }
        self.row.clear();
        self.collect(v);
        // The schema was named from the scenario; a row that does not fit it is a bug here.
        assert_eq!(self.row.len(), self.width, "a record row does not match the record's schema");
        self.sink.row(&self.row);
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
