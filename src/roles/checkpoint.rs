//! The plant's verdict so far, written to `criteria.json` once a second by a thread of its own,
//! so a plant that is killed leaves the criteria judged up to its last checkpoint (marked not
//! final). The loop copies its metrics into a spare without allocating, and only with
//! `try_lock` on both sides: it never waits, and never has anyone to wake.

use cohort_scenario::criteria::Metrics;
use cohort_scenario::Scenario;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How often the verdict so far reaches the disk.
const EVERY: Duration = Duration::from_secs(1);

struct Slot {
    metrics: Metrics,
    /// Ticks the copy has seen, and whether it is newer than the last one written.
    ticks: u64,
    fresh: bool,
}

struct Shared {
    slot: Mutex<Slot>,
    stop: AtomicBool,
}

/// The checkpoint writer, and when the loop next offers it a copy.
pub struct Checkpoint {
    shared: Arc<Shared>,
    thread: Option<std::thread::JoinHandle<()>>,
    every_ticks: u64,
    next: u64,
}

impl Checkpoint {
    pub fn start(out: PathBuf, scenario: &Scenario) -> Result<Checkpoint, String> {
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot { metrics: Metrics::new(scenario), ticks: 0, fresh: false }),
            stop: AtomicBool::new(false),
        });
        let every_ticks = ((EVERY.as_secs_f64() / scenario.spec.period).round() as u64).max(1);
        let thread = std::thread::Builder::new()
            .name("checkpoint".into())
            .spawn({
                let shared = shared.clone();
                move || write_loop(&shared, &out)
            })
            .map_err(|e| format!("checkpoint thread: {e}"))?;
        Ok(Checkpoint { shared, thread: Some(thread), every_ticks, next: every_ticks })
    }

    /// In the loop, after tick `k`'s metrics: once a second of ticks, a copy for the writer
    /// (tried again next tick if the writer holds the slot).
    pub fn offer(&mut self, k: u64, metrics: &Metrics) {
        if k + 1 < self.next {
            return;
        }
        if let Ok(mut slot) = self.shared.slot.try_lock() {
            slot.metrics.copy_state_from(metrics);
            slot.ticks = k + 1;
            slot.fresh = true;
            self.next = k + 1 + self.every_ticks;
        }
    }

    /// Stops the writer (before the final verdict is written, which no checkpoint may follow).
    pub fn stop(mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn write_loop(shared: &Shared, out: &std::path::Path) {
    // The loop offers a copy once a second; this writes each one within a poll of it.
    while !shared.stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(50));
        // `try_lock` here too: the loop never finds a waiter to wake when it lets go.
        let verdict = match shared.slot.try_lock() {
            Ok(mut slot) if slot.fresh => {
                slot.fresh = false;
                super::plant::verdict(&slot.metrics, None, (slot.ticks, 0), None)
            }
            _ => continue,
        };
        if let Err(e) = super::plant::write_verdict(out, &verdict) {
            log::warn!("checkpoint: {e}");
        }
    }
}
