//! What the scheduler needs from the world, as small traits: the run's processes, its two
//! message ports and its clock. The real ones wrap child processes, iceoryx2 and
//! `CLOCK_MONOTONIC`; the tests drive the deadline and fault logic with fakes.

use crate::clock::{Pacer, WaitStrategy};
use cohort_msgs::{CommandMsg, TickMsg};
use std::time::Duration;

/// The processes of a run, as the scheduler sees them.
pub trait Processes {
    /// Whether agent `i`'s process still runs.
    fn agent_alive(&mut self, i: usize) -> bool;
    /// Sends `signal` to agent `i`'s process (a fault the scenario injects).
    fn signal_agent(&mut self, i: usize, signal: i32);
    /// How agent `i`'s process ended, for its fault's reason.
    fn agent_exit(&mut self, i: usize) -> String;
    /// The run cannot go on without the plant or the IO process: the first that exited, described.
    fn core_exited(&mut self, tick: u64) -> Option<String>;
    /// Ctrl-C or SIGTERM asked the run to stop.
    fn stop_requested(&self) -> bool;
}

/// The scheduler's two ports: the tick it releases, the commands it collects.
pub trait TickPorts {
    type Error;
    fn release(&self, tick: &TickMsg) -> Result<(), Self::Error>;
    fn drain_commands(&self, each: &mut dyn FnMut(&CommandMsg)) -> Result<(), Self::Error>;
    /// Lock-step: waits for commands, polling for `poll` first, at most `limit`.
    fn wait_commands(&self, poll: Duration, limit: Duration) -> Result<(), Self::Error>;
    /// Whether the plant has published its state of `tick` (always, when the run has no plant:
    /// real devices only). Lock-step releases no tick before the plant has taken the last.
    fn plant_reached(&self, tick: u64) -> Result<bool, Self::Error>;
    /// Lock-step: waits for the plant's state, polling for `poll` first, at most `limit`.
    fn wait_plant(&self, poll: Duration, limit: Duration) -> Result<(), Self::Error>;
}

/// The time the scheduler runs on.
pub trait Clock {
    /// Nanoseconds on the run's monotonic clock.
    fn now_ns(&self) -> u64;
    /// Lets time pass (short waits: reaping a killed process).
    fn sleep(&self, d: Duration);
    /// A fresh fixed-rate schedule whose tick 0 is released `lead` from now.
    fn schedule(&self, period: Duration, lead: Duration, wait: WaitStrategy) -> Box<dyn Schedule>;
}

/// Release times of a fixed-rate loop (see [`Pacer`]).
pub trait Schedule {
    /// Waits for tick `k`'s release; returns how late it woke, ns.
    fn wait(&mut self, k: u64) -> u64;
    /// The absolute release time of tick `k`, ns.
    fn release(&self, k: u64) -> u64;
    /// After a wake-up more than a period late, moves later releases by the lateness.
    fn shift_after_overrun(&mut self, late_ns: u64) -> bool;
}

/// `CLOCK_MONOTONIC` and `clock_nanosleep`.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        crate::clock::now_ns()
    }
    fn sleep(&self, d: Duration) {
        std::thread::sleep(d);
    }
    fn schedule(&self, period: Duration, lead: Duration, wait: WaitStrategy) -> Box<dyn Schedule> {
        Box::new(Pacer::new(period, lead, wait))
    }
}

impl Schedule for Pacer {
    fn wait(&mut self, k: u64) -> u64 {
        Pacer::wait(self, k)
    }
    fn release(&self, k: u64) -> u64 {
        Pacer::release(self, k)
    }
    fn shift_after_overrun(&mut self, late_ns: u64) -> bool {
        Pacer::shift_after_overrun(self, late_ns)
    }
}
