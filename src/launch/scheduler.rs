//! The tick loop (ARCHITECTURE.md "The tick"): release tick k on its absolute deadline (real
//! time) or as soon as every command of k−1 is in (lock-step), count deadline misses per
//! agent, fault an agent after a run of misses or when its process dies, and time it all.

use super::children::ChildProc;
use super::signals::stop_requested;
use cohort_runtime::clock::{now_ns, Pacer, WaitStrategy};
use cohort_runtime::ipc::{Inlet, Outlet};
use cohort_msgs::{CommandMsg, TickMsg};
use cohort_runtime::stats::Latency;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Real time starts after this many ticks run in lock-step: the first ticks of every process
/// are slow (cold caches, first page faults, first samples), and a control loop would be
/// started in a safe state anyway. Misses are counted from then on, faults after a grace.
pub const WARMUP_TICKS: u64 = 100;
const GRACE_TICKS: u64 = WARMUP_TICKS + 100;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Realtime,
    Lockstep,
}

/// What the loop is asked to do.
pub struct LoopConfig {
    pub mode: Mode,
    pub ticks: u64,
    pub period: Duration,
    pub wait: WaitStrategy,
    /// Consecutive misses after which an agent is faulted.
    pub fault_after: u32,
    /// `(tick, agent, signal)`: faults the scenario injects into real processes.
    pub injections: Vec<(u64, usize, libc::c_int)>,
    /// Lock-step: poll for the agents' commands this long before sleeping.
    pub poll: Duration,
}

/// Live figures for the progress line.
#[derive(Default)]
pub struct Progress {
    pub tick: AtomicU64,
    pub misses: AtomicU64,
    pub worst_ns: AtomicU64,
}

/// Everything the loop measured.
pub struct LoopResult {
    pub ticks_done: u64,
    pub wake: Latency,
    pub end_to_end: Latency,
    pub compute: Vec<Latency>,
    pub state_to_command: Vec<Latency>,
    pub misses: Vec<u64>,
    /// Tick at which each agent was faulted, and why.
    pub faults: Vec<Option<(u64, String)>>,
    pub plant_died: Option<String>,
    pub interrupted: bool,
    /// Ticks the scheduler itself woke more than a period late (machine stalls), and the
    /// time the schedule was shifted by for them.
    pub overruns: u64,
    pub shifted_ns: u64,
}

pub struct Ports<'a> {
    pub ticks: &'a Outlet<TickMsg>,
    pub commands: &'a Inlet<CommandMsg>,
}

fn record(res: &mut LoopResult, c: &CommandMsg) {
    let i = c.agent as usize;
    if i < res.compute.len() {
        res.compute[i].record(c.compute_ns);
        res.state_to_command[i].record(c.stamp_ns.saturating_sub(c.sensor_stamp_ns));
    }
}

pub fn run(cfg: &LoopConfig, ports: &Ports<'_>, core: &mut [ChildProc], agents: &mut [ChildProc], progress: &Progress) -> Result<LoopResult, String> {
    let n = agents.len();
    let mut res = LoopResult {
        ticks_done: 0,
        wake: Latency::new("scheduler wake-up"),
        end_to_end: Latency::new("end-to-end tick"),
        compute: (0..n).map(|i| Latency::new(format!("agent {i} compute"))).collect(),
        state_to_command: (0..n).map(|i| Latency::new(format!("agent {i} state→command"))).collect(),
        misses: vec![0; n],
        faults: vec![None; n],
        plant_died: None,
        interrupted: false,
        overruns: 0,
        shifted_ns: 0,
    };
    let mut in_row = vec![0u32; n];
    let mut got = vec![false; n];
    let mut stamp = vec![0u64; n];
    let mut injections = cfg.injections.clone();
    injections.sort();
    let mut pacer = Pacer::new(cfg.period, Duration::from_millis(50), cfg.wait);
    let warmup = if cfg.mode == Mode::Realtime { WARMUP_TICKS.min(cfg.ticks) } else { 0 };
    let mut release_prev = 0u64;
    let mut last_look = 0u64;
    for k in 0..cfg.ticks {
        if stop_requested() {
            res.interrupted = true;
            break;
        }
        while let Some(&(at, j, sig)) = injections.first() {
            if at > k {
                break;
            }
            agents[j].signal(sig);
            injections.remove(0);
            if cfg.mode == Mode::Lockstep && sig == libc::SIGKILL {
                // Reap it before releasing the tick, so it cannot answer this one.
                let t0 = now_ns();
                while agents[j].alive() && now_ns() - t0 < 1_000_000_000 {
                    std::thread::sleep(Duration::from_micros(200));
                }
            }
        }
        if cfg.mode == Mode::Realtime && k == warmup {
            pacer = Pacer::new(cfg.period, Duration::from_millis(5), cfg.wait);
        }
        let paced = cfg.mode == Mode::Realtime && k >= warmup;
        let release = match paced {
            true => {
                let late = pacer.wait(k - warmup);
                res.wake.record(late);
                if pacer.shift_after_overrun(late) {
                    res.overruns += 1;
                    res.shifted_ns += late;
                }
                pacer.release(k - warmup)
            }
            false => now_ns(),
        };
        if paced && k > warmup {
            // Commands of tick k−1 are in time when published before this release.
            ports.commands.drain(|c| {
                let i = c.agent as usize;
                // A late command is a miss, not an answer: it is neither timed nor applied.
                if i < n && c.tick + 1 == k && !got[i] && c.stamp_ns <= release {
                    got[i] = true;
                    stamp[i] = c.stamp_ns;
                    record(&mut res, c);
                }
            })?;
            account(&mut res, &mut in_row, &got, &stamp, release_prev, if k > GRACE_TICKS { cfg.fault_after } else { u32::MAX }, k - 1, agents, progress);
        }
        if now_ns() - last_look > 10_000_000 {
            last_look = now_ns();
            if let Some(why) = core_died(core, k) {
                res.plant_died = Some(why);
                break;
            }
        }
        let mask = res.faults.iter().enumerate().filter(|(_, f)| f.is_some()).fold(0u64, |m, (i, _)| m | (1 << i.min(63)));
        let apply = if k == 0 { 0 } else { got.iter().enumerate().filter(|(_, &g)| g).fold(0u64, |m, (i, _)| m | (1 << i.min(63))) };
        ports.ticks.send_with(|t| {
            t.tick = k;
            t.release_ns = release;
            t.safe_mask = mask;
            t.apply_mask = apply & !mask;
        })?;
        got.iter_mut().for_each(|g| *g = false);
        if !paced {
            lockstep_wait(&mut res, ports, &mut got, &mut stamp, k, release, agents, core, cfg.wait == WaitStrategy::Spinning, &mut last_look, cfg.poll)?;
            if res.plant_died.is_some() {
                break;
            }
        }
        release_prev = release;
        res.ticks_done = k + 1;
        progress.tick.store(k + 1, Ordering::Relaxed);
    }
    Ok(res)
}

