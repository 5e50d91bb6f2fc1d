//! Controller compute time per agent per tick, as percentiles (criterion reports means; a
//! control budget needs the tail). Observations are captured from a real closed-loop run and
//! replayed round-robin, so the branches and data are those of the scenario.
//!
//! `cargo bench --bench controller_step` (under `cargo test` it runs a short smoke pass).

use cohort_agents::interface::{Agent, Observation, Publication};
use cohort_plant::hosted::Sensing;
use cohort_scenario::closed_loop::{ClosedLoop, Quiet};
use cohort_scenario::Scenario;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

/// One tick's observation of one agent, owned.
type Frame = (u64, f64, Sensing, Vec<Option<Publication>>);

/// Runs `ticks` ticks and keeps what agent `agent` observed at each.
fn capture(sim: &mut ClosedLoop, agent: usize, ticks: u64, period: f64) -> Vec<Frame> {
    (0..ticks)
        .map(|_| {
            let seen = sim.seen().to_vec();
            let k = sim.tick_count();
            sim.step(&mut Quiet).unwrap();
            (k, k as f64 * period, sim.sensing()[agent], seen)
        })
        .collect()
}

fn percentiles(mut ns: Vec<u64>) -> (u64, u64, u64, u64) {
    ns.sort_unstable();
    let at = |p: f64| ns[((ns.len() - 1) as f64 * p).round() as usize];
    (at(0.5), at(0.99), at(0.999), *ns.last().unwrap())
}

fn bench(file: &str, agent: usize, warm_ticks: u64, samples: usize) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(file);
    let s = Scenario::load(&path).expect("scenario");
    let mut sim = ClosedLoop::new(&s).unwrap();
    sim.run(warm_ticks, &mut Quiet).unwrap();
    let frames = capture(&mut sim, agent, 1000, s.spec.period);
    let mut setup = s.setup().unwrap();
    let a: &mut Agent = &mut setup.agents[agent];
    let mut ns = Vec::with_capacity(samples);
    for k in 0..samples {
        let (tick, time, sensing, seen) = &frames[k % frames.len()];
        let obs = Observation { tick: *tick, time: *time, own: sensing, neighbours: seen, out: 0, faulted: 0 };
        let t0 = Instant::now();
        let out = a.tick(black_box(&obs));
        ns.push(t0.elapsed().as_nanos() as u64);
        black_box(out);
    }
    let (p50, p99, p999, max) = percentiles(ns);
    println!(
        "{:<34} agent {agent}: p50 {p50:>6} ns  p99 {p99:>6} ns  p99.9 {p999:>6} ns  max {max:>7} ns  ({samples} ticks)",
        s.spec.id.clone() + " " + &s.spec.title[..s.spec.title.len().min(24)]
    );
}

fn main() {
    // `cargo test --all-targets` runs benches without `--bench`: keep that pass short.
    let full = std::env::args().any(|a| a == "--bench");
    let samples = if full { 200_000 } else { 2_000 };
    for (file, agent) in [("s05_two_wmm_bar.toml", 0), ("s10_ring_8.toml", 0), ("s09_force_control.toml", 0)] {
        bench(file, agent, 2000, samples);
    }
}
