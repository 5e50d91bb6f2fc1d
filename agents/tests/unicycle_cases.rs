//! Case studies S1–S4 (docs/scenarios.md, The shipped cases) in closed loop with the plant's
//! exact unicycle, 1 ms period, lock-step. Tick order as in docs/architecture.md: at tick k every
//! robot reads its pose (state k) and the others' positions as published at tick k − 1, computes
//! its command, and that command is applied from k + 1 to k + 2; over [k, k + 1] the previous
//! command holds (zero at k = 0).

use cohort_agents::reference::{Path, PointPath, Signal};
use cohort_agents::unicycle::formation::slot;
use cohort_agents::unicycle::{
    Avoidance, FormationConfig, FormationController, LawSpec, StaticObstacle, TrackingController, TrackingLaw, UnicycleCommand,
};
use cohort_plant::unicycle::{Unicycle, UnicycleLimits, UnicyclePose, UnicycleStep};
use nalgebra::{Vector2, Vector3};
use std::f64::consts::PI;

const T: f64 = 1e-3;
/// Limits for every case: within what small lab robots do; the controller must live with them.
const V_MAX: f64 = 2.0;
const OMEGA_MAX: f64 = 3.0;

fn robot(x: f64, y: f64, phi: f64) -> Unicycle {
    Unicycle::new(UnicyclePose::new(x, y, phi), UnicycleLimits::new(Some(V_MAX), Some(OMEGA_MAX)).unwrap()).unwrap()
}

fn vec3(p: UnicyclePose) -> Vector3<f64> {
    Vector3::new(p.x, p.y, p.phi)
}

/// `centre + radius (cos(rate t + phase), sin(rate t + phase))`.
fn circle(cx: f64, cy: f64, radius: f64, rate: f64, phase: f64) -> PointPath {
    Path([Signal::constant(cx).with_wave(radius, rate, phase + PI / 2.0), Signal::constant(cy).with_wave(radius, rate, phase)])
}

/// One robot's controller as the loop sees it: time, own pose, the others' published positions
/// and poses (in robot order, own slot excluded).
type Agent<'a> = Box<dyn FnMut(f64, Vector3<f64>, &[Vector2<f64>], &[Vector3<f64>]) -> UnicycleCommand + 'a>;

