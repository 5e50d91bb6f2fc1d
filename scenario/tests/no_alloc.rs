//! Steady-state ticks of the closed loop (sensing, every controller, guards, the plant)
//! never touch the heap: a counting global allocator proves it.

use cohort_scenario::closed_loop::{ClosedLoop, Quiet};
use cohort_scenario::Scenario;

#[path = "../../plant/tests/support/counting_alloc.rs"]
mod counting_alloc;

use counting_alloc::allocations;

fn steady_state_allocations(file: &str, noise: bool) -> usize {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(file);
    let mut text = std::fs::read_to_string(&path).unwrap();
    if noise {
        text = text.replace(
            "[plant.payload]",
            "[plant.noise]\nposition = 1e-4\nangle = 1e-4\nvelocity = 1e-3\nforce = 0.05\nseed = 7\n\n[plant.payload]",
        );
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

/// The plant process's sink: rows into the flight recorder's ring (a full ring drops them).
struct Ring(cohort_record::RowProducer);

impl cohort_scenario::recorder::RowSink for Ring {
    fn row(&mut self, row: &[f64]) {
        self.0.push(row);
    }
}

#[test]
fn metrics_and_recorder_allocate_nothing_either() {
    use cohort_scenario::criteria::Metrics;
    use cohort_scenario::recorder::{columns, Both, Recorder};
    for file in ["s05_two_wmm_bar.toml", "s11_agent_failure.toml", "s03_unicycles_head_on.toml", "s09_force_control.toml"] {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(file);
        let s = Scenario::load(&path).unwrap();
        let mut sim = ClosedLoop::new(&s).unwrap();
        let mut m = Metrics::new(&s);
        let (p, _unread) = cohort_record::row_ring(columns(&s).len(), 64);
        let mut r = Recorder::with_sink(&s, 1, Ring(p));
        sim.run(10, &mut Both(&mut m, &mut r)).unwrap();
        let before = allocations();
        sim.run(1000, &mut Both(&mut m, &mut r)).unwrap();
        assert_eq!(allocations() - before, 0, "{file}");
        assert!(r.sink.0.dropped() > 0, "{file}: the rows went into the ring (and, unread, filled it)");
    }
}
