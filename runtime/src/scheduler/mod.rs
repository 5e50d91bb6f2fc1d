//! The tick loop: release tick `k` on its absolute deadline (real time) or as soon as every
//! command of `k−1` is in (lock-step), and time it all. What a tick means — which commands
//! apply, who missed, who is faulted — is the [`TickLedger`]'s; this loop only feeds it
//! from the ports and the processes, which sit behind the traits of [`ports`].

pub mod ports;
#[cfg(test)]
mod tests;

use crate::clock::WaitStrategy;
use crate::stats::Latency;
use crate::tick::{AgentCounts, Fault, FaultCause, HoldPolicy, TickLedger, TooManyAgents};
use crate::timeouts::{
    CHILD_LOOK_INTERVAL, FAULT_GRACE_TICKS, KILL_REAP_WAIT, LOCKSTEP_SILENCE, LOCKSTEP_WAKE_LIMIT, REAP_POLL, SCHEDULE_LEAD, WARMUP_TICKS,
};
use cohort_msgs::{CommandMsg, TickMsg};
use ports::{Clock, Processes, Schedule, TickPorts};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Realtime,
    Lockstep,
}

/// What the loop is asked to do.
#[derive(Debug, Clone)]
pub struct LoopConfig {
    pub mode: Mode,
    pub agents: usize,
    pub ticks: u64,
    pub period: Duration,
    pub wait: WaitStrategy,
    /// Real time: how long a late agent's command holds, and what brings it back.
    pub hold: HoldPolicy,
    /// `(tick, agent, signal)`: faults the scenario injects into real processes.
    pub injections: Vec<(u64, usize, i32)>,
    /// Lock-step: poll for the agents' commands this long before sleeping.
    pub poll: Duration,
}

/// Live figures for the progress line, and the latency histograms so far.
#[derive(Debug, Default)]
pub struct Progress {
    pub tick: AtomicU64,
    pub misses: AtomicU64,
    pub worst_ns: AtomicU64,
    /// Once a second of ticks the loop copies its histograms here (`try_lock` only, no
    /// allocation), for a thread that writes them to disk: a supervisor that is killed leaves
    /// them as of its last copy.
    pub histograms: std::sync::Mutex<Option<Histograms>>,
}

/// A copy of the loop's latency histograms, as of `ticks`.
#[derive(Debug, Clone)]
pub struct Histograms {
    pub ticks: u64,
    /// Newer than what was last taken.
    pub fresh: bool,
    pub wake: Latency,
    pub end_to_end: Latency,
    pub compute: Vec<Latency>,
    pub state_to_command: Vec<Latency>,
}

impl Histograms {
    fn like(r: &LoopResult) -> Self {
        Histograms {
            ticks: 0,
            fresh: false,
            wake: r.wake.clone(),
            end_to_end: r.end_to_end.clone(),
            compute: r.compute.clone(),
            state_to_command: r.state_to_command.clone(),
        }
    }

    fn copy_from(&mut self, r: &LoopResult) {
        self.wake.copy_from(&r.wake);
        self.end_to_end.copy_from(&r.end_to_end);
        for (a, b) in self.compute.iter_mut().zip(&r.compute) {
            a.copy_from(b);
        }
        for (a, b) in self.state_to_command.iter_mut().zip(&r.state_to_command) {
            a.copy_from(b);
        }
        self.ticks = r.ticks_done;
        self.fresh = true;
    }
}

/// Everything the loop measured.
#[derive(Debug)]
pub struct LoopResult {
    pub ticks_done: u64,
    pub wake: Latency,
    pub end_to_end: Latency,
    pub compute: Vec<Latency>,
    pub state_to_command: Vec<Latency>,
    /// What the ledger counted per agent: misses, late answers, times out and back in.
    pub counts: Vec<AgentCounts>,
    /// Each agent's fault (tick and cause), and the cause in words.
    pub faults: Vec<Option<AgentFault>>,
    pub plant_died: Option<String>,
    pub interrupted: bool,
    /// Ticks the scheduler itself woke more than a period late (machine stalls), and the
    /// time the schedule was shifted by for them.
    pub overruns: u64,
    pub shifted_ns: u64,
    /// Lock-step ticks the plant took longer than the silence limit to take (stopped?).
    pub plant_stalls: u64,
    /// Real time: measured (paced) ticks over budget — a deadline missed by any agent, or an
    /// end-to-end latency above the period — the first of them, and the slowest tick whose
    /// answers were all in, with its latency (the warm-up's lock-step ticks are not measured).
    pub over_budget: u64,
    /// Real time: paced ticks whose deadline was judged.
    pub budget_ticks: u64,
    pub first_over: Option<u64>,
    pub worst_tick: Option<(u64, u64)>,
}

