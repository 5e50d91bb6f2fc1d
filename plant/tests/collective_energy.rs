//! Energy and constraint quality of the collective integrator (docs/model.md, Integration).

mod common;

use cohort_plant::collective::{Collective, CollectiveConfig, CollectiveState};
use cohort_plant::wmm::WmmState;
use common::{ring, shake, two_robot_bar, Rng};
use nalgebra::Vector4;

/// Steps `seconds` of free motion and returns (max relative energy error, max pin residual).
fn free_motion(config: CollectiveConfig, state: CollectiveState, seconds: f64) -> (f64, f64, f64) {
    let n = config.agents.len();
    let mut c = Collective::new(config, state).expect("valid collective");
    let e0 = c.report().kinetic_energy;
    assert!(e0 > 0.1, "the test needs real motion, got {e0} J");
    let zero = vec![Vector4::zeros(); n];
    let steps = (seconds / c.config().period).round() as usize;
    let (mut worst_e, mut worst_pin): (f64, f64) = (0.0, 0.0);
    for _ in 0..steps {
        let r = c.step(&zero).expect("step");
        worst_e = worst_e.max((r.kinetic_energy - e0).abs() / e0);
        worst_pin = worst_pin.max(r.pin_residual);
    }
    (worst_e, worst_pin, e0)
}

#[test]
fn single_free_wmm_conserves_energy() {
    let mut s = WmmState::at_rest(0.3, -0.2, 0.4, -0.8, 1.2);
    s.zd = Vector4::new(4.0, -2.0, 1.5, -2.5);
    let (err, _, e0) = free_motion(CollectiveConfig::free(1), CollectiveState::free(vec![s]), 10.0);
    println!("N=1 free: E0 = {e0:.6} J, max relative energy error {err:.3e}");
    assert!(err < 1e-6, "relative energy error {err:e}");
}

#[test]
fn two_robots_with_bar_conserve_energy_and_pins() {
    let (config, mut state) = two_robot_bar();
    shake(&mut state, &mut Rng::new(7), 3.0);
    let (err, pin, e0) = free_motion(config, state, 10.0);
    println!("N=2 bar: E0 = {e0:.6} J, max relative energy error {err:.3e}, max pin residual {pin:.3e} m");
    assert!(err < 1e-6, "relative energy error {err:e}");
    assert!(pin < 1e-9, "pin residual {pin:e} m");
}

#[test]
fn four_robots_with_disc_conserve_energy_and_pins() {
    let (config, mut state) = ring(4, 0.3);
    shake(&mut state, &mut Rng::new(11), 3.0);
    let (err, pin, e0) = free_motion(config, state, 10.0);
    println!("N=4 disc: E0 = {e0:.6} J, max relative energy error {err:.3e}, max pin residual {pin:.3e} m");
    assert!(err < 1e-6, "relative energy error {err:e}");
    assert!(pin < 1e-9, "pin residual {pin:e} m");
}

/// Torques that change every period, different per robot, so the work test is not trivial.
fn torque_profile(i: usize, t: f64) -> Vector4<f64> {
    let k = i as f64;
    Vector4::new(
        0.4 * (1.3 * t + k).sin(),
        -0.3 * (0.7 * t + 2.0 * k).cos(),
        0.8 * (2.1 * t).sin() - 0.1 * k,
        0.5 * (1.7 * t + 0.5 * k).cos(),
    )
}

/// Runs with torques (and optional friction) and checks ΔT = ∫τ·ż − ∫żᵀDż to 1e-6 relative.
fn work_energy(mut config: CollectiveConfig, state: CollectiveState, friction: [f64; 4], seconds: f64) -> f64 {
    for p in config.agents.iter_mut() {
        p.friction = friction;
    }
    let n = config.agents.len();
    let mut c = Collective::new(config, state).expect("valid collective");
    let e0 = c.report().kinetic_energy;
    let mut tau = vec![Vector4::zeros(); n];
    let steps = (seconds / c.config().period).round() as usize;
    for _ in 0..steps {
        let t = c.state().time;
        for (i, v) in tau.iter_mut().enumerate() {
            *v = torque_profile(i, t);
        }
        c.step(&tau).expect("step");
    }
    let de = c.report().kinetic_energy - e0;
    let w: f64 = c.state().work.iter().map(|w| w.actuator - w.friction).sum();
    let scale = c.state().work.iter().map(|w| w.actuator.abs() + w.friction).sum::<f64>().max(de.abs());
    assert!(scale > 0.1, "the test needs real work, got {scale} J");
    let rel = (de - w).abs() / scale;
    println!("N={n}: ΔT = {de:.9} J, net work = {w:.9} J, relative mismatch {rel:.3e}");
    rel
}

#[test]
fn work_energy_balance_single_robot() {
    let s = WmmState::at_rest(0.0, 0.0, 0.2, -0.5, 1.0);
    let rel = work_energy(CollectiveConfig::free(1), CollectiveState::free(vec![s]), [0.0; 4], 10.0);
    assert!(rel < 1e-6);
}

#[test]
fn work_energy_balance_with_payload_and_friction() {
    let (config, state) = two_robot_bar();
    let rel = work_energy(config, state, [0.02, 0.02, 0.05, 0.05], 10.0);
    assert!(rel < 1e-6);
}

/// The axle never slips sideways: its lateral velocity, measured by central differences of
/// the integrated positions (not from `S`), stays at the discretisation level.
#[test]
fn axle_never_slips_sideways() {
    let p = cohort_plant::WmmParams::default();
    let mut s = WmmState::at_rest(0.0, 0.0, 0.0, -0.6, 1.1);
    s.zd = Vector4::new(5.0, 1.0, -1.0, 2.0);
    let mut c = Collective::new(CollectiveConfig::free(1), CollectiveState::free(vec![s])).unwrap();
    let zero = [Vector4::zeros()];
    let period = c.config().period;
    let mut hist = vec![cohort_plant::wmm::positions(&p, &c.state().agents[0].q).axle];
    let mut phis = vec![c.state().agents[0].q[2]];
    for _ in 0..3000 {
        c.step(&zero).unwrap();
        hist.push(cohort_plant::wmm::positions(&p, &c.state().agents[0].q).axle);
        phis.push(c.state().agents[0].q[2]);
    }
    let (mut worst_lat, mut mean_fwd) = (0.0f64, 0.0);
    for k in 1..hist.len() - 1 {
        let v = (hist[k + 1] - hist[k - 1]) / (2.0 * period);
        let normal = nalgebra::Vector2::new(-phis[k].sin(), phis[k].cos());
        worst_lat = worst_lat.max(v.dot(&normal).abs());
        mean_fwd += v.norm() / (hist.len() - 2) as f64;
    }
    println!("axle: mean speed {mean_fwd:.4} m/s, worst lateral speed {worst_lat:.3e} m/s");
    assert!(mean_fwd > 0.05, "the robot must actually drive");
    assert!(worst_lat < 1e-5, "lateral slip {worst_lat:e} m/s");
}
