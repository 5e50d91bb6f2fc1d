//! The scheduler's book of a tick: which answers (commands) of the previous tick are in,
//! which of them apply, which agents missed their deadline, and which are faulted and why.
//! Pure: no clocks, processes or IPC; times are plain nanosecond stamps handed in.
//!
//! The rules, in the order a tick uses them:
//! 1. **Offer.** An answer counts once, from a known agent, for the tick being collected; in
//!    real time only if it was stamped no later than the release it had to precede (a late
//!    answer is a miss, neither timed nor applied).
//! 2. **Deadline** (real time). At the release of tick `k`, each live agent without an answer
//!    to `k−1` has missed: its run of misses grows and its previous command holds; a dead
//!    process is faulted at once. Under the [`HoldPolicy`], a run of misses longer than the
//!    hold budget puts the agent out: its actuators go to their safe state. An answer resets
//!    the run.
//! 3. **Re-admission.** An agent out for lateness comes back in once it has answered in time
//!    for the policy's run of ticks (a miss restarts that run), or never, when the policy
//!    latches: then lateness past the budget is a fault. Back in at release `k`, it is still
//!    held safe for `k`: its answer to `k − 1`, and its partners', were computed with it out;
//!    from `k` on everyone computes with it in, so its commands apply from `k + 1`.
//! 4. **Release.** Tick `k` applies the answers that are in (none at tick 0), except those of
//!    agents out (faulted, or out for lateness) and of agents whose answer paused, which are
//!    held in their safe state. It names who is out (the membership every controller acts on)
//!    and who of them is faulted. Then collection starts afresh.
//! 5. **Faults latch**: the first fault of an agent is kept, with its tick and cause.
//! 6. **Silence** (lock-step): a live agent that has not answered a tick within the silence
//!    limit of having its sensing is faulted; others answering does not restart its clock.
//! 7. **Halt**: an agent whose controller says it cannot go on for good (a lone survivor whose
//!    partners are faulted) is faulted with the reason it gave, whether its answer was in time
//!    or not; one that pauses (its partners are only out for lateness) has its actuators made
//!    safe for the tick its answer applies to, and stays in.

use super::agent_set::AgentSet;

/// Why an agent was faulted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultCause {
    /// Its process exited (was killed, crashed, or ended).
    Exited,
    /// Real time, latched policy: this many deadline misses in a row, past the hold budget.
    Misses(u32),
    /// Lock-step: no answer for the silence limit (stopped, or hung).
    Silent,
    /// Its controller halted with this reason code (the messages crate names the codes).
    Halted(u32),
}

/// What happens to an agent that answers again after being out for lateness.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Readmit {
    /// Back in after this many answers in time in a row.
    AfterInTime(u32),
    /// Never: lateness past the hold budget is a latched fault, as on a drive.
    Latched,
}

/// Real time: how long a late agent's previous command is held, and what brings it back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HoldPolicy {
    /// Misses in a row during which the previous command holds; one more puts the agent out.
    pub hold_ticks: u32,
    pub readmit: Readmit,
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
    /// Agents whose actuators are held in their safe state: out, or paused.
    pub safe: AgentSet,
    /// Agents whose answer to `tick − 1` is in and is applied.
    pub apply: AgentSet,
    /// Agents out of the collective: faulted, or late past the hold budget.
    pub out: AgentSet,
    /// Agents faulted (out for good).
    pub faulted: AgentSet,
}

/// What the deadline of one tick found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DeadlineReport {
    /// Live agents that missed it.
    pub missed: AgentSet,
    /// Agents faulted by it.
    pub faulted: AgentSet,
    /// Agents put out for lateness by it (past the hold budget; not faulted).
    pub benched: AgentSet,
    /// Agents back in by it (re-admitted after a run of answers in time).
    pub readmitted: AgentSet,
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
    faults: Vec<Option<Fault>>,
    /// Out for lateness (not faulted), and each one's run of answers in time since.
    benched: AgentSet,
    in_time: Vec<u32>,
    /// Answers in that paused (their actuators safe for the tick they apply to).
    paused: AgentSet,
    /// Re-admitted at this deadline: in from the next release, still safe for it (rule 3).
    entering: AgentSet,
    counts: Vec<AgentCounts>,
}

/// What the ledger counted for one agent over the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AgentCounts {
    /// Deadline misses (its previous command held, or its actuators already safe).
    pub misses: u64,
    /// Answers that came after the release they had to precede (discarded, never applied).
    pub late: u64,
    /// Times it was put out for lateness, and times it was re-admitted.
    pub benched: u64,
    pub readmitted: u64,
    /// Answers that paused (its controller waiting for partners out for lateness).
    pub paused: u64,
}

impl TickLedger {
    pub fn new(n: usize) -> Result<Self, TooManyAgents> {
        if n > AgentSet::CAPACITY {
            return Err(TooManyAgents { agents: n });
        }
        Ok(TickLedger {
            n,
            answered: AgentSet::EMPTY,
            stamps: vec![0; n],
            in_row: vec![0; n],
            faults: vec![None; n],
            benched: AgentSet::EMPTY,
            in_time: vec![0; n],
            paused: AgentSet::EMPTY,
            entering: AgentSet::EMPTY,
            counts: vec![AgentCounts::default(); n],
        })
    }

    pub fn agents(&self) -> usize {
        self.n
    }