/// An agent's fault as the run ends: when, why, and why in words.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AgentFault {
    pub fault: Fault,
    pub why: String,
}

/// Why the loop could not run.
#[derive(Debug, thiserror::Error)]
pub enum LoopError<E: std::fmt::Debug + std::fmt::Display> {
    #[error(transparent)]
    TooManyAgents(#[from] TooManyAgents),
    #[error("{0}")]
    Port(E),
}

/// Real time: the hold policy in force at the release of tick `k` — none during the warm-up
/// and the grace after it (misses are counted and commands held, nobody is put out).
pub fn hold_policy(k: u64, hold: HoldPolicy) -> Option<HoldPolicy> {
    (k > FAULT_GRACE_TICKS + WARMUP_TICKS).then_some(hold)
}

/// The loop's own state between ticks.
struct Run<'a, P: TickPorts, S: Processes, C: Clock> {
    cfg: &'a LoopConfig,
    ports: &'a P,
    procs: &'a mut S,
    clock: &'a C,
    progress: &'a Progress,
    ledger: TickLedger,
    res: LoopResult,
    last_look: u64,
    /// Ticks between two copies of the histograms for [`Progress::histograms`], and the next.
    snapshot_every: u64,
    next_snapshot: u64,
}

/// Runs the whole loop; returns what it measured (the run's processes are the caller's).
pub fn run<P, S, C>(cfg: &LoopConfig, ports: &P, procs: &mut S, clock: &C, progress: &Progress) -> Result<LoopResult, LoopError<P::Error>>
where
    P: TickPorts,
    P::Error: std::fmt::Debug + std::fmt::Display,
    S: Processes,
    C: Clock,
{
    let n = cfg.agents;
    let ledger = TickLedger::new(n)?;
    let res = LoopResult {
        ticks_done: 0,
        wake: Latency::new("scheduler wake-up"),
        end_to_end: Latency::new("end-to-end tick"),
        compute: (0..n).map(|i| Latency::new(format!("agent {i} compute"))).collect(),
        state_to_command: (0..n).map(|i| Latency::new(format!("agent {i} state→command"))).collect(),
        counts: vec![AgentCounts::default(); n],
        faults: vec![None; n],
        plant_died: None,
        interrupted: false,
        overruns: 0,
        shifted_ns: 0,
        plant_stalls: 0,
        over_budget: 0,
        budget_ticks: 0,
        first_over: None,
        worst_tick: None,
    };
    // The snapshot's storage, allocated here, before the loop.
    if let Ok(mut h) = progress.histograms.lock() {
        *h = Some(Histograms::like(&res));
    }
    let every = ((1.0 / cfg.period.as_secs_f64().max(1e-9)).round() as u64).max(1);
    let mut run = Run { cfg, ports, procs, clock, progress, ledger, res, last_look: 0, snapshot_every: every, next_snapshot: every };
    run.ticks().map_err(LoopError::Port)?;
    Ok(run.finish())
}