/// Real time: misses of tick `k` (not in before the next release), faults after a run of them.
#[allow(clippy::too_many_arguments)]
fn account(res: &mut LoopResult, in_row: &mut [u32], got: &[bool], stamp: &[u64], release: u64, fault_after: u32, k: u64, agents: &mut [ChildProc], progress: &Progress) {
    let mut last = 0;
    for i in 0..in_row.len() {
        if res.faults[i].is_some() {
            continue;
        }
        if got[i] {
            in_row[i] = 0;
            last = last.max(stamp[i]);
        } else {
            in_row[i] += 1;
            res.misses[i] += 1;
            progress.misses.fetch_add(1, Ordering::Relaxed);
            if !agents[i].alive() {
                res.faults[i] = Some((k, format!("process exited ({:?})", agents[i].exited)));
            } else if in_row[i] >= fault_after {
                res.faults[i] = Some((k, format!("{} deadline misses in a row", in_row[i])));
            }
        }
    }
    if last > 0 {
        let e2e = last.saturating_sub(release);
        res.end_to_end.record(e2e);
        progress.worst_ns.fetch_max(e2e, Ordering::Relaxed);
    }
}

/// The run cannot go on without the plant or the IO process: the first of them that exited.
fn core_died(core: &mut [ChildProc], k: u64) -> Option<String> {
    let c = core.iter_mut().find_map(|c| (!c.alive()).then_some(c))?;
    Some(format!("{} process exited at tick {k}: {}", c.role, c.last_words()))
}

/// Lock-step: wait until every live agent answered tick `k`; a dead process is faulted, a
/// silent one (stopped) after two seconds without progress.
#[allow(clippy::too_many_arguments)]
fn lockstep_wait(res: &mut LoopResult, ports: &Ports<'_>, got: &mut [bool], stamp: &mut [u64], k: u64, release: u64, agents: &mut [ChildProc], core: &mut [ChildProc], spin: bool, last_look: &mut u64, poll: Duration) -> Result<(), String> {
    let n = got.len();
    let mut quiet_since = now_ns();
    loop {
        ports.commands.drain(|c| {
            let i = c.agent as usize;
            if i < n && c.tick == k && !got[i] {
                got[i] = true;
                stamp[i] = c.stamp_ns;
                record(res, c);
            }
        })?;
        let pending = (0..n).filter(|&i| res.faults[i].is_none() && !got[i]).count();
        if pending == 0 {
            let last = (0..n).filter(|&i| got[i]).map(|i| stamp[i]).max().unwrap_or(release);
            res.end_to_end.record(last.saturating_sub(release));
            return Ok(());
        }
        if spin {
            // Busy-poll; look after the children every few thousand rounds.
            for _ in 0..4096 {
                std::hint::spin_loop();
            }
        } else {
            ports.commands.wait_polling_first(poll, Some(Duration::from_millis(50)))?;
        }
        // Children are looked after every 10 ms, not at every wake-up: each look is a
        // `wait4` per child, several per tick otherwise.
        if now_ns() - *last_look > 10_000_000 {
            *last_look = now_ns();
            if let Some(why) = core_died(core, k) {
                res.plant_died = Some(why);
                return Ok(());
            }
            for i in 0..n {
                if res.faults[i].is_none() && !got[i] && !agents[i].alive() {
                    res.faults[i] = Some((k, format!("process exited ({:?})", agents[i].exited)));
                }
            }
        }
        if got.iter().any(|&g| g) {
            quiet_since = now_ns();
        }
        if now_ns() - quiet_since > 2_000_000_000 {
            for i in 0..n {
                if res.faults[i].is_none() && !got[i] {
                    res.faults[i] = Some((k, "no command for 2 s (stopped?)".into()));
                }
            }
        }
    }
}
