//! The pass criteria (docs/scenarios.md, `[criteria]`), measured on the plant's true state
//! (never on what the controllers believe) against the references the scenario defines.

use crate::closed_loop::{Observer, TickView};
pub use crate::degradation::{Degradation, DegradationLog, Divergence};
use crate::{CriteriaSpec, ObstacleZone, Scenario};
use cohort_agents::controllers::ControllerSpec;
use cohort_agents::payload::GraspMatrix;
use cohort_agents::reference::{PointPath, PosePath};
use cohort_plant::geometry::rotation;
use cohort_plant::hosted::PlantModel;
use cohort_plant::wmm::positions;
use nalgebra::Vector2;

/// Which point of a robot a base reference or a distance criterion is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BasePoint {
    /// The shoulder (look-ahead point `P_a`).
    Shoulder,
    /// The axle centre: the point the unicycle model of the base moves.
    Axle,
}

/// The references one agent's controller was given, as the metrics need them.
#[derive(Debug, Clone, Default)]
pub struct References {
    pub payload: Option<PosePath>,
    pub base: Option<(PointPath, BasePoint)>,
    pub ee: Option<PointPath>,
    /// A unicycle's (or a WMM base's) own tracking reference.
    pub tracking: Option<PointPath>,
    pub internal_force: Option<f64>,
    /// Contact force set-point (the force the arm should push with), N.
    pub contact_force: Option<f64>,
    /// Formation slot: the leader's index and this robot's offset in the leader's frame.
    pub formation: Option<(usize, Vector2<f64>)>,
}

/// One criterion's verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct CriterionResult {
    pub name: &'static str,
    pub measured: f64,
    pub bound: f64,
    /// `true`: measured must stay at or below bound; `false`: at or above.
    pub upper: bool,
    pub passed: bool,
    pub unit: &'static str,
    /// Why the criterion could not be judged (its window lies beyond the run's end): then it
    /// neither passes nor fails the run, and says so.
    pub not_judged: Option<String>,
}

impl std::fmt::Display for CriterionResult {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if let Some(why) = &self.not_judged {
            return write!(f, "{:<28} not judged: {why}", self.name);
        }
        let op = if self.upper { "<=" } else { ">=" };
        let verdict = if self.passed { "pass" } else { "FAIL" };
        write!(f, "{:<28} {:>12.4e} {op} {:<10.4e} {:<4} {verdict}", self.name, self.measured, self.bound, self.unit)
    }
}

/// Running maxima and minima of every configured criterion.
pub struct Metrics {
    spec: CriteriaSpec,
    degradation: DegradationLog,
    refs: Vec<References>,
    obstacles: Vec<ObstacleZone>,
    grasp: Option<GraspMatrix>,
    internal: Vec<f64>,
    applied: Vec<Vector2<f64>>,
    period: f64,
    kills: Vec<(u64, usize)>,
    payload_error: f64,
    base_error: f64,
    ee_error: f64,
    internal_dev: f64,
    tracking_error: f64,
    formation_error: f64,
    obstacle_distance: f64,
    robot_distance: f64,
    speed_excess: f64,
    last_pose: Vec<Option<[f64; 3]>>,
    /// Recovery: time the reference last left every detection region, and the worst error
    /// seen after `exit + within` while still outside.
    inside_since_exit: bool,
    exit_time: Option<f64>,
    recovery_error: f64,
    exits: u32,
    /// Contact (S9): first touch, contact lost after it, steady-state window error, overshoot.
    touched_at: Option<f64>,
    contact_lost: u32,
    force_error: f64,
    overshoot: f64,
    /// Fault (S11): detection latency per kill, error over the whole run and after recovery.
    detection: Vec<Option<u64>>,
    error_throughout: f64,
    error_after_recovery: f64,
    duration: f64,
    /// Simulated time of the last tick seen: a bound whose window the run never reached
    /// was not measured, and does not pass.
    last_t: f64,
}

fn world_point(path: &PointPath, t: f64) -> Vector2<f64> {
    path.position(t)
}