    /// Rule 1: offers `agent`'s answer to tick `answers`, stamped `stamp`, while the ledger
    /// collects answers to tick `collecting`; `cutoff` (real time): the release the answer had
    /// to precede. `true`: it is taken (the caller times it).
    /// An answer to an older tick, or one stamped after its cutoff, is counted as late (not
    /// for a faulted agent: nothing of it applies any more).
    pub fn offer(&mut self, agent: u32, answers: u64, collecting: u64, stamp: u64, cutoff: Option<u64>) -> bool {
        let i = agent as usize;
        if i >= self.n || self.faults[i].is_some() {
            return false;
        }
        let in_time = cutoff.is_none_or(|c| stamp <= c);
        if answers < collecting || (answers == collecting && !in_time) {
            self.counts[i].late += 1;
            return false;
        }
        if answers != collecting || self.answered.contains(i) {
            return false;
        }
        self.answered.insert(i);
        self.stamps[i] = stamp;
        true
    }

    /// Rules 2 and 3: the deadline for the answers to `tick` has passed. `policy`: the hold
    /// budget and re-admission (`None`: count misses, never put anyone out — the grace after
    /// start-up); `alive(i)`: whether agent `i`'s process still runs (asked only of agents
    /// that missed).
    pub fn deadline(&mut self, tick: u64, policy: Option<HoldPolicy>, mut alive: impl FnMut(usize) -> bool) -> DeadlineReport {
        let mut report = DeadlineReport::default();
        for i in 0..self.n {
            if self.faults[i].is_some() {
                continue;
            }
            if self.answered.contains(i) {
                self.in_row[i] = 0;
                report.last_stamp = Some(report.last_stamp.map_or(self.stamps[i], |s: u64| s.max(self.stamps[i])));
                if self.benched.contains(i) {
                    self.in_time[i] = self.in_time[i].saturating_add(1);
                    if let Some(Readmit::AfterInTime(run)) = policy.map(|p| p.readmit) {
                        if self.in_time[i] >= run {
                            self.benched.remove(i);
                            self.entering.insert(i);
                            self.counts[i].readmitted += 1;
                            report.readmitted.insert(i);
                        }
                    }
                }
                continue;
            }
            self.in_row[i] = self.in_row[i].saturating_add(1);
            self.in_time[i] = 0;
            self.counts[i].misses += 1;
            report.missed.insert(i);
            if !alive(i) {
                self.fault(i, tick, FaultCause::Exited);
                report.faulted.insert(i);
                continue;
            }
            let Some(policy) = policy else { continue };
            if self.in_row[i] <= policy.hold_ticks || self.benched.contains(i) {
                continue;
            }
            match policy.readmit {
                Readmit::Latched => {
                    self.fault(i, tick, FaultCause::Misses(self.in_row[i]));
                    report.faulted.insert(i);
                }
                Readmit::AfterInTime(_) => {
                    self.benched.insert(i);
                    self.counts[i].benched += 1;
                    report.benched.insert(i);
                }
            }
        }
        report
    }

    /// Rule 6 (lock-step): the live agents still without an answer to `tick` once they have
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

    /// Rules 5 and 7: faults agent `i` at `tick`; `false` when it already was (the first fault stays).
    pub fn fault(&mut self, i: usize, tick: u64, cause: FaultCause) -> bool {
        match self.faults.get_mut(i) {
            Some(f @ None) => {
                *f = Some(Fault { tick, cause });
                true
            }
            _ => false,
        }
    }

    /// Rule 4: releases `tick`: what applies, what is safe, who is out; collection starts
    /// afresh.
    pub fn release(&mut self, tick: u64) -> Verdict {
        let out = self.out();
        let safe = out.union(self.paused).union(self.entering);
        let apply = if tick == 0 { AgentSet::EMPTY } else { self.answered.minus(safe) };
        self.answered = AgentSet::EMPTY;
        self.paused = AgentSet::EMPTY;
        self.entering = AgentSet::EMPTY;
        Verdict { tick, safe, apply, out, faulted: self.faulted() }
    }

    /// Rule 7: agent `i`'s answer to `answers` (while collecting `collecting`) says its
    /// controller halted with `code`. A halt for good faults it, dated `collecting` (even from
    /// a late answer: it will not answer otherwise again); a pause makes its actuators safe
    /// for the tick its answer applies to, if that answer was taken. `true`: the agent was
    /// faulted by it.
    pub fn halt(&mut self, i: usize, answers: u64, collecting: u64, code: u32, latches: bool) -> bool {
        if i >= self.n || answers > collecting {
            return false;
        }
        if latches {
            return self.fault(i, collecting, FaultCause::Halted(code));
        }
        if answers == collecting && self.answered.contains(i) && !self.paused.contains(i) {
            self.paused.insert(i);
            self.counts[i].paused += 1;
        }
        false
    }

    /// The agents held in their safe state: faulted, or out for lateness.
    pub fn out(&self) -> AgentSet {
        self.faulted().union(self.benched)
    }

    /// Out for lateness, waiting to be re-admitted.
    pub fn benched(&self) -> AgentSet {
        self.benched
    }

    /// What was counted for agent `i` (zero for an agent not in the run).
    pub fn counts(&self, i: usize) -> AgentCounts {
        self.counts.get(i).copied().unwrap_or_default()
    }

    pub fn faulted(&self) -> AgentSet {
        (0..self.n).filter(|&i| self.faults[i].is_some()).collect()
    }

    pub fn fault_of(&self, i: usize) -> Option<Fault> {
        self.faults.get(i).copied().flatten()
    }
}

#[cfg(test)]
#[path = "ledger_tests.rs"]
mod tests;
