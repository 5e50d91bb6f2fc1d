//! The end of a run: the timing table (p50 … p99.99, max, misses), the criteria the plant
//! judged, where the record and histograms went, and the verdict. A progress line while it
//! runs, only when stdout is a terminal.

use cohort_agents::interface::Halt;
use cohort_record::StreamReport;
use cohort_runtime::scheduler::{AgentFault, LoopResult, Mode, Progress};
use cohort_runtime::stats::{table_header, table_row, Latency};
use cohort_runtime::tick::{AgentCounts, FaultCause, HoldPolicy, Readmit};
use cohort_scenario::degradation::Divergence;
use cohort_scenario::{FaultKind, Scenario};
use std::io::{IsTerminal, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Prints `t = … s, ticks, misses, worst` twice a second; returns the flag that stops it.
pub fn progress_thread(
    p: Arc<Progress>,
    ticks: u64,
    period: f64,
    out: std::path::PathBuf,
    mode: Mode,
) -> Result<(Arc<AtomicBool>, std::thread::JoinHandle<()>), std::io::Error> {
    let on = Arc::new(AtomicBool::new(true));
    let flag = on.clone();
    let terminal = std::io::stdout().is_terminal();
    let handle = std::thread::Builder::new().name("progress".into()).spawn(move || {
        let mut printed = false;
        let mut passes = 0u64;
        while flag.load(Ordering::Relaxed) {
            let k = p.tick.load(Ordering::Relaxed);
            let (t, misses, worst) =
                (k as f64 * period, p.misses.load(Ordering::Relaxed), p.worst_ns.load(Ordering::Relaxed) as f64 / 1000.0);
            if terminal {
                print!("\r  t = {t:8.3} s  tick {k:>8}/{ticks}  misses {misses:>6}  worst tick {worst:>8.1} µs ");
                let _ = std::io::stdout().flush();
                printed = true;
            } else if passes > 0 && passes.is_multiple_of(PIPED_EVERY) {
                // Piped (a log, CI): a plain line now and then, never a silent phase.
                println!("progress: t = {t:.3} s, tick {k}/{ticks}, misses {misses}, worst tick {worst:.1} µs");
            }
            if passes > 0 && passes.is_multiple_of(HISTOGRAMS_EVERY) {
                write_snapshot(&p, &out, mode);
            }
            passes += 1;
            std::thread::sleep(cohort_runtime::timeouts::PROGRESS_INTERVAL);
        }
        if printed {
            println!();
        }
    })?;
    Ok((on, handle))
}

/// The histograms so far (the loop's last copy, taken with `try_lock`: the loop never waits
/// for this thread), written where the final ones go: a killed supervisor leaves them.
fn write_snapshot(p: &Progress, out: &Path, mode: Mode) {
    let snapshot = match p.histograms.try_lock() {
        Ok(mut h) => match h.as_mut().filter(|h| h.fresh) {
            Some(h) => {
                h.fresh = false;
                h.clone()
            }
            None => return,
        },
        Err(_) => return,
    };
    let mut r = write_histogram(out, "end_to_end.hgrm", &snapshot.end_to_end);
    if mode == Mode::Realtime {
        r = r.and(write_histogram(out, "wake_up.hgrm", &snapshot.wake));
    }
    for (i, (c, s)) in snapshot.compute.iter().zip(&snapshot.state_to_command).enumerate() {
        r = r.and(write_histogram(out, &format!("agent{i}_compute.hgrm"), c));
        r = r.and(write_histogram(out, &format!("agent{i}_state_to_command.hgrm"), s));
    }
    if let Err(e) = r {
        log::warn!("histograms so far: {e}");
    }
}

/// Histograms reach the disk every this many refreshes (2 s).
const HISTOGRAMS_EVERY: u64 = 4;

/// Piped output: one progress line every this many refreshes (5 s).
const PIPED_EVERY: u64 = 10;

/// A fault in words: a halt by its reason, anything else as the scheduler put it.
fn describe(f: &AgentFault) -> String {
    match f.fault.cause {
        FaultCause::Halted(code) => match Halt::from_code(code) {
            Some(h) => format!("halted: {h}"),
            None => f.why.clone(),
        },
        _ => f.why.clone(),
    }
}

/// What the scheduler counted for one agent, by the names `timing.json` and `criteria.json`
/// give them.
fn ledger_counts(c: AgentCounts) -> [(&'static str, u64); 5] {
    [("misses", c.misses), ("late_answers", c.late), ("out_for_lateness", c.benched), ("readmitted", c.readmitted), ("paused", c.paused)]
}

/// The cause's name in `timing.json`.
fn cause_name(c: FaultCause) -> &'static str {
    match c {
        FaultCause::Exited => "exited",
        FaultCause::Misses(_) => "late",
        FaultCause::Silent => "silent",
        FaultCause::Halted(_) => "halted",
    }
}

/// The scenario injected this fault: a fault of that agent planned no later, of a kind that
/// causes it (a kill: the process exits; a freeze: silence, or lateness begun at the freeze).
fn injected(scenario: &Scenario, i: usize, f: &AgentFault) -> bool {
    let spec = &scenario.spec;
    spec.faults.iter().any(|p| {
        let at = p.tick(spec.period);
        p.agent == i
            && at <= f.fault.tick
            && match (p.kind, f.fault.cause) {
                (FaultKind::Kill, FaultCause::Exited) => true,
                // Silent (lock-step), or late past the budget (latched policy) with the run of
                // misses begun at the freeze (the first answer it cannot give), not before.
                (FaultKind::Freeze, FaultCause::Silent) => true,
                (FaultKind::Freeze, FaultCause::Misses(n)) => f.fault.tick >= u64::from(n) && f.fault.tick + 1 >= at + u64::from(n),
                _ => false,
            }
    })
}

fn write_histogram(dir: &Path, file: &str, l: &Latency) -> Result<(), String> {
    // Whole or not at all (a kill mid-write leaves the previous copy).
    crate::cli::run_dir::write_whole(dir, file, l.percentile_distribution())
}

/// How the run was set up, for its report: what `timing.json` says beside the loop's counts.
#[derive(Clone, Copy)]
pub struct RunFacts {
    pub mode: Mode,
    pub hold: HoldPolicy,
    /// A plant process judged the criteria (not a hardware-only run).
    pub with_model: bool,
    /// What the run plan said it would take of the machine.
    pub planned: cohort_runtime::resources::Needs,
    /// Shared memory the run's files held once every process was up, bytes.
    pub shm_used: u64,
}

pub fn report(scenario: &Scenario, out: &Path, r: &LoopResult, wall: Duration, run: &RunFacts) -> Result<bool, String> {
    let RunFacts { mode, hold, with_model, .. } = *run;
    let spec = &scenario.spec;
    let simulated = r.ticks_done as f64 * spec.period;
    println!(
        "\nran {} ticks ({simulated:.3} s simulated) in {:.3} s wall ({:.1}× real time){}",
        r.ticks_done,
        wall.as_secs_f64(),
        simulated / wall.as_secs_f64().max(1e-9),
        if r.interrupted { ", interrupted" } else { "" }
    );
    println!("\n{}", table_header());
    if mode == Mode::Realtime {
        println!("{}", table_row("scheduler wake-up", &r.wake.summary(), None));
    }
    let total_misses: u64 = r.counts.iter().map(|c| c.misses).sum();
    println!("{}", table_row("end-to-end tick", &r.end_to_end.summary(), (mode == Mode::Realtime).then_some(total_misses)));
    for i in 0..r.compute.len() {
        println!("{}", table_row(&format!("agent {i} compute"), &r.compute[i].summary(), None));
        println!(
            "{}",
            table_row(
                &format!("agent {i} state→command"),
                &r.state_to_command[i].summary(),
                (mode == Mode::Realtime).then_some(r.counts[i].misses)
            )
        );
    }
    if mode == Mode::Realtime {
        println!(
            "scheduler overruns (woke > 1 period late, schedule shifted): {} ({:.1} ms in all)",
            r.overruns,
            r.shifted_ns as f64 / 1e6
        );
    }
    if r.plant_stalls > 0 {
        println!(
            "plant stalls (a tick not taken within {} s, stopped?): {}",
            cohort_runtime::timeouts::LOCKSTEP_SILENCE.as_secs(),
            r.plant_stalls
        );
    }
    let measured = r.budget_ticks;
    let budget = spec.period * 1e3;
    let worst = r.worst_tick.map_or(String::new(), |(k, ns)| format!("; slowest complete tick {k}: {:.3} ms", ns as f64 / 1e6));
    match (mode, r.first_over) {
        (Mode::Lockstep, _) => println!("control budget {budget:.1} ms: not judged (lock-step has no deadlines)"),
        (Mode::Realtime, _) if measured == 0 => println!("control budget {budget:.1} ms: not judged (no real-time tick was measured)"),
        (Mode::Realtime, None) => println!("control budget {budget:.1} ms: met by every one of the {measured} measured real-time ticks{worst}"),
        (Mode::Realtime, Some(first)) => println!(
            "control budget {budget:.1} ms: exceeded by {} of {measured} measured real-time ticks (a deadline missed, or end-to-end above the period), first at tick {first}{worst}",
            r.over_budget
        ),
    }

    // Histograms and a JSON summary beside the record.
    write_histogram(out, "end_to_end.hgrm", &r.end_to_end)?;
    if mode == Mode::Realtime {
        write_histogram(out, "wake_up.hgrm", &r.wake)?;
    }
    for i in 0..r.compute.len() {
        write_histogram(out, &format!("agent{i}_compute.hgrm"), &r.compute[i])?;
        write_histogram(out, &format!("agent{i}_state_to_command.hgrm"), &r.state_to_command[i])?;
    }
    // The plant judged the criteria on the true state, and counted what each robot's actuators
    // held; hardware runs have no plant, so neither.
    let mut verdict: Option<serde_json::Value> = if with_model { run_json(out, "criteria.json") } else { None };
    // What the scheduler counted per agent joins what the plant counted, in criteria.json too.
    if let Some(agents) = verdict.as_mut().and_then(|v| v["agents"].as_array_mut()) {
        for (i, a) in agents.iter_mut().enumerate().take(r.counts.len()) {
            for (k, n) in ledger_counts(r.counts[i]) {
                a[k] = serde_json::json!(n);
            }
        }
        if let Some(v) = &verdict {
            std::fs::write(out.join("criteria.json"), serde_json::to_string_pretty(v).unwrap_or_default())
                .map_err(|e| format!("criteria.json: {e}"))?;
        }
    }
    let degraded = |i: usize| verdict.as_ref().map(|v| v["agents"][i].clone()).filter(|d| !d.is_null());
    for i in 0..r.compute.len() {
        let mut parts = Vec::new();
        if let Some(d) = degraded(i) {
            let n = |k: &str| d[k].as_u64().unwrap_or(0);
            for (key, words) in [
                ("held", "ticks held (previous command)"),
                ("safe", "safe"),
                ("unplanned_safe", "of them unplanned"),
                ("refused", "refused"),
                ("saturated", "saturated"),
                ("neighbour_drops", "neighbour drops"),
                ("neighbour_returns", "neighbour returns"),
            ] {
                if n(key) > 0 {
                    parts.push(format!("{} {words}", n(key)));
                }
            }
        }
        let c = r.counts[i];
        if c.late > 0 {
            parts.push(format!("{} late answers (discarded, never applied)", c.late));
        }
        if c.benched > 0 {
            parts.push(format!("out past the hold budget {} time{}, re-admitted {}", c.benched, plural(c.benched), c.readmitted));
        }
        if c.paused > 0 {
            parts.push(format!("{} ticks paused (too few partners in)", c.paused));
        }
        if !parts.is_empty() {
            println!("agent {i}: {}", parts.join(", "));
        }
    }
    let unexpected: Vec<String> = r
        .faults
        .iter()
        .enumerate()
        .filter_map(|(i, f)| {
            f.as_ref().filter(|f| !injected(scenario, i, f)).map(|f| format!("agent {i} faulted at tick {}: {}", f.fault.tick, describe(f)))
        })
        .collect();
    for (i, f) in r.faults.iter().enumerate() {
        if let Some(f) = f {
            let k = f.fault.tick;
            println!(
                "fault: agent {i} at tick {k} (t = {:.3} s): {}; its actuators held safe{}",
                k as f64 * spec.period,
                describe(f),
                if injected(scenario, i, f) { " (injected by the scenario)" } else { "" }
            );
        }
    }
    if let Some(p) = &r.plant_died {
        println!("fault: {p}");
    }
    let ticks_lost = verdict.as_ref().and_then(|v| v["ticks_lost"].as_u64()).unwrap_or(0);
    if ticks_lost > 0 {
        println!(
            "plant: {ticks_lost} ticks never reached it (stopped for longer than its queue of {} ticks): those are missing from the record",
            cohort_runtime::ipc::RunIpc::TICK_QUEUE
        );
    }
    let diverged = verdict.as_ref().map(|v| v["diverged"].clone()).filter(|d| !d.is_null());
    if let Some(d) = diverged.as_ref().and_then(|d| serde_json::from_value::<Divergence>(d.clone()).ok()) {
        println!("{d}");
    }
    let agent_json = |i: usize| {
        let mut a = serde_json::json!({
            "compute_ns": r.compute[i].summary(),
            "state_to_command_ns": r.state_to_command[i].summary(),
            "fault": r.faults[i].as_ref().map(|f| serde_json::json!({"tick": f.fault.tick, "cause": cause_name(f.fault.cause), "why": describe(f), "injected": injected(scenario, i, f)})),
            "actuators": degraded(i),
        });
        for (k, n) in ledger_counts(r.counts[i]) {
            a[k] = serde_json::json!(n);
        }
        a
    };
    let timing = serde_json::json!({
        "mode": format!("{mode:?}"),
        "wall_s": wall.as_secs_f64(),
        "ticks": r.ticks_done,
        "period_s": spec.period,
        "wake_up_ns": (mode == Mode::Realtime).then(|| r.wake.summary()),
        "end_to_end_ns": r.end_to_end.summary(),
        "agents": (0..r.compute.len()).map(agent_json).collect::<Vec<_>>(),
        "hold": serde_json::json!({"hold_ticks": hold.hold_ticks, "hold_s": hold.hold_ticks as f64 * spec.period, "readmit_after_ticks": match hold.readmit { Readmit::AfterInTime(n) => Some(n), Readmit::Latched => None }}),
        "diverged": diverged,
        "interrupted": r.interrupted,
        "overruns": r.overruns,
        "shifted_ns": r.shifted_ns,
        "plant_stalls": r.plant_stalls,
        "plant_ticks_lost": ticks_lost,
        "resources": serde_json::json!({"planned": run.planned, "shm_bytes_used": run.shm_used}),
        "budget": serde_json::json!({"period_ns": (spec.period * 1e9) as u64, "measured_ticks": measured, "over": r.over_budget, "first_over": r.first_over, "slowest_complete": r.worst_tick.map(|(k, ns)| serde_json::json!({"tick": k, "ns": ns}))}),
    });
    std::fs::write(out.join("timing.json"), serde_json::to_string_pretty(&timing).unwrap_or_default())
        .map_err(|e| format!("timing.json: {e}"))?;

    super::io_summary::io_summary(out, mode);
    if !with_model {
        println!(
            "\ncriteria: not judged (hardware mode: no model holds the true state); the devices' readings: {}/io_agent*.csv",
            out.display()
        );
        // No model judges the robots, but a robot out past its hold budget was out of control.
        let out: u64 = r.counts.iter().map(|c| c.benched).sum();
        if out > 0 {
            println!("{out} time(s) an agent was out past its hold budget (its drives stopped)");
        }
        let ok = !r.interrupted && r.plant_died.is_none() && r.ticks_done > 0 && unexpected.is_empty() && out == 0;
        println!("{}", if ok { "COMPLETED" } else { "FAIL" });
        return Ok(ok);
    }
    let verdict = verdict.ok_or("the plant wrote no criteria.json")?;
    if verdict["final"] == false {
        println!(
            "\ncriteria as of tick {}, the plant's last checkpoint (it did not finish: what follows judges the run up to there); its record is unfinished: `cohort repair {}` finishes it",
            verdict["ticks"],
            out.display()
        );
    }
    println!("\ncriterion                        measured    bound");
    let mut all = true;
    let mut partial = 0;
    for c in verdict["criteria"].as_array().cloned().unwrap_or_default() {
        let passed = c["passed"].as_bool().unwrap_or(false);
        all &= passed;
        if let Some(why) = c["not_judged"].as_str() {
            println!("{:<28} not judged: {why}", c["name"].as_str().unwrap_or("?"));
            partial += 1;
            continue;
        }
        println!(
            "{:<28} {:>12.4e} {} {:<10.4e} {:<4} {}",
            c["name"].as_str().unwrap_or("?"),
            c["measured"].as_f64().unwrap_or(f64::NAN),
            if c["upper"].as_bool().unwrap_or(true) { "<=" } else { ">=" },
            c["bound"].as_f64().unwrap_or(f64::NAN),
            c["unit"].as_str().unwrap_or(""),
            if passed { "pass" } else { "FAIL" }
        );
    }
    println!("\nrecord: {0}/record.mcap, {0}/record.csv; histograms: {0}/*.hgrm; summary: {0}/timing.json", out.display());
    let rec = &verdict["record"];
    let n = |k: &str| rec[k].as_u64().unwrap_or(0);
    let written = StreamReport {
        rows: n("rows"),
        dropped: n("dropped"),
        lost: n("lost"),
        error: rec["error"].as_str().map(String::from),
        ..StreamReport::default()
    };
    if let Some(line) = written.incomplete() {
        println!("{line}");
    }
    let live = &rec["live"];
    if live.is_object() {
        let k = |f: &str| live[f].as_u64().unwrap_or(0);
        println!("live view: {} messages sent, {} dropped (a full queue or a slow client)", k("sent"), k("dropped"));
    }
    let completed = !r.interrupted && r.plant_died.is_none() && verdict["fault"].is_null() && r.ticks_done > 0;
    let ok = completed && unexpected.is_empty() && all && diverged.is_none() && ticks_lost == 0;
    if r.interrupted {
        println!("interrupted after {} ticks: the criteria above judge the ticks that ran", r.ticks_done);
    }
    for u in &unexpected {
        println!("unplanned: {u}");
    }
    println!("{}", crate::cli::simulate::verdict_line(ok, partial));
    Ok(ok)
}

fn plural(n: u64) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

/// A JSON file the run's processes wrote into `out`, if it is there and parses.
pub(super) fn run_json(out: &Path, name: &str) -> Option<serde_json::Value> {
    std::fs::read_to_string(out.join(name)).ok().and_then(|t| serde_json::from_str(&t).ok())
}
