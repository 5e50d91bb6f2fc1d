//! WMM motion control (thesis §6.2; docs/control.md, WMM motion control): unit checks of the
//! law's three parts on the plant's own model, and the case studies S7a, S7b and S8 in closed
//! loop, lock-step, against every criterion of their files (docs/scenarios.md, The shipped
//! cases), measured on the plant's true state.

use cohort_agents::controllers::{BuildContext, ControllerSpec};
use cohort_agents::interface::{Observation, Sensing};
use cohort_agents::unicycle::{LawSpec, TrackingLaw, UnicycleCommand};
use cohort_agents::wmm::cooperative::PointReference;
use cohort_agents::wmm::motion::{
    computed_torque, reachable_target, resolve_arm, saturate, wheel_rates, MotionGains, MotionInputs, MotionLaw,
};
use cohort_plant::collective::{Collective, CollectiveConfig, CollectiveState};
use cohort_plant::sensors::WmmObservation;
use cohort_plant::wmm::{dynamics, friction_torque, motion, Coords, WmmState};
use cohort_plant::WmmParams;
use cohort_scenario::closed_loop::ClosedLoop;
use cohort_scenario::criteria::Metrics;
use cohort_scenario::recorder::{Both, Recorder};
use cohort_scenario::Scenario;
use nalgebra::{Vector2, Vector4};
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;