/// Runs the lock-step loop; `observe(k, t, states k, commands computed at k, steps applied over [k, k+1])`.
fn simulate(
    robots: &mut [Unicycle],
    agents: &mut [Agent<'_>],
    ticks: usize,
    mut observe: impl FnMut(usize, f64, &[UnicyclePose], &[UnicycleCommand], &[UnicycleStep]),
) {
    let n = robots.len();
    let mut held = vec![UnicycleCommand::default(); n];
    // Nothing is published before tick 0: the others are seen where they start.
    let mut published: Vec<UnicyclePose> = robots.iter().map(|r| r.pose()).collect();
    let mut others_pos = Vec::with_capacity(n);
    let mut others_pose = Vec::with_capacity(n);
    for k in 0..ticks {
        let t = k as f64 * T;
        let states: Vec<UnicyclePose> = robots.iter().map(|r| r.pose()).collect();
        let mut commands = Vec::with_capacity(n);
        for i in 0..n {
            others_pos.clear();
            others_pose.clear();
            for (_, p) in published.iter().enumerate().filter(|(j, _)| *j != i) {
                others_pos.push(p.position());
                others_pose.push(vec3(*p));
            }
            commands.push(agents[i](t, vec3(states[i]), &others_pos, &others_pose));
        }
        let applied: Vec<UnicycleStep> = robots.iter_mut().zip(&held).map(|(r, c)| r.step(c.v, c.omega, T)).collect();
        observe(k, t, &states, &commands, &applied);
        held = commands;
        published = states;
    }
}

fn within_limits(s: &UnicycleStep) -> bool {
    s.v.abs() <= V_MAX && s.omega.abs() <= OMEGA_MAX && !s.rejected
}

/// S1 and S2's reference (thesis §5.2): radius 6 about (6, 6), counter-clockwise, π/30 rad/s.
fn s1_path() -> PointPath {
    circle(6.0, 6.0, 6.0, PI / 30.0, 0.0)
}

/// S1 gains: `K = 20` keeps the lag `0.63 m/s / K ≈ 3 cm` under the 5 cm bar; `K_θ = 10`.
fn s1_law() -> LawSpec {
    LawSpec::with_gains(20.0, 10.0)
}

#[test]
fn s1_circle_tracking() {
    let mut controller = TrackingController::from_parts(s1_path(), TrackingLaw::new(s1_law(), vec![], None).unwrap()).unwrap();
    let path = s1_path();
    let mut robots = [robot(0.0, 0.0, PI / 3.0)];
    let mut agents: Vec<Agent> = vec![Box::new(|t, pose, n, _| controller.step(t, pose, n))];
    let (mut worst_after_30, mut clipped_after_30, mut outside_limits) = (0.0f64, 0usize, 0usize);
    let mut converged_at = f64::NAN;
    simulate(&mut robots, &mut agents, 60_000, |_, t, states, commands, applied| {
        let e = (states[0].position() - path.position(t)).norm();
        if t >= 30.0 {
            worst_after_30 = worst_after_30.max(e);
            let c = commands[0];
            if c.v.abs() > V_MAX || c.omega.abs() > OMEGA_MAX {
                clipped_after_30 += 1;
            }
        }
        if e >= 0.05 {
            converged_at = f64::NAN;
        } else if converged_at.is_nan() {
            converged_at = t;
        }
        if !within_limits(&applied[0]) {
            outside_limits += 1;
        }
    });
    eprintln!("S1: worst error for t >= 30 s {worst_after_30:.4} m; error < 5 cm from t = {converged_at:.3} s on; commands over the limits after 30 s: {clipped_after_30}");
    assert!(worst_after_30 < 0.05, "S1 error after 30 s {worst_after_30}");
    assert_eq!(outside_limits, 0);
    assert_eq!(clipped_after_30, 0, "S1 steady state must not lean on the saturation");
}

/// S2's obstacle (thesis Fig 32): at (5, 10), detection radius 4, avoidance radius 2.
fn s2_obstacle() -> StaticObstacle {
    StaticObstacle { centre: Vector2::new(5.0, 10.0), region: Avoidance::new(4.0, 2.0, 1.0, 1.0).unwrap() }
}

/// S2 runs S1's gains: the obstacle needs no retuning, the barrier does the work.
#[test]
fn s2_static_obstacle() {
    let obstacle = s2_obstacle();
    let law = TrackingLaw::new(s1_law(), vec![obstacle], None).unwrap();
    let mut controller = TrackingController::from_parts(s1_path(), law).unwrap();
    let path = s1_path();
    let mut robots = [robot(0.0, 0.0, PI / 3.0)];
    let mut agents: Vec<Agent> = vec![Box::new(|t, pose, n, _| controller.step(t, pose, n))];
    let (mut min_distance, mut ref_inside, mut ref_left_at, mut back_at) = (f64::INFINITY, false, f64::NAN, f64::NAN);
    let (mut worst_inside, mut error_at_exit, mut outside_limits) = (0.0f64, f64::NAN, 0usize);
    // One lap: the reference is inside the detection region from about 10.4 s to 24.3 s.
    simulate(&mut robots, &mut agents, 60_000, |_, t, states, _, applied| {
        let p = states[0].position();
        min_distance = min_distance.min((p - obstacle.centre).norm());
        let e = (p - path.position(t)).norm();
        if (path.position(t) - obstacle.centre).norm() < 4.0 {
            ref_inside = true;
            worst_inside = worst_inside.max(e);
        } else if ref_inside {
            ref_inside = false;
            ref_left_at = t;
            error_at_exit = e;
        }
        // The last time the error came (and then stayed) under 5 cm after the exit.
        if !ref_left_at.is_nan() {
            if e >= 0.05 {
                back_at = f64::NAN;
            } else if back_at.is_nan() {
                back_at = t;
            }
        }
        outside_limits += !within_limits(&applied[0]) as usize;
    });
    eprintln!(
        "S2: min distance to the obstacle {min_distance:.4} m (avoidance radius 2); worst error while the reference is \
         detected {worst_inside:.3} m; reference out at {ref_left_at:.3} s with error {error_at_exit:.4} m; error < 5 cm \
         for good {:.3} s later",
        back_at - ref_left_at
    );
    assert!(min_distance > 2.0, "S2 entered the avoidance radius: {min_distance}");
    assert!(min_distance < 4.0, "S2 must actually enter the detection region");
    assert!(back_at - ref_left_at <= 15.0, "S2 took {} s to regain the path", back_at - ref_left_at);
    assert_eq!(outside_limits, 0);
}

/// S3's references (thesis §5.3): circles of radius 5 about (5, 15) and (15, 15), both at π/30
/// rad/s, tangent at (10, 15), which both pass at t = 30 s heading in opposite directions.
fn s3_paths() -> [PointPath; 2] {
    [circle(5.0, 15.0, 5.0, PI / 30.0, PI), circle(15.0, 15.0, 5.0, PI / 30.0, 0.0)]
}

/// S3 keeps S1's gains; the thesis gives no radii: detection 2 m, avoidance 1 m around each robot.
#[test]
fn s3_head_on_robots() {
    let paths = s3_paths();
    let region = Avoidance::new(2.0, 1.0, 1.0, 1.0).unwrap();
    let mut controllers: Vec<TrackingController> = paths
        .iter()
        .map(|p| TrackingController::from_parts(p.clone(), TrackingLaw::new(s1_law(), vec![], Some(region)).unwrap()).unwrap())
        .collect();
    // Each starts on its own circle, facing along it.
    let mut robots = [robot(0.0, 15.0, -PI / 2.0), robot(20.0, 15.0, PI / 2.0)];
    let (c0, c1) = controllers.split_at_mut(1);
    let mut agents: Vec<Agent> = vec![Box::new(|t, pose, n, _| c0[0].step(t, pose, n)), Box::new(|t, pose, n, _| c1[0].step(t, pose, n))];
    let (mut min_gap, mut worst_late, mut worst_meet) = (f64::INFINITY, [0.0f64; 2], [0.0f64; 2]);
    let mut outside_limits = 0usize;
    simulate(&mut robots, &mut agents, 70_000, |_, t, states, _, applied| {
        min_gap = min_gap.min((states[0].position() - states[1].position()).norm());
        for i in 0..2 {
            let e = (states[i].position() - paths[i].position(t)).norm();
            if t >= 45.0 {
                worst_late[i] = worst_late[i].max(e);
            } else if t >= 20.0 {
                worst_meet[i] = worst_meet[i].max(e);
            }
            if !within_limits(&applied[i]) {
                outside_limits += 1;
            }
        }
    });
    eprintln!("S3: min robot distance {min_gap:.4} m (avoidance radius 1); worst errors 20–45 s {worst_meet:.3?} m, after 45 s {worst_late:.4?} m");
    assert!(min_gap > 1.0, "S3 robots closer than the avoidance radius: {min_gap}");
    assert!(min_gap < 2.0, "S3 robots must actually meet inside each other's detection region");
    assert!(worst_late.iter().all(|e| *e < 0.05));
    assert_eq!(outside_limits, 0);
}

/// S4's formation as configured: the follower holds a slot 2 m to the leader's left (a line
/// abreast, outside the 1 m detection radius so the slot itself is never repelled).
const S4_FOLLOWER: &str = r#"
anchor = "leader"
offset = [0.0, 2.0]
law = { k = 20.0, k_theta = 10.0 }
neighbours = { detection_radius = 1.0, avoidance_radius = 0.5 }
"#;

#[test]
fn s4_leader_follower_line() {
    let region = Avoidance::new(1.0, 0.5, 1.0, 1.0).unwrap();
    // The leader drives along the x axis at 0.5 m/s.
    let line = Path([Signal::line(0.0, 0.5), Signal::constant(0.0)]);
    let mut leader = TrackingController::from_parts(line, TrackingLaw::new(s1_law(), vec![], Some(region)).unwrap()).unwrap();
    let config: FormationConfig = toml::from_str(S4_FOLLOWER).unwrap();
    let mut follower = FormationController::new(&config).unwrap();
    let offset = follower.offset();
    // The follower starts ahead of the leader, facing it: it must turn, pass it and fall in.
    let mut robots = [robot(-1.0, -1.0, 0.5), robot(2.0, 0.3, 3.0)];
    let mut agents: Vec<Agent> =
        vec![Box::new(|t, pose, n, _| leader.step(t, pose, n)), Box::new(|t, pose, n, others| follower.step(t, pose, n, Some(others[0])))];
    let (mut worst_after_20, mut min_gap, mut outside_limits) = (0.0f64, f64::INFINITY, 0usize);
    let mut converged_at = f64::NAN;
    simulate(&mut robots, &mut agents, 40_000, |_, t, states, _, applied| {
        let e = (states[1].position() - slot(states[0].position(), states[0].phi, offset)).norm();
        if t >= 20.0 {
            worst_after_20 = worst_after_20.max(e);
        }
        if e >= 0.05 {
            converged_at = f64::NAN;
        } else if converged_at.is_nan() {
            converged_at = t;
        }
        min_gap = min_gap.min((states[0].position() - states[1].position()).norm());
        outside_limits += applied.iter().filter(|s| !within_limits(s)).count();
    });
    eprintln!("S4: worst formation error for t >= 20 s {worst_after_20:.4} m; < 5 cm from {converged_at:.3} s on; min robot distance {min_gap:.3} m");
    assert!(worst_after_20 < 0.05, "S4 formation error after 20 s {worst_after_20}");
    assert!(min_gap > 0.5 && min_gap < 1.0, "S4 must pass through the detection region: {min_gap}");
    assert_eq!(outside_limits, 0);
}

/// Thesis Fig 30c: the reference drives straight through an obstacle dead ahead, so pull and
/// push stay exactly opposite. Without the tie-break the robot is stuck behind the obstacle for
/// good; with it, it swerves, passes and catches up.
fn obstacle_dead_ahead(deadlock_turn: f64) -> (f64, f64, f64) {
    let mut spec = s1_law();
    spec.deadlock_turn = deadlock_turn;
    let obstacle = StaticObstacle { centre: Vector2::zeros(), region: Avoidance::new(2.0, 1.0, 1.0, 1.0).unwrap() };
    let path = Path([Signal::line(-5.0, 0.5), Signal::constant(0.0)]);
    let mut controller = TrackingController::from_parts(path.clone(), TrackingLaw::new(spec, vec![obstacle], None).unwrap()).unwrap();
    let mut robots = [robot(-5.0, 0.0, 0.0)];
    let mut agents: Vec<Agent> = vec![Box::new(|t, pose, n, _| controller.step(t, pose, n))];
    let (mut min_distance, mut final_x, mut worst_late) = (f64::INFINITY, 0.0, 0.0f64);
    simulate(&mut robots, &mut agents, 40_000, |_, t, states, _, _| {
        let p = states[0].position();
        min_distance = min_distance.min(p.norm());
        final_x = p.x;
        if t >= 30.0 {
            worst_late = worst_late.max((p - path.position(t)).norm());
        }
    });
    (min_distance, final_x, worst_late)
}

#[test]
fn head_on_deadlock_is_broken() {
    let (stuck_min, stuck_x, _) = obstacle_dead_ahead(0.0);
    let (min_distance, final_x, worst_late) = obstacle_dead_ahead(LawSpec::with_gains(1.0, 1.0).deadlock_turn);
    eprintln!("Fig 30c: without tie-break stuck at x = {stuck_x:.3} (min distance {stuck_min:.3}); with it min distance {min_distance:.3}, error after 30 s {worst_late:.4} m");
    assert!(stuck_x < -1.0, "without the tie-break the robot should be held behind the obstacle");
    assert!(min_distance > 1.0 && final_x > 10.0 && worst_late < 0.05);
}

/// The warning of docs/control.md, Unicycle tracking with collision avoidance, about
/// Assumption 2, checked: on S2 a frozen reference inside the detection region holds the robot
/// at an equilibrium of `e + ∇V_a = 0` for good.
#[test]
fn assumption_2_traps_s2() {
    let obstacle = s2_obstacle();
    let mut spec = s1_law();
    spec.freeze_in_detection = true;
    let mut controller = TrackingController::from_parts(s1_path(), TrackingLaw::new(spec, vec![obstacle], None).unwrap()).unwrap();
    let mut robots = [robot(0.0, 0.0, PI / 3.0)];
    let mut agents: Vec<Agent> = vec![Box::new(|t, pose, n, _| controller.step(t, pose, n))];
    let (mut at_20, mut travel_after_20, mut last) = (None, 0.0f64, Vector2::zeros());
    simulate(&mut robots, &mut agents, 90_000, |_, t, states, _, _| {
        let p = states[0].position();
        if t >= 20.0 {
            let start = *at_20.get_or_insert(p);
            travel_after_20 = travel_after_20.max((p - start).norm());
        }
        last = p;
    });
    let d = (last - obstacle.centre).norm();
    eprintln!("Assumption 2 on S2: moved {travel_after_20:.2e} m after t = 20 s, resting {d:.3} m from the obstacle");
    assert!(travel_after_20 < 1e-3 && d < 4.0);
}
