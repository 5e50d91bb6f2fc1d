//! Steady-state steps never touch the heap: a counting global allocator proves it.

mod common;

use cohort_plant::collective::Collective;
use cohort_plant::sensors::{NoiseConfig, Sensors};
use nalgebra::Vector4;
use std::alloc::{GlobalAlloc, Layout, System};

struct Counting;

// Counted per thread: the test harness's other threads allocate at their own times.
thread_local! {
    static ALLOCATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

fn count() {
    // `try_with`: the thread-local may already be gone while a thread shuts down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
