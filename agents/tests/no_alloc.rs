//! Steady-state ticks of the closed loop (sensing, every controller, guards, the plant)
//! never touch the heap: a counting global allocator proves it.

use cohort_agents::scenario::Scenario;
use cohort_agents::sim::{ClosedLoop, Quiet};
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

fn steady_state_allocations(file: &str, noise: bool) -> usize {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(file);
    let mut text = std::fs::read_to_string(&path).unwrap();
    if noise {
        text = text.replace("[plant.payload]", "[plant.noise]\nposition = 1e-4\nangle = 1e-4\nvelocity = 1e-3\nforce = 0.05\nseed = 7\n\n[plant.payload]");
    }
    let s = Scenario::parse(&text, file).unwrap();
    let mut sim = ClosedLoop::new(&s).unwrap();
    sim.run(10, &mut Quiet).unwrap(); // warm-up: first publications, lazy statics
    let before = allocations();
    sim.run(1000, &mut Quiet).unwrap();
    allocations() - before
}

#[test]
fn cooperative_closed_loop_allocates_nothing() {
    assert_eq!(steady_state_allocations("s10_ring_4.toml", false), 0);
    assert_eq!(steady_state_allocations("s05_two_wmm_bar.toml", true), 0);
    // The counter works: building a scenario allocates.
    let before = allocations();
    let _ = steady_state_allocations("s05_two_wmm_bar.toml", false);
    assert!(allocations() > before);
}

#[test]
fn metrics_and_recorder_allocate_nothing_either() {
    use cohort_agents::sim::metrics::Metrics;
    use cohort_agents::sim::record::{Both, Recorder};
    for file in ["s05_two_wmm_bar.toml", "s11_agent_failure.toml", "s03_unicycles_head_on.toml", "s09_force_control.toml"] {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(file);
        let s = Scenario::load(&path).unwrap();
        let mut sim = ClosedLoop::new(&s).unwrap();
        let mut m = Metrics::new(&s);
        let mut r = Recorder::new(&s, 1);
        sim.run(10, &mut Both(&mut m, &mut r)).unwrap();
        let before = allocations();
        sim.run(1000, &mut Both(&mut m, &mut r)).unwrap();
        assert_eq!(allocations() - before, 0, "{file}");
    }
}