impl Metrics {
    pub fn new(scenario: &Scenario) -> Self {
        let s = &scenario.spec;
        let n = s.agents.len();
        let refs: Vec<References> = s.agents.iter().map(|a| crate::criteria::references(&a.controller)).collect();
        let grasp = s.plant.payload.as_ref().and_then(|p| p.params(n).ok()).and_then(|p| GraspMatrix::new(&p.grasp).ok());
        let links = grasp.as_ref().map_or(0, |g| g.links().len());
        let mut kills: Vec<(u64, usize)> = s.faults.iter().map(|f| (f.tick(s.period), f.agent)).collect();
        kills.sort();
        Metrics {
            spec: s.criteria.clone(),
            degradation: DegradationLog::new(scenario),
            refs,
            obstacles: s.obstacles.clone(),
            grasp,
            internal: vec![0.0; links],
            applied: vec![Vector2::zeros(); n],
            period: s.period,
            detection: vec![None; kills.len()],
            kills,
            payload_error: 0.0,
            base_error: 0.0,
            ee_error: 0.0,
            internal_dev: 0.0,
            tracking_error: 0.0,
            formation_error: 0.0,
            obstacle_distance: f64::INFINITY,
            robot_distance: f64::INFINITY,
            speed_excess: 0.0,
            last_pose: vec![None; n],
            inside_since_exit: false,
            exit_time: None,
            recovery_error: 0.0,
            exits: 0,
            touched_at: None,
            contact_lost: 0,
            force_error: 0.0,
            overshoot: 0.0,
            error_throughout: 0.0,
            error_after_recovery: 0.0,
            duration: s.duration,
            last_t: f64::NEG_INFINITY,
        }
    }

    /// Takes `other`'s measurements so far (metrics of the same scenario) without allocating:
    /// a copy the plant's checkpoint thread can judge while the loop goes on.
    pub fn copy_state_from(&mut self, o: &Metrics) {
        self.degradation.copy_state_from(&o.degradation);
        self.internal.copy_from_slice(&o.internal);
        self.applied.copy_from_slice(&o.applied);
        self.detection.copy_from_slice(&o.detection);
        self.last_pose.copy_from_slice(&o.last_pose);
        (self.payload_error, self.base_error, self.ee_error, self.internal_dev) =
            (o.payload_error, o.base_error, o.ee_error, o.internal_dev);
        (self.tracking_error, self.formation_error, self.obstacle_distance) = (o.tracking_error, o.formation_error, o.obstacle_distance);
        (self.robot_distance, self.speed_excess) = (o.robot_distance, o.speed_excess);
        (self.inside_since_exit, self.exit_time, self.recovery_error, self.exits) =
            (o.inside_since_exit, o.exit_time, o.recovery_error, o.exits);
        (self.touched_at, self.contact_lost, self.force_error, self.overshoot) = (o.touched_at, o.contact_lost, o.force_error, o.overshoot);
        (self.error_throughout, self.error_after_recovery, self.last_t) = (o.error_throughout, o.error_after_recovery, o.last_t);
    }

    fn first_fault_time(&self) -> Option<f64> {
        self.kills.first().map(|&(k, _)| k as f64 * self.period)
    }