impl<P: TickPorts, S: Processes, C: Clock> Run<'_, P, S, C> {
    fn ticks(&mut self) -> Result<(), P::Error> {
        let cfg = self.cfg;
        let mut injections = cfg.injections.clone();
        injections.sort();
        injections.reverse();
        // Made when pacing begins, after the warm-up (lock-step: never).
        let mut schedule: Option<Box<dyn Schedule>> = None;
        let warmup = if cfg.mode == Mode::Realtime { WARMUP_TICKS.min(cfg.ticks) } else { 0 };
        let mut release_prev = 0u64;
        for k in 0..cfg.ticks {
            if self.procs.stop_requested() {
                self.res.interrupted = true;
                break;
            }
            let paced = cfg.mode == Mode::Realtime && k >= warmup;
            let release = if paced {
                let schedule = schedule.get_or_insert_with(|| self.clock.schedule(cfg.period, SCHEDULE_LEAD, cfg.wait));
                let late = schedule.wait(k - warmup);
                self.res.wake.record(late);
                if schedule.shift_after_overrun(late) {
                    self.res.overruns += 1;
                    self.res.shifted_ns += late;
                }
                schedule.release(k - warmup)
            } else {
                self.clock.now_ns()
            };
            if paced && k > warmup {
                self.collect(k - 1, Some(release))?;
                self.deadline(k - 1, hold_policy(k, cfg.hold), release_prev);
            }
            if self.clock.now_ns().saturating_sub(self.last_look) > CHILD_LOOK_INTERVAL.as_nanos() as u64 {
                self.last_look = self.clock.now_ns();
                if let Some(why) = self.procs.core_exited(k) {
                    self.res.plant_died = Some(why);
                    break;
                }
            }
            // Injected faults land as tick k goes out, after the answers to k − 1 are judged:
            // the first answer a killed or stopped agent cannot give is that to tick k.
            while injections.last().is_some_and(|&(at, _, _)| at <= k) {
                let Some((_, j, sig)) = injections.pop() else { break };
                self.inject(j, sig);
            }
            let verdict = self.ledger.release(k);
            self.ports.release(&TickMsg {
                tick: k,
                release_ns: release,
                safe_mask: verdict.safe.bits(),
                apply_mask: verdict.apply.bits(),
                out_mask: verdict.out.bits(),
                faulted_mask: verdict.faulted.bits(),
                stop: 0,
                _pad: 0,
            })?;
            if !paced {
                self.lockstep_wait(k, release)?;
                if self.res.plant_died.is_some() {
                    break;
                }
            }
            release_prev = release;
            self.res.ticks_done = k + 1;
            self.progress.tick.store(k + 1, Ordering::Relaxed);
            if k + 1 >= self.next_snapshot {
                // Skipped (tried next tick) while the writer holds it: never a wait.
                if let Ok(mut h) = self.progress.histograms.try_lock() {
                    if let Some(h) = h.as_mut() {
                        h.copy_from(&self.res);
                    }
                    self.next_snapshot = k + 1 + self.snapshot_every;
                }
            }
        }
        Ok(())
    }

    /// A fault the scenario injects. In lock-step a killed process is reaped before the next
    /// tick is released, so it cannot answer it.
    fn inject(&mut self, agent: usize, sig: i32) {
        self.procs.signal_agent(agent, sig);
        if self.cfg.mode == Mode::Lockstep && sig == libc::SIGKILL {
            let t0 = self.clock.now_ns();
            while self.procs.agent_alive(agent) && self.clock.now_ns() - t0 < KILL_REAP_WAIT.as_nanos() as u64 {
                self.clock.sleep(REAP_POLL);
            }
        }
    }

    /// Offers every command in the port to the ledger (answers to `tick`); times those taken
    /// that carry a command. An answer that says its controller halted goes to the ledger's
    /// halt rule, in time or not (rule 7).
    fn collect(&mut self, tick: u64, cutoff: Option<u64>) -> Result<(), P::Error> {
        let (ledger, res) = (&mut self.ledger, &mut self.res);
        self.ports.drain_commands(&mut |c: &CommandMsg| {
            let taken = ledger.offer(c.agent, c.tick, tick, c.stamp_ns, cutoff);
            let i = c.agent as usize;
            if c.halt != 0 {
                ledger.halt(i, c.tick, tick, c.halt, c.halt_latches != 0);
            } else if taken {
                res.compute[i].record(c.compute_ns);
                res.state_to_command[i].record(c.stamp_ns.saturating_sub(c.sensor_stamp_ns));
            }
        })
    }

    /// Real time: the deadline of the answers to `tick` (released at `release`) has passed.
    fn deadline(&mut self, tick: u64, hold: Option<HoldPolicy>, release: u64) {
        let procs = &mut *self.procs;
        // An agent already out (late past its budget) does not make every tick over budget.
        let out_before = self.ledger.benched();
        let report = self.ledger.deadline(tick, hold, |i| procs.agent_alive(i));
        self.progress.misses.fetch_add(report.missed.len() as u64, Ordering::Relaxed);
        self.res.budget_ticks += 1;
        let mut over = !report.missed.minus(out_before).is_empty();
        if let Some(last) = report.last_stamp.filter(|&s| s > 0) {
            let e2e = last.saturating_sub(release);
            self.res.end_to_end.record(e2e);
            self.progress.worst_ns.fetch_max(e2e, Ordering::Relaxed);
            over |= e2e > self.cfg.period.as_nanos() as u64;
            if report.missed.is_empty() && self.res.worst_tick.is_none_or(|(_, w)| e2e > w) {
                self.res.worst_tick = Some((tick, e2e));
            }
        }
        if over {
            self.res.over_budget += 1;
            self.res.first_over.get_or_insert(tick);
        }
    }

    /// Lock-step: waits until every live agent answered tick `k` and the plant has taken it.
    /// A dead process is faulted; an agent silent for [`LOCKSTEP_SILENCE`] after its sensing
    /// was out is faulted as silent (its own clock: others' answers do not restart it); a
    /// plant that has not taken the tick for that long is reported as stalled, not blamed on
    /// the agents.
    fn lockstep_wait(&mut self, k: u64, release: u64) -> Result<(), P::Error> {
        let spin = self.cfg.wait == WaitStrategy::Spinning;
        let limit = LOCKSTEP_SILENCE.as_nanos() as u64;
        let mut sensing_out: Option<u64> = None;
        let mut stall_counted = false;
        loop {
            if self.procs.stop_requested() {
                // Ctrl-C or SIGTERM while waiting (an agent may be stopped): end between ticks.
                return Ok(());
            }
            self.collect(k, None)?;
            let pending = self.ledger.pending();
            // The plant has taken the tick (and sent the agents their sensing): with every
            // agent faulted, the plant alone paces the run, so no tick is ever dropped.
            let plant_has_it = sensing_out.is_some() || self.ports.plant_reached(k)?;
            if plant_has_it && sensing_out.is_none() {
                sensing_out = Some(self.clock.now_ns());
            }
            if pending.is_empty() && plant_has_it {
                // Timed in lock-step runs only: a real-time run's warm-up is not measured.
                if self.cfg.mode == Mode::Lockstep {
                    let last = self.ledger.last_stamp().unwrap_or(release);
                    self.res.end_to_end.record(last.saturating_sub(release));
                }
                return Ok(());
            }
            if !plant_has_it {
                self.ports.wait_plant(self.cfg.poll, LOCKSTEP_WAKE_LIMIT)?;
            } else if spin {
                for _ in 0..4096 {
                    std::hint::spin_loop();
                }
            } else {
                self.ports.wait_commands(self.cfg.poll, LOCKSTEP_WAKE_LIMIT)?;
            }
            // Children are looked after every few ms, not at every wake-up: each look is a
            // `wait4` per child, several per tick otherwise.
            let now = self.clock.now_ns();
            if now.saturating_sub(self.last_look) > CHILD_LOOK_INTERVAL.as_nanos() as u64 {
                self.last_look = now;
                if let Some(why) = self.procs.core_exited(k) {
                    self.res.plant_died = Some(why);
                    return Ok(());
                }
                for i in pending.iter() {
                    if !self.procs.agent_alive(i) {
                        self.ledger.fault(i, k, FaultCause::Exited);
                    }
                }
            }
            match sensing_out {
                Some(t0) => {
                    self.ledger.fault_silent(k, now.saturating_sub(t0), limit);
                }
                None if !stall_counted && now.saturating_sub(release) > limit => {
                    // Counted (and reported at the end), never logged from the loop.
                    stall_counted = true;
                    self.res.plant_stalls += 1;
                }
                None => {}
            }
        }
    }

    fn finish(mut self) -> LoopResult {
        for i in 0..self.cfg.agents {
            self.res.counts[i] = self.ledger.counts(i);
            self.res.faults[i] = self.ledger.fault_of(i).map(|fault| {
                let why = match fault.cause {
                    FaultCause::Exited => format!("process exited ({})", self.procs.agent_exit(i)),
                    FaultCause::Misses(n) => format!("{n} deadline misses in a row, past the hold budget (latched)"),
                    FaultCause::Silent => format!("no command for {} s (stopped?)", LOCKSTEP_SILENCE.as_secs()),
                    FaultCause::Halted(code) => format!("halted (reason {code})"),
                };
                AgentFault { fault, why }
            });
        }
        self.res
    }
}