/// Counts this thread's allocations, to show a steady-state tick never touches the heap.
struct Counting;
thread_local! {
    static ALLOCATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

fn gains() -> MotionGains {
    toml::from_str("ee = 5.0\nvelocity = 40.0").unwrap()
}

/// A robot whose model carries friction, so `D ż` is exercised too.
fn model() -> WmmParams {
    WmmParams { friction: [0.02, 0.03, 0.1, 0.05], ..WmmParams::default() }
}

/// Deterministic, varied states (no wheel angle matters, every arm pose away from singular).
fn states() -> Vec<WmmState> {
    (0..6)
        .map(|k| {
            let k = k as f64;
            let mut s = WmmState::at_rest(0.3 * k - 0.5, 0.7 - 0.2 * k, 0.9 * k - 2.0, 0.4 * k - 1.2, 0.8 + 0.3 * k);
            s.zd = Vector4::new(2.0 - k, 0.5 * k - 1.0, 0.3 * k - 0.6, 0.8 - 0.25 * k);
            s
        })
        .collect()
}

fn point(position: Vector2<f64>, velocity: Vector2<f64>) -> PointReference {
    PointReference { position, velocity, acceleration: Vector2::zeros() }
}

fn law() -> MotionLaw {
    let base = TrackingLaw::new(LawSpec::with_gains(6.0, 12.0), Vec::new(), None).unwrap();
    MotionLaw::new(model(), base, gains()).unwrap()
}

fn step(law: &mut MotionLaw, s: &WmmState, t: f64) -> Option<cohort_agents::wmm::motion::MotionOutput> {
    let d = dynamics(law.model(), &s.q, &s.zd);
    let base = point(d.motion.axle.position + Vector2::new(0.3, 0.1), Vector2::new(0.1, 0.05));
    let ee = point(d.ee + Vector2::new(-0.02, 0.03), Vector2::new(0.05, -0.1));
    law.step(&MotionInputs { t, q: &s.q, zd: &s.zd, base_reference: &base, ee_reference: &ee, neighbours: &[] })
}

#[test]
fn inner_loop_reproduces_the_commanded_acceleration_on_the_plant() {
    for s in states() {
        // The torque law alone, against H⁻¹(τ − h − D ż) of the plant's dynamics.
        let d = dynamics(&model(), &s.q, &s.zd);
        let zdd_d = Vector4::new(3.0, -1.5, 0.7, -2.2);
        let tau = computed_torque(&model(), &d, &s.zd, &zdd_d);
        let zdd = d.mass.cholesky().unwrap().solve(&(tau - d.bias - friction_torque(&model(), &s.zd)));
        assert!((zdd - zdd_d).amax() < 1e-9, "{zdd} vs {zdd_d}");

        // The whole law, against the collective plant's own solver for a free robot.
        let mut l = law();
        let out = step(&mut l, &s, 0.0).unwrap();
        let config = CollectiveConfig { agents: vec![model()], ..CollectiveConfig::free(1) };
        let mut plant = Collective::new(config, CollectiveState::free(vec![s])).unwrap();
        let (zdd, _, _) = plant.accelerations(&[out.torque]).unwrap();
        assert!((zdd[0] - out.zdd_d).amax() < 1e-9 * (1.0 + out.zdd_d.amax()), "{} vs {}", zdd[0], out.zdd_d);
    }
}

#[test]
fn arm_resolution_gives_the_commanded_ee_velocity() {
    for s in states() {
        let d = dynamics(&model(), &s.q, &s.zd);
        let wheels = Vector2::new(1.3, -0.4);
        let u = Vector2::new(0.12, -0.07);
        let (arm, sigma) = resolve_arm(&d.jacobian, wheels, u, 0.05, 0.05).unwrap();
        assert!(sigma > 0.05);
        let zd = Vector4::new(wheels.x, wheels.y, arm.x, arm.y);
        assert!((d.jacobian * zd - u).amax() < 1e-12);

        // Inside the law: J ż_ref is the commanded EE velocity (the references are in reach).
        let mut l = law();
        let out = step(&mut l, &s, 0.0).unwrap();
        assert!(!out.out_of_reach && out.sigma_min > 0.05, "{} {}", out.out_of_reach, out.sigma_min);
        assert!((d.jacobian * out.zd_ref - out.ee_command).amax() < 1e-12);
        // The wheel references are the tracking law's (v, ω): the axle moves at v u(φ) and turns at ω.
        let m = motion(&model(), &s.q, &out.zd_ref);
        let heading = Vector2::new(s.q[2].cos(), s.q[2].sin());
        assert!((m.axle.velocity(&out.zd_ref) - heading * out.base.v).amax() < 1e-12);
        assert!(((m.g_base * out.zd_ref)[0] - out.base.omega).abs() < 1e-12);
    }
    // Stretched arm: damped, bounded, still finite.
    let q = Coords::from([0.0, 0.0, 0.3, 0.0, 0.0, 0.4, 1e-4]);
    let d = dynamics(&model(), &q, &Vector4::zeros());
    let (arm, sigma) = resolve_arm(&d.jacobian, Vector2::zeros(), Vector2::new(0.3, 0.1), 0.05, 0.05).unwrap();
    assert!(sigma < 1e-3 && arm.amax() < 200.0 && arm.iter().all(|v| v.is_finite()), "{arm}");
}

#[test]
fn saturation_projection_and_wheel_map_are_consistent() {
    let c = saturate(UnicycleCommand { v: 2.0, omega: -1.0 }, 0.5, 0.8);
    assert!((c.v - 0.5).abs() < 1e-15 && (c.omega + 0.25).abs() < 1e-15, "curvature kept: {c:?}");
    let w = wheel_rates(&WmmParams::default(), 0.2, 0.5);
    let p = WmmParams::default();
    assert!((p.r * (w.x + w.y) / 2.0 - 0.2).abs() < 1e-15 && (p.r * (w.x - w.y) / (2.0 * p.b) - 0.5).abs() < 1e-15);

    // Out-of-reach EE reference: projected onto the annulus, with the projection's exact rate.
    let (s, vs) = (Vector2::new(0.1, 0.2), Vector2::new(0.3, -0.1));
    let (pd, vd) = (Vector2::new(1.5, 0.9), Vector2::new(-0.2, 0.4));
    let (p, v, projected) = reachable_target(s, vs, pd, vd, 0.26, 0.85);
    assert!(projected && ((p - s).norm() - 0.85).abs() < 1e-12);
    let h = 1e-6;
    let (p2, _, _) = reachable_target(s + vs * h, vs, pd + vd * h, vd, 0.26, 0.85);
    assert!(((p2 - p) / h - v).amax() < 1e-5);
    let inside = Vector2::new(0.5, 0.4);
    assert_eq!(reachable_target(s, vs, inside, vd, 0.26, 0.85), (inside, vd, false));
}

#[test]
fn non_finite_inputs_give_no_command() {
    let s = states()[2];
    let mut l = law();
    assert!(step(&mut l, &s, 0.0).is_some());
    let mut bad = s;
    bad.q[5] = f64::NAN;
    assert!(step(&mut l, &bad, 0.001).is_none());
    let mut bad = s;
    bad.zd[1] = f64::INFINITY;
    assert!(step(&mut l, &bad, 0.001).is_none());
    assert!(step(&mut l, &s, f64::NAN).is_none());
    let d = dynamics(l.model(), &s.q, &s.zd);
    let nan = point(Vector2::new(f64::NAN, 0.0), Vector2::zeros());
    let ok = point(d.ee, Vector2::zeros());
    assert!(l.step(&MotionInputs { t: 0.002, q: &s.q, zd: &s.zd, base_reference: &ok, ee_reference: &nan, neighbours: &[] }).is_none());
    // An unheard neighbour (NaN) is skipped, not propagated.
    let gone = [Vector2::new(f64::NAN, f64::NAN)];
    let out = l.step(&MotionInputs { t: 0.003, q: &s.q, zd: &s.zd, base_reference: &ok, ee_reference: &ok, neighbours: &gone }).unwrap();
    assert!(out.torque.iter().all(|v| v.is_finite()));
}

const SPEC: &str = r#"
kind = "wmm_motion"
base_reference = { x = { rate = 0.1 } }
ee_reference = { x = { offset = 0.6, rate = 0.1 }, y = { offset = -0.2 } }
law = { k = 6.0, k_theta = 12.0 }
gains = { ee = 5.0, velocity = 40.0 }
"#;

fn build(spec: &str) -> Result<Box<dyn cohort_agents::interface::Controller>, cohort_plant::ParamError> {
    let spec: ControllerSpec = toml::from_str(spec).unwrap();
    spec.build(&BuildContext {
        index: 0,
        agents: 1,
        period: 1e-3,
        payload: None,
        obstacles: &[],
        at: "agents[0].controller",
        limits: [40.0; 4],
    })
}

#[test]
fn hosted_controller_validates_and_refuses_nan() {
    let err = build(&SPEC.replace("ee = 5.0", "ee = -1.0")).err().unwrap();
    assert_eq!(err.field, "agents[0].controller.gains.ee");
    let err = build(&SPEC.replace("k = 6.0", "k = 0.0")).err().unwrap();
    assert_eq!(err.field, "agents[0].controller.law.k");
    let err = build(&format!("{SPEC}model = {{ r = -1.0 }}")).err().unwrap();
    assert_eq!(err.field, "agents[0].controller.model.r");
    assert!(toml::from_str::<ControllerSpec>(&format!("{SPEC}gain = 1.0")).is_err());

    let mut c = build(SPEC).unwrap();
    let s = WmmState::at_rest(0.0, 0.0, 0.0, 0.0, -1.2);
    let mut own = WmmObservation { q: s.q, zd: s.zd, pin_force_world: Vector2::zeros(), pin_force_link2: Vector2::zeros() };
    let obs = |own: &WmmObservation| Sensing::Wmm(*own);
    let sensing = obs(&own);
    assert!(c.step(&Observation { tick: 0, time: 0.0, own: &sensing, neighbours: &[None], out: 0, faulted: 0 }).is_some());
    own.q[2] = f64::NAN;
    let sensing = obs(&own);
    assert!(c.step(&Observation { tick: 1, time: 0.001, own: &sensing, neighbours: &[None], out: 0, faulted: 0 }).is_none());
}

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(name);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs a scenario lock-step with its metrics and a 1-in-10 record; asserts no refusal and
/// every criterion; returns the record.
fn assert_passes(name: &str) -> cohort_scenario::recorder::Record {
    let s = scenario(name);
    let mut sim = ClosedLoop::new(&s).unwrap();
    let mut m = Metrics::new(&s);
    let mut rec = Recorder::new(&s, 10);
    sim.run(s.ticks(), &mut Both(&mut m, &mut rec)).unwrap_or_else(|e| panic!("{name}: plant fault {e}"));
    println!("{} — {}", s.spec.id, s.spec.title);
    for r in m.results() {
        println!("  {r}");
    }
    let refused: u64 = sim.agents().iter().map(|a| a.refusals()).sum();
    assert_eq!(refused, 0, "{name}: commands refused");
    assert!(!m.results().is_empty(), "{name} configures no criteria");
    let failed: Vec<String> = m.results().iter().filter(|r| !r.passed).map(|r| r.to_string()).collect();
    assert!(failed.is_empty(), "{name} failed:\n{}", failed.join("\n"));
    rec.into_sink()
}

/// The recorded torque history of every agent: finite, within the guard, and not idle.
fn check_torques(record: &cohort_scenario::recorder::Record, agents: usize) {
    for i in 0..agents {
        let peaks: Vec<f64> = (0..4)
            .map(|k| record.column(&format!("agent{i}.command[{k}]")).expect("torque column").iter().fold(0.0_f64, |m, v| m.max(v.abs())))
            .collect();
        println!("  agent{i} peak |τ| (N·m): {peaks:.2?}");
        assert!(peaks.iter().all(|p| p.is_finite() && *p < 40.0) && peaks.iter().any(|p| *p > 0.1));
    }
}

#[test]
fn steady_state_ticks_allocate_nothing() {
    let s = scenario("s08_two_wmm_formation.toml");
    let mut sim = ClosedLoop::new(&s).unwrap();
    sim.run(10, &mut cohort_scenario::closed_loop::Quiet).unwrap();
    let before = ALLOCATIONS.with(|c| c.get());
    sim.run(2000, &mut cohort_scenario::closed_loop::Quiet).unwrap();
    assert_eq!(ALLOCATIONS.with(|c| c.get()) - before, 0);
    let before = ALLOCATIONS.with(|c| c.get());
    drop(scenario("s08_two_wmm_formation.toml"));
    assert!(ALLOCATIONS.with(|c| c.get()) > before, "the counter counts");
}

#[test]
fn s7a_base_avoids_the_obstacle_ee_on_a_line() {
    check_torques(&assert_passes("s07a_wmm_obstacle_line.toml"), 1);
}

#[test]
fn s7b_base_avoids_the_obstacle_ee_on_a_sinusoid() {
    check_torques(&assert_passes("s07b_wmm_obstacle_sinusoid.toml"), 1);
}

#[test]
fn s8_two_wmms_converge_and_keep_apart() {
    check_torques(&assert_passes("s08_two_wmm_formation.toml"), 2);
}
