//! The scheduler's book of a tick: which answers (commands) of the previous tick are in,
//! which of them apply, which agents missed their deadline, and which are faulted and why.
//! Pure: no clocks, processes or IPC; times are plain nanosecond stamps handed in.
//!
//! The rules, in the order a tick uses them:
//! 1. **Offer.** An answer counts once, from a known agent, for the tick being collected; in
//!    real time only if it was stamped no later than the release it had to precede (a late
//!    answer is a miss, neither timed nor applied).
//! 2. **Deadline** (real time). At the release of tick `k`, each live agent without an answer
//!    to `k−1` has missed: its run of misses grows; a dead process is faulted at once; a run of
//!    `fault_after` misses faults the agent. An answer resets the run.
//! 3. **Release.** Tick `k` applies the answers that are in (none at tick 0), except those of
//!    faulted agents, which are held in their safe state. Then collection starts afresh.
//! 4. **Faults latch**: the first fault of an agent is kept, with its tick and cause.
//! 5. **Silence** (lock-step): a live agent that has not answered a tick within the silence
//!    limit of having its sensing is faulted; others answering does not restart its clock.

use super::agent_set::AgentSet;

/// Why an agent was faulted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultCause {
    /// Its process exited (was killed, crashed, or ended).
    Exited,
    /// This many deadline misses in a row (real time).
    Misses(u32),
    /// Lock-step: no answer for the silence limit (stopped, or hung).
    Silent,
}

/// An agent's fault: the tick it was declared at, and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fault {
    pub tick: u64,
    pub cause: FaultCause,
}

/// What a released tick tells every role.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Verdict {
    pub tick: u64,
    /// Agents held in their safe state (faulted).
    pub safe: AgentSet,
    /// Agents whose answer to `tick − 1` is in and is applied.
    pub apply: AgentSet,
}

/// What the deadline of one tick found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DeadlineReport {
    /// Live agents that missed it.
    pub missed: AgentSet,
    /// Agents faulted by it.
    pub faulted: AgentSet,
    /// The newest stamp among the live agents' answers (`None`: no answer in).
    pub last_stamp: Option<u64>,
}

/// A run of `n` agents has more than [`AgentSet::CAPACITY`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{agents} agents: a run has at most {} (one bit each in the tick message)", AgentSet::CAPACITY)]
pub struct TooManyAgents {
    pub agents: usize,
}

/// The scheduler's ledger over a run of `n` agents.
#[derive(Debug, Clone)]
pub struct TickLedger {
    n: usize,
    answered: AgentSet,
    stamps: Vec<u64>,
    in_row: Vec<u32>,
    misses: Vec<u64>,
    faults: Vec<Option<Fault>>,
}

impl TickLedger {
    pub fn new(n: usize) -> Result<Self, TooManyAgents> {
        if n > AgentSet::CAPACITY {
            return Err(TooManyAgents { agents: n });
        }
        Ok(TickLedger { n, answered: AgentSet::EMPTY, stamps: vec![0; n], in_row: vec![0; n], misses: vec![0; n], faults: vec![None; n] })
    }

    pub fn agents(&self) -> usize {
        self.n
    }

    /// Rule 1: offers `agent`'s answer to tick `answers`, stamped `stamp`, while the ledger
    /// collects answers to tick `collecting`; `cutoff` (real time): the release the answer had
    /// to precede. `true`: it is taken (the caller times it).
    pub fn offer(&mut self, agent: u32, answers: u64, collecting: u64, stamp: u64, cutoff: Option<u64>) -> bool {
        let i = agent as usize;
        let in_time = cutoff.is_none_or(|c| stamp <= c);
        if i >= self.n || answers != collecting || self.answered.contains(i) || !in_time {
            return false;
        }
        self.answered.insert(i);
        self.stamps[i] = stamp;
        true
    }

    /// Rule 2: the deadline for the answers to `tick` has passed. `fault_after`: misses in a
    /// row that fault an agent (`None`: count, never fault — the grace after start-up);
    /// `alive(i)`: whether agent `i`'s process still runs (asked only of agents that missed).
    pub fn deadline(&mut self, tick: u64, fault_after: Option<u32>, mut alive: impl FnMut(usize) -> bool) -> DeadlineReport {
        let mut report = DeadlineReport::default();
        for i in 0..self.n {
            if self.faults[i].is_some() {
                continue;
            }
            if self.answered.contains(i) {
                self.in_row[i] = 0;
                report.last_stamp = Some(report.last_stamp.map_or(self.stamps[i], |s: u64| s.max(self.stamps[i])));
                continue;
            }
            self.in_row[i] = self.in_row[i].saturating_add(1);
            self.misses[i] += 1;
            report.missed.insert(i);
            let cause = if !alive(i) {
                Some(FaultCause::Exited)
            } else if fault_after.is_some_and(|f| self.in_row[i] >= f) {
                Some(FaultCause::Misses(self.in_row[i]))
            } else {
                None
            };
            if let Some(cause) = cause {
                self.fault(i, tick, cause);
                report.faulted.insert(i);
            }
        }
        report
    }

    /// Rule 5 (lock-step): the live agents still without an answer to `tick` once they have
    /// had their sensing for `waited_ns` are faulted as silent when that exceeds `limit_ns`.
    /// Each agent's wait starts when its sensing was out, never reset by another's answer.
    pub fn fault_silent(&mut self, tick: u64, waited_ns: u64, limit_ns: u64) -> AgentSet {
        if waited_ns <= limit_ns {
            return AgentSet::EMPTY;
        }
        let silent = self.pending();
        for i in silent.iter() {
            self.fault(i, tick, FaultCause::Silent);
        }
        silent
    }

    /// Lock-step: the live agents whose answer is not yet in.
    pub fn pending(&self) -> AgentSet {
        AgentSet::first(self.n).minus(self.answered).minus(self.faulted())
    }

    /// The newest stamp among every answer in (`None`: none).
    pub fn last_stamp(&self) -> Option<u64> {
        self.answered.iter().map(|i| self.stamps[i]).max()
    }

    /// The answers in so far.
    pub fn answered(&self) -> AgentSet {
        self.answered
    }

    /// Rule 4: faults agent `i` at `tick`; `false` when it already was (the first fault stays).
    pub fn fault(&mut self, i: usize, tick: u64, cause: FaultCause) -> bool {
        match self.faults.get_mut(i) {
            Some(f @ None) => {
                *f = Some(Fault { tick, cause });
                true
            }
            _ => false,
        }
    }

    /// Rule 3: releases `tick`: what applies and what is safe; collection starts afresh.
    pub fn release(&mut self, tick: u64) -> Verdict {
        let safe = self.faulted();
        let apply = if tick == 0 { AgentSet::EMPTY } else { self.answered.minus(safe) };
        self.answered = AgentSet::EMPTY;
        Verdict { tick, safe, apply }
    }

    pub fn faulted(&self) -> AgentSet {
        (0..self.n).filter(|&i| self.faults[i].is_some()).collect()
    }

    pub fn fault_of(&self, i: usize) -> Option<Fault> {
        self.faults.get(i).copied().flatten()
    }

    /// Deadline misses of agent `i` so far.
    pub fn misses(&self, i: usize) -> u64 {
        self.misses.get(i).copied().unwrap_or(0)
    }
}

#[cfg(test)]
#[path = "ledger_tests.rs"]
mod tests;
