//! Steady-state steps never touch the heap: a counting global allocator proves it.

mod common;

use cohort_plant::collective::Collective;
use cohort_plant::sensors::{NoiseConfig, Sensors};
use nalgebra::Vector4;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

use counting_alloc::allocations;

#[test]
fn collective_step_and_sensing_allocate_nothing() {
    let (config, mut state) = common::ring(8, 0.2);
    common::shake(&mut state, &mut common::Rng::new(3), 1.0);
    let mut c = Collective::new(config, state).unwrap();
    let noise = NoiseConfig { position: 1e-3, angle: 1e-3, velocity: 1e-2, force: 0.1, seed: 9 };
    let mut sensors: Vec<Sensors> = (0..8).map(|i| Sensors::new(noise, i)).collect();
    let torques = vec![Vector4::new(0.1, -0.1, 0.05, 0.0); 8];
    c.step(&torques).unwrap(); // warm-up outside the count
    let before = allocations();
    for _ in 0..1000 {
        let r = c.step(&torques).unwrap();
        let f0 = r.pin_force_world[0];
        let obs = sensors[0].observe_wmm(&c.state().agents[0], f0);
        std::hint::black_box(obs);
    }
    let after = allocations();
    assert_eq!(after - before, 0, "{} heap allocations in 1000 steady-state steps", after - before);
    // The counter itself works: a Vec allocates.
    let v: Vec<u8> = Vec::with_capacity(16);
    std::hint::black_box(&v);
    assert!(allocations() > after);
}
