//! One plant step (one 1 ms control period, default substeps) for N = 1 … 1024 robots holding
//! a disc payload. The step's cost does not depend on the state's values (no pivoting, no
//! data-dependent branches), so the collective rests at its initial pose.

use cohort_plant::collective::{Collective, CollectiveConfig, CollectiveState, PayloadParams, PayloadState};
use cohort_plant::wmm::Elbow;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::Vector4;
use std::hint::black_box;

fn ring(n: usize) -> Collective {
    let config = CollectiveConfig::with_payload(n, PayloadParams::disc(n as f64, 0.3, n, 0.0));
    let bases: Vec<_> = (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64 + 0.1;
            (0.9 * a.cos(), 0.9 * a.sin(), a + std::f64::consts::PI)
        })
        .collect();
    let state = CollectiveState::closed_chain(&config, PayloadState::at_rest(0.0, 0.0, 0.1), &bases, &vec![Elbow::Positive; n])
        .expect("reachable grasp");
    Collective::new(config, state).expect("valid collective")
}

fn plant_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("plant_step");
    for n in (0..=10).map(|k| 1usize << k) {
        let mut plant = ring(n);
        let torques = vec![Vector4::zeros(); n];
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                black_box(plant.step(black_box(&torques)).expect("step").kinetic_energy);
            })
        });
    }
    group.finish();
}

fn free_wmm_step(c: &mut Criterion) {
    let mut plant = Collective::new(
        CollectiveConfig::free(1),
        CollectiveState::free(vec![cohort_plant::wmm::WmmState::at_rest(0.0, 0.0, 0.0, -0.5, 1.0)]),
    )
    .unwrap();
    let torques = [Vector4::zeros()];
    c.bench_function("free_wmm_step", |b| b.iter(|| black_box(plant.step(black_box(&torques)).unwrap().kinetic_energy)));
}

criterion_group!(benches, plant_step, free_wmm_step);
criterion_main!(benches);
