//! Closed loop, in-process and lock-step: every shipped scenario meets every criterion of
//! its file (docs/scenarios.md, The shipped cases), measured on the plant's true state.

use cohort_scenario::closed_loop::ClosedLoop;
use cohort_scenario::criteria::Metrics;
use cohort_scenario::Scenario;
use std::path::PathBuf;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(name);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn run(name: &str) -> Metrics {
    let s = scenario(name);
    let mut sim = ClosedLoop::new(&s).unwrap();
    let mut m = Metrics::new(&s);
    sim.run(s.ticks(), &mut m).unwrap_or_else(|e| panic!("{name}: plant fault {e}"));
    println!("{} — {}", s.spec.id, s.spec.title);
    for r in m.results() {
        println!("  {r}");
    }
    let refused: u64 = sim.agents().iter().map(|a| a.refusals()).sum();
    assert_eq!(refused, 0, "{name}: commands refused");
    assert!(!m.results().is_empty(), "{name} configures no criteria");
    m
}

fn assert_passes(name: &str) {
    let m = run(name);
    let failed: Vec<String> = m.results().iter().filter(|r| !r.passed).map(|r| r.to_string()).collect();
    assert!(failed.is_empty(), "{name} failed:\n{}", failed.join("\n"));
}

#[test]
fn s5_two_wmms_carry_a_bar() {
    assert_passes("s05_two_wmm_bar.toml");
}

#[test]
fn s6_mass_uncertainty_stays_bounded() {
    assert_passes("s06_mass_uncertainty.toml");
}

#[test]
fn s10_rings_of_three_to_eight() {
    for n in [3, 4, 6, 8] {
        assert_passes(&format!("s10_ring_{n}.toml"));
    }
}

#[test]
fn s11_the_others_carry_on_when_one_agent_dies() {
    assert_passes("s11_agent_failure.toml");
}

#[test]
fn s9_arm_regulates_force_on_a_wall() {
    assert_passes("s09_force_control.toml");
}

#[test]
fn s1_to_s4_unicycles() {
    for f in ["s01_unicycle_circle.toml", "s02_unicycle_obstacle.toml", "s03_unicycles_head_on.toml", "s04_leader_follower.toml"] {
        assert_passes(f);
    }
}
