//! Heartbeat consumer for one node: the timer starts when monitoring is armed (so a node that
//! never sends a heartbeat is caught too) and restarts at every heartbeat; more than `timeout`
//! without one is a loss. A loss is latched until a heartbeat arrives again. Pure: time is
//! given as `now`.

use super::cob::NmtState;
use std::time::Duration;

/// What the monitor says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeartbeatStatus {
    /// Not armed yet.
    Idle,
    /// Heartbeats arriving in time.
    Alive,
    /// None for longer than the timeout.
    Lost,
}

/// Heartbeat consumer for one node.
#[derive(Debug, Clone)]
pub struct HeartbeatMonitor {
    timeout: Duration,
    armed_at: Option<Duration>,
    last_seen: Option<Duration>,
    last_state: Option<NmtState>,
    lost: bool,
    losses: u64,
}

impl HeartbeatMonitor {
    /// A monitor with this consumer timeout, not armed.
    pub fn new(timeout: Duration) -> Self {
        Self { timeout, armed_at: None, last_seen: None, last_state: None, lost: false, losses: 0 }
    }

    /// Start watching at `now`.
    pub fn arm(&mut self, now: Duration) {
        self.armed_at = Some(now);
        self.lost = false;
    }

    /// Stop watching.
    pub fn disarm(&mut self) {
        self.armed_at = None;
        self.lost = false;
    }

    /// A heartbeat (or boot-up) arrived.
    pub fn on_heartbeat(&mut self, now: Duration, state: NmtState) {
        self.last_seen = Some(now);
        self.last_state = Some(state);
        self.lost = false;
    }

    /// Check at `now`. Returns `Lost` once per loss in `newly_lost`.
    pub fn check(&mut self, now: Duration) -> (HeartbeatStatus, bool) {
        let Some(armed) = self.armed_at else {
            return (HeartbeatStatus::Idle, false);
        };
        let since = self.last_seen.filter(|t| *t >= armed).unwrap_or(armed);
        if now.saturating_sub(since) > self.timeout {
            let newly = !self.lost;
            if newly {
                self.losses += 1;
            }
            self.lost = true;
            (HeartbeatStatus::Lost, newly)
        } else if self.lost {
            (HeartbeatStatus::Lost, false)
        } else {
            (HeartbeatStatus::Alive, false)
        }
    }

    /// The last NMT state reported.
    pub fn last_state(&self) -> Option<NmtState> {
        self.last_state
    }

    /// When the last heartbeat arrived.
    pub fn last_seen(&self) -> Option<Duration> {
        self.last_seen
    }

    /// Losses so far.
    pub fn losses(&self) -> u64 {
        self.losses
    }

    /// The consumer timeout.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }
}
