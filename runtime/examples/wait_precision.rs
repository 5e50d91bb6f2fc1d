//! How long a timed wait on an inlet really sleeps, side by side in one run: iceoryx2's own
//! `Listener::timed_wait` against [`Inlet::wait`] (`ppoll` on the listener's descriptor), for
//! timeouts of a fraction of a period to a few periods. Nothing is sent, so every wait runs
//! to its timeout. `cargo run --release -p cohort-runtime --example wait_precision`
//! (docs/benchmarks.md has the numbers of the development VM).

use cohort_runtime::ipc::{names, Inlet, RunIpc};
use std::time::{Duration, Instant};

const WAITS: usize = 200;

fn percentiles(mut d: Vec<f64>) -> (f64, f64, f64) {
    d.sort_by(f64::total_cmp);
    (d[d.len() / 2], d[d.len() * 99 / 100], d[d.len() - 1])
}

fn main() {
    let ipc = RunIpc::new(&format!("waitprecision{}", std::process::id()), 1).expect("iceoryx2");
    let node = ipc.node("probe").expect("node");
    let inlet: Inlet<cohort_msgs::TickMsg> = ipc.inlet(&node, names::TICK).expect("inlet");
    println!("{:>10}  {:>32}  {:>32}", "timeout", "Listener::timed_wait p50/p99/max", "Inlet::wait p50/p99/max");
    for us in [200u64, 500, 1000, 1500, 3000, 10_000] {
        let timeout = Duration::from_micros(us);
        let (mut own, mut ours) = (Vec::with_capacity(WAITS), Vec::with_capacity(WAITS));
        // Alternating, so both see the same machine.
        for _ in 0..WAITS {
            let t = Instant::now();
            let _ = inlet.listener.timed_wait(|_| {}, timeout);
            own.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            inlet.wait(Some(timeout)).expect("wait");
            ours.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let (a, b) = (percentiles(own), percentiles(ours));
        println!("{:>7.1} ms  {:>9.3} {:>9.3} {:>9.3} ms  {:>9.3} {:>9.3} {:>9.3} ms", us as f64 / 1e3, a.0, a.1, a.2, b.0, b.1, b.2);
    }
}