    fn collective(&mut self, v: &TickView<'_>, t: f64) {
        let PlantModel::Collective { plant, .. } = v.plant else { return };
        let st = plant.state();
        let cfg = plant.config();
        let faulted = self.first_fault_time().is_some_and(|tf| t >= tf);
        if let (Some(p), Some(path)) = (st.payload, self.refs.first().and_then(|r| r.payload.as_ref())) {
            let r = path.pose(t);
            let e = (Vector2::new(p.pose.x, p.pose.y) - Vector2::new(r.x, r.y)).norm();
            if let Some(b) = self.spec.payload_error {
                if t >= b.after && !faulted {
                    self.payload_error = self.payload_error.max(e);
                }
            }
            self.error_throughout = self.error_throughout.max(e);
            if let (Some(fc), Some(tf)) = (self.spec.fault, self.first_fault_time()) {
                if t >= tf + fc.recovery.within {
                    self.error_after_recovery = self.error_after_recovery.max(e);
                }
            }
            if let (Some(g), Some(b)) = (&self.grasp, self.spec.internal_force) {
                if t >= b.after && !faulted {
                    for (a, f) in self.applied.iter_mut().zip(&plant.report().pin_force_world) {
                        *a = -f;
                    }
                    g.decompose(p.pose.z, &self.applied, &mut self.internal);
                    let set = self.refs.first().and_then(|r| r.internal_force).unwrap_or(0.0);
                    for f in &self.internal {
                        self.internal_dev = self.internal_dev.max((f - set).abs());
                    }
                }
            }
            if let Some(b) = self.spec.ee_error {
                if t >= b.after {
                    for (i, a) in st.agents.iter().enumerate() {
                        if v.safe[i] {
                            continue;
                        }
                        let ee = positions(&cfg.agents[i], &a.q).ee;
                        let target =
                            Vector2::new(r.x, r.y) + rotation(r.z) * cfg.payload.as_ref().map_or(Vector2::zeros(), |pl| pl.grasp[i]);
                        self.ee_error = self.ee_error.max((ee - target).norm());
                    }
                }
            }
        }
        // Free WMMs (no payload): each EE against its own `References.ee`.
        if let (None, Some(b)) = (st.payload, self.spec.ee_error) {
            if t >= b.after {
                for (i, a) in st.agents.iter().enumerate() {
                    let Some(path) = &self.refs[i].ee else { continue };
                    if !v.safe[i] {
                        self.ee_error = self.ee_error.max((positions(&cfg.agents[i], &a.q).ee - path.position(t)).norm());
                    }
                }
            }
        }
        if let Some(b) = self.spec.base_error {
            if t >= b.after {
                for (i, a) in st.agents.iter().enumerate() {
                    let Some((path, point)) = self.refs[i].base.as_ref() else { continue };
                    if v.safe[i] {
                        continue;
                    }
                    let pts = positions(&cfg.agents[i], &a.q);
                    let p = if *point == BasePoint::Shoulder { pts.shoulder } else { pts.axle };
                    self.base_error = self.base_error.max((p - world_point(path, t)).norm());
                }
            }
        }
    }

    /// The point of robot `i` that distances and tracking are measured on.
    fn robot_point(plant: &PlantModel, i: usize) -> Option<Vector2<f64>> {
        match plant {
            PlantModel::Collective { plant, .. } => Some(positions(&plant.config().agents[i], &plant.state().agents[i].q).axle),
            PlantModel::Unicycles { robots, .. } => Some(robots[i].pose().position()),
            PlantModel::Arm { .. } => None,
        }
    }

    fn mobile(&mut self, v: &TickView<'_>, t: f64) {
        let n = v.safe.len();
        let mut worst_track: f64 = 0.0;
        for i in 0..n {
            let Some(p) = Self::robot_point(v.plant, i) else { return };
            for o in &self.obstacles {
                self.obstacle_distance = self.obstacle_distance.min((p - Vector2::from(o.centre)).norm());
            }
            for j in i + 1..n {
                if let Some(q) = Self::robot_point(v.plant, j) {
                    self.robot_distance = self.robot_distance.min((p - q).norm());
                }
            }
            if let Some(path) = &self.refs[i].tracking {
                let e = (p - path.position(t)).norm();
                worst_track = worst_track.max(e);
                if let Some(b) = self.spec.tracking_error {
                    if t >= b.after {
                        self.tracking_error = self.tracking_error.max(e);
                    }
                }
            }
            if let (PlantModel::Unicycles { robots, .. }, Some((leader, offset)), Some(b)) =
                (v.plant, self.refs[i].formation, self.spec.formation_error)
            {
                let l = robots[leader].pose();
                let slot = l.position() + rotation(l.phi) * offset;
                if t >= b.after {
                    self.formation_error = self.formation_error.max((p - slot).norm());
                }
            }
            if let PlantModel::Unicycles { robots, .. } = v.plant {
                let pose = robots[i].pose();
                let now = [pose.x, pose.y, pose.phi];
                if let Some(prev) = self.last_pose[i] {
                    let speed = ((now[0] - prev[0]).powi(2) + (now[1] - prev[1]).powi(2)).sqrt() / self.period;
                    let turn = (now[2] - prev[2]).abs() / self.period;
                    let l = robots[i].limits();
                    self.speed_excess = self.speed_excess.max(speed - l.v_max() * (1.0 + 1e-9)).max(turn - l.omega_max() * (1.0 + 1e-9));
                }
                self.last_pose[i] = Some(now);
            }
        }
        // Recovery: is any robot's reference inside a detection region now?
        if let Some(rec) = self.spec.recovery {
            let inside = (0..n).any(|i| {
                self.refs[i].tracking.as_ref().is_some_and(|path| {
                    let r = path.position(t);
                    self.obstacles.iter().any(|o| (r - Vector2::from(o.centre)).norm() < o.detection)
                })
            });
            if inside {
                self.inside_since_exit = true;
                self.exit_time = None;
            } else if self.inside_since_exit {
                self.inside_since_exit = false;
                self.exit_time = Some(t);
                self.exits += 1;
            }
            if let Some(te) = self.exit_time {
                if t >= te + rec.within {
                    self.recovery_error = self.recovery_error.max(worst_track);
                }
            }
        }
    }

