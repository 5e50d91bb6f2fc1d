//! Pacing on absolute deadlines: tick `k` is released at `t_0 + k·T` on `CLOCK_MONOTONIC`,
//! slept to with `clock_nanosleep(TIMER_ABSTIME)` (or spun to, on an isolated core), so that
//! lateness in one period never shifts the next (copper-rs's absolute-deadline loop).

use std::time::Duration;

/// Nanoseconds on `CLOCK_MONOTONIC`, the clock every process of a run shares.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// How a waiting loop waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitStrategy {
    /// Sleep in the kernel (default: the target has few cores and runs N + 3 processes).
    Blocking,
    /// Busy-poll (for isolated cores only).
    Spinning,
}

/// Sleeps (or spins) until `deadline_ns` on `CLOCK_MONOTONIC`; returns the wake-up time.
pub fn wait_until(deadline_ns: u64, strategy: WaitStrategy) -> u64 {
    match strategy {
        WaitStrategy::Blocking => {
            let ts = libc::timespec {
                tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
                tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
            };
            loop {
                // SAFETY: plain syscall with a valid timespec; EINTR is retried to the same deadline.
                let rc = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
                if rc != libc::EINTR {
                    break;
                }
            }
        }
        WaitStrategy::Spinning => {
            while now_ns() < deadline_ns {
                std::hint::spin_loop();
            }
        }
    }
    now_ns()
}

/// Release times of a fixed-rate loop.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    start_ns: u64,
    period_ns: u64,
    strategy: WaitStrategy,
}

impl Pacer {
    /// Tick 0 is released `lead` from now, leaving the processes time to settle.
    pub fn new(period: Duration, lead: Duration, strategy: WaitStrategy) -> Self {
        Pacer { start_ns: now_ns() + lead.as_nanos() as u64, period_ns: period.as_nanos() as u64, strategy }
    }

    /// The absolute release time of tick `k`.
    pub fn release(&self, k: u64) -> u64 {
        self.start_ns + k * self.period_ns
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Waits for tick `k`'s release; returns the wake-up latency (how late we woke), ns.
    pub fn wait(&self, k: u64) -> u64 {
        let release = self.release(k);
        let woke = wait_until(release, self.strategy);
        woke.saturating_sub(release)
    }

    /// Overrun policy "shift": after waking more than a period late (the machine stalled),
    /// later releases move by the lateness instead of bursting to catch up, so every tick
    /// still gives the agents a full period. Returns `true` when it shifted.
    pub fn shift_after_overrun(&mut self, lateness_ns: u64) -> bool {
        if lateness_ns > self.period_ns {
            self.start_ns += lateness_ns;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn releases_are_absolute_and_never_early() {
        let p = Pacer::new(Duration::from_micros(500), Duration::from_millis(1), WaitStrategy::Blocking);
        assert_eq!(p.release(10) - p.release(0), 5_000_000);
        for k in 0..20 {
            p.wait(k);
            // clock_nanosleep(TIMER_ABSTIME) never returns before the deadline.
            assert!(now_ns() >= p.release(k));
        }
        let s = Pacer::new(Duration::from_micros(200), Duration::ZERO, WaitStrategy::Spinning);
        s.wait(3);
        assert!(now_ns() >= s.release(3));
    }
}
