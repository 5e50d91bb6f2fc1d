//! Properties of the in-process closed loop: bit-for-bit determinism (with and without seeded
//! noise), the one-period command delay, and S6's larger internal-force excursion than S5's.

use cohort_scenario::closed_loop::ClosedLoop;
use cohort_scenario::criteria::Metrics;
use cohort_scenario::recorder::{Record, Recorder};
use cohort_scenario::Scenario;
use std::path::PathBuf;

fn text(file: &str) -> String {
    std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(file)).unwrap()
}

fn record(text: &str, seconds: f64) -> Record {
    let s = Scenario::parse(text, "test.toml").unwrap();
    let mut sim = ClosedLoop::new(&s).unwrap();
    let mut r = Recorder::new(&s, 1);
    sim.run((seconds / s.spec.period) as u64, &mut r).unwrap();
    r.into_sink()
}

fn bits(r: &Record) -> Vec<Vec<u64>> {
    r.columns.iter().map(|c| c.iter().map(|v| v.to_bits()).collect()).collect()
}

#[test]
fn two_runs_are_bit_identical_with_and_without_noise() {
    let plain = text("s11_agent_failure.toml");
    let a = record(&plain, 6.0);
    let b = record(&plain, 6.0);
    assert_eq!(a.names, b.names);
    assert!(a.rows() == 6000 && bits(&a) == bits(&b), "noise-free runs differ");
    let noisy = plain.replace("[plant.payload]", "[plant.noise]\nposition = 1e-4\nforce = 0.05\nseed = 3\n\n[plant.payload]");
    let c = record(&noisy, 2.0);
    let d = record(&noisy, 2.0);
    assert!(bits(&c) == bits(&d), "seeded noisy runs differ");
    let other_seed = record(&noisy.replace("seed = 3", "seed = 4"), 2.0);
    assert!(bits(&c) != bits(&other_seed), "the seed must matter");
    let torque = |r: &Record| r.column("agent0.command[0]").unwrap()[1500];
    assert!(torque(&c) != record(&plain, 2.0).column("agent0.command[0]").unwrap()[1500], "noise must reach the controllers");
}

#[test]
fn commands_act_one_period_late() {
    // Tick 0 holds the safe command, so the state at tick 1 is what zero torque gives; the
    // first computed command shows up in the state only from tick 2 on.
    let plain = text("s05_two_wmm_bar.toml");
    let r = record(&plain, 0.003);
    let zero_torque = plain.replace("limits = [40.0, 40.0, 40.0, 40.0]", "limits = [1e-9, 1e-9, 1e-9, 1e-9]");
    let s = Scenario::parse(&zero_torque, "zero.toml").unwrap();
    let mut sim = ClosedLoop::new(&s).unwrap();
    let mut z = Recorder::new(&s, 1);
    sim.run(3, &mut z).unwrap();
    // Every command is saturated there at the tiny limit (never refused): the actuators stay
    // (all but) at zero, as a drive at its torque limit would.
    assert!(sim.agents().iter().all(|a| a.refusals() == 0 && a.saturations() == 3));
    let x = |rec: &Record, k: usize| rec.column("agent0.phi").unwrap()[k];
    assert_eq!(x(&r, 1).to_bits(), x(z.record(), 1).to_bits(), "tick 1 must not feel command 0");
    assert_ne!(x(&r, 2).to_bits(), x(z.record(), 2).to_bits(), "tick 2 must feel command 0");
}

fn internal_deviation(file: &str) -> f64 {
    let s = Scenario::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(file)).unwrap();
    let mut sim = ClosedLoop::new(&s).unwrap();
    let mut m = Metrics::new(&s);
    sim.run(s.ticks(), &mut m).unwrap();
    m.results().iter().find(|r| r.name == "internal_force_deviation").unwrap().measured
}

#[test]
fn mass_uncertainty_shakes_the_internal_force_more() {
    let s5 = internal_deviation("s05_two_wmm_bar.toml");
    let s6 = internal_deviation("s06_mass_uncertainty.toml");
    println!("internal-force deviation after 4 s: S5 {s5:.3e} N, S6 {s6:.3e} N");
    assert!(s6 > 2.0 * s5, "S6 ({s6}) should oscillate clearly more than S5 ({s5})");
}
