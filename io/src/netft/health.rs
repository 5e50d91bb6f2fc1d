//! The sensor's health, decided from the newest record and the time it arrived. The decision
//! takes `now` as an argument and reads no clock, so it is deterministic under test.

use super::rdt::Status;
use std::time::{Duration, Instant};

/// Default silence after which a sensor is faulted.
pub const DEFAULT_SILENCE_TIMEOUT: Duration = Duration::from_millis(5);

/// Why the sensor's values must not be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FaultReason {
    /// No record has arrived yet.
    NoData,
    /// No new record for `elapsed` (≥ the silence timeout).
    Silent { elapsed: Duration },
    /// The newest record reports saturation (status bit 17); the whole status word.
    Saturated { status: u32 },
    /// The newest record reports another fault; the whole status word.
    Status { status: u32 },
}

/// The sensor's health at a given instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Health {
    /// Fresh data, status 0.
    Ok,
    /// Fresh data, monitor condition latched (status 0x80010000): usable, but a threshold was
    /// crossed; clear it with reset-latch (0x0041).
    Warning,
    /// Do not use the values.
    Fault(FaultReason),
}

impl Health {
    pub const fn is_fault(self) -> bool {
        matches!(self, Health::Fault(_))
    }
}

/// Remembers when the newest record arrived and what its status was.
#[derive(Debug, Clone)]
pub struct HealthMonitor {
    timeout: Duration,
    last: Option<(Instant, Status)>,
}

impl HealthMonitor {
    /// `timeout`: silence after which the sensor is faulted (see [`DEFAULT_SILENCE_TIMEOUT`]).
    pub fn new(timeout: Duration) -> HealthMonitor {
        HealthMonitor { timeout, last: None }
    }

    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// A new (newest) record with status word `status` arrived at `at`.
    pub fn on_record(&mut self, at: Instant, status: u32) {
        self.last = Some((at, Status::classify(status)));
    }

    /// When the newest record arrived.
    pub fn last_record_at(&self) -> Option<Instant> {
        self.last.map(|(t, _)| t)
    }

    /// Forget everything: [`FaultReason::NoData`] until the next record.
    pub fn clear(&mut self) {
        self.last = None;
    }

    /// Health at `now`: silence is checked first (a silent sensor's last status is stale), then
    /// the newest record's status. A sensor silent for exactly the timeout is faulted.
    pub fn health(&self, now: Instant) -> Health {
        let Some((at, status)) = self.last else {
            return Health::Fault(FaultReason::NoData);
        };
        let elapsed = now.saturating_duration_since(at);
        if elapsed >= self.timeout {
            return Health::Fault(FaultReason::Silent { elapsed });
        }
        match status {
            Status::Healthy => Health::Ok,
            Status::LatchedMonitor => Health::Warning,
            Status::Saturation(status) => Health::Fault(FaultReason::Saturated { status }),
            Status::Fault(status) => Health::Fault(FaultReason::Status { status }),
        }
    }
}

impl Default for HealthMonitor {
    fn default() -> Self {
        HealthMonitor::new(DEFAULT_SILENCE_TIMEOUT)
    }
}