    fn arm(&mut self, v: &TickView<'_>, t: f64) {
        let (PlantModel::Arm { arm, .. }, Some(c)) = (v.plant, self.spec.contact) else { return };
        let f = -arm.contact_force().x;
        let fd = self.refs.first().and_then(|r| r.contact_force).unwrap_or(0.0);
        if self.touched_at.is_none() && f > 0.0 {
            self.touched_at = Some(t);
        }
        if self.touched_at.is_some() {
            if f <= 0.0 {
                self.contact_lost += 1;
            }
            self.overshoot = self.overshoot.max(f - fd);
            if t >= self.duration - c.window && fd > 0.0 {
                self.force_error = self.force_error.max((f - fd).abs() / fd);
            }
        }
    }

    fn faults(&mut self, v: &TickView<'_>) {
        for (k, &(at, dead)) in self.kills.iter().enumerate() {
            if self.detection[k].is_some() || v.lost_as_of < at {
                continue;
            }
            // Every survivor in control reports it lost (and there is at least one).
            let mut survivors = (0..v.safe.len()).filter(|&i| i != dead && !v.safe[i]).peekable();
            let any = survivors.peek().is_some();
            let everyone = survivors.all(|i| v.lost[i].checked_shr(dead as u32).is_some_and(|m| m & 1 != 0));
            if any && everyone {
                self.detection[k] = Some(v.lost_as_of - at);
            }
        }
    }

    /// Each agent's degraded ticks so far.
    pub fn degradation(&self) -> &[Degradation] {
        self.degradation.agents()
    }

    /// The first tick the state left the floor, if it did.
    pub fn diverged(&self) -> Option<&Divergence> {
        self.degradation.diverged()
    }

    /// Every configured criterion with its measured value and verdict, and, always, the
    /// refused commands and the ticks of control lost (none may be: a refusal or an unplanned
    /// safe state leaves a robot limp).
    pub fn results(&self) -> Vec<CriterionResult> {
        let mut out = Vec::new();
        let last_t = self.last_t;
        // An upper bound, judged from `from` on (`None`: from the start). A window the run never
        // reached is not judged, with the reason (not a NaN that fails): it neither passes nor
        // fails the run.
        let mut upper = |name, from: Option<f64>, measured: f64, bound: f64, unit| {
            let not_judged = from.filter(|&f| last_t < f).map(|f| format!("its window starts at {f} s; the run ended at {last_t:.3} s"));
            let measured = if not_judged.is_some() { f64::NAN } else { measured };
            let passed = not_judged.is_some() || measured <= bound;
            out.push(CriterionResult { name, measured, bound, upper: true, passed, unit, not_judged });
        };
        upper("commands_refused", None, self.degradation.agents().iter().map(|d| d.refused).sum::<u64>() as f64, 0.0, "ticks");
        upper("control_lost", None, self.degradation.control_lost() as f64, self.spec.control_lost.unwrap_or(0.0), "agent-ticks");
        let s = &self.spec;
        if let Some(b) = s.payload_error {
            upper("payload_error", Some(b.after), self.payload_error, b.max, "m");
        }
        if let Some(b) = s.base_error {
            upper("base_error", Some(b.after), self.base_error, b.max, "m");
        }
        if let Some(b) = s.ee_error {
            upper("ee_error", Some(b.after), self.ee_error, b.max, "m");
        }
        if let Some(b) = s.internal_force {
            upper("internal_force_deviation", Some(b.after), self.internal_dev, b.max, "N");
        }
        if let Some(b) = s.tracking_error {
            upper("tracking_error", Some(b.after), self.tracking_error, b.max, "m");
        }
        if let Some(b) = s.formation_error {
            upper("formation_error", Some(b.after), self.formation_error, b.max, "m");
        }
        if let Some(r) = s.recovery {
            upper("recovery_error", None, if self.exits == 0 { f64::INFINITY } else { self.recovery_error }, r.max, "m");
        }
        if s.speed_limits {
            upper("speed_limit_excess", None, self.speed_excess.max(0.0), 0.0, "");
        }
        if let Some(c) = s.contact {
            upper("contact_losses", None, self.contact_lost as f64 + if self.touched_at.is_none() { f64::INFINITY } else { 0.0 }, 0.0, "");
            upper("steady_force_error", None, self.force_error, c.force_error, "");
            upper("force_overshoot", None, self.overshoot, f64::INFINITY, "N");
        }
        if let Some(fc) = s.fault {
            let worst = self.detection.iter().map(|d| d.map_or(f64::INFINITY, |v| v as f64)).fold(0.0, f64::max);
            // Detection needs the run to reach the injected fault; recovery, its window after it.
            let fault_at = self.first_fault_time();
            upper("fault_detection_periods", fault_at, worst, fc.detection_periods as f64, "");
            upper("payload_error_throughout", None, self.error_throughout, fc.payload_error_throughout, "m");
            let recovered = if fault_at.is_some() { self.error_after_recovery } else { f64::NAN };
            upper("payload_error_recovered", fault_at.map(|tf| tf + fc.recovery.within), recovered, fc.recovery.max, "m");
        }
        if let Some(d) = s.obstacle_distance {
            out.push(CriterionResult {
                name: "obstacle_distance",
                measured: self.obstacle_distance,
                bound: d,
                upper: false,
                passed: self.obstacle_distance >= d,
                unit: "m",
                not_judged: None,
            });
        }
        if let Some(d) = s.robot_distance {
            out.push(CriterionResult {
                name: "robot_distance",
                measured: self.robot_distance,
                bound: d,
                upper: false,
                passed: self.robot_distance >= d,
                unit: "m",
                not_judged: None,
            });
        }
        out
    }

    /// `true` when every configured criterion held.
    pub fn passed(&self) -> bool {
        self.results().iter().all(|r| r.passed)
    }
}

impl Observer for Metrics {
    fn on_tick(&mut self, v: &TickView<'_>) {
        let t = v.time;
        self.last_t = t;
        self.collective(v, t);
        self.mobile(v, t);
        self.arm(v, t);
        self.faults(v);
        self.degradation.on_tick(v);
    }
}

/// The references a controller was given, for the scenario's pass criteria (the controller
/// itself knows nothing of criteria).
pub fn references(spec: &ControllerSpec) -> References {
    match spec {
        ControllerSpec::Cooperative(s) => References {
            payload: s.payload_reference.pose("payload_reference").ok(),
            base: s.base_reference.point("base_reference").ok().map(|p| (p, BasePoint::Shoulder)),
            internal_force: Some(s.internal_force),
            ..References::default()
        },
        ControllerSpec::HybridImpedance(c) => References { contact_force: Some(c.f_d), ..References::default() },
        ControllerSpec::UnicycleTracking(c) => References { tracking: c.reference.point("reference").ok(), ..References::default() },
        ControllerSpec::Formation(c) => {
            References { formation: c.leader.map(|l| (l, nalgebra::Vector2::from(c.offset))), ..References::default() }
        }
        ControllerSpec::WmmMotion(s) => References {
            tracking: s.base_reference.point("base_reference").ok(),
            base: s.base_reference.point("base_reference").ok().map(|p| (p, BasePoint::Axle)),
            ee: s.ee_reference.point("ee_reference").ok(),
            ..References::default()
        },
    }
}

#[cfg(test)]
mod copy_tests {
    use super::*;

    /// A copy judges as the original does, for cases that use every kind of measurement.
    #[test]
    fn a_copy_of_the_metrics_gives_the_same_verdict() {
        for case in [
            "s05_two_wmm_bar.toml",
            "s07a_wmm_obstacle_line.toml",
            "s09_force_control.toml",
            "s11_agent_failure.toml",
            "s03_unicycles_head_on.toml",
        ] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(case);
            let scenario = Scenario::load(&path).unwrap();
            let mut sim = crate::closed_loop::ClosedLoop::new(&scenario).unwrap();
            let mut metrics = Metrics::new(&scenario);
            let mut copy = Metrics::new(&scenario);
            for _ in 0..4 {
                let _ = sim.run(1500, &mut metrics);
                copy.copy_state_from(&metrics);
                assert_eq!(format!("{:?}", copy.results()), format!("{:?}", metrics.results()), "{case}");
                assert_eq!(copy.degradation(), metrics.degradation(), "{case}");
            }
        }
    }
}
