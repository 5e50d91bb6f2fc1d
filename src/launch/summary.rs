//! The end of a run: the timing table (p50 … p99.99, max, misses), the criteria the plant
//! judged, where the record and histograms went, and the verdict. A progress line while it
//! runs, only when stdout is a terminal.

use cohort_runtime::scheduler::{LoopResult, Mode, Progress};
use cohort_runtime::stats::{table_header, table_row, Latency};
use cohort_scenario::Scenario;
use std::io::{IsTerminal, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Prints `t = … s, ticks, misses, worst` twice a second; returns the flag that stops it.
pub fn progress_thread(p: Arc<Progress>, ticks: u64, period: f64) -> Arc<AtomicBool> {
    let on = Arc::new(AtomicBool::new(std::io::stdout().is_terminal()));
    let flag = on.clone();
    std::thread::spawn(move || {
        let mut printed = false;
        while flag.load(Ordering::Relaxed) {
            let k = p.tick.load(Ordering::Relaxed);
            print!(
                "\r  t = {:8.3} s  tick {k:>8}/{ticks}  misses {:>6}  worst tick {:>8.1} µs ",
                k as f64 * period,
                p.misses.load(Ordering::Relaxed),
                p.worst_ns.load(Ordering::Relaxed) as f64 / 1000.0
            );
            let _ = std::io::stdout().flush();
            printed = true;
            std::thread::sleep(cohort_runtime::timeouts::PROGRESS_INTERVAL);
        }
        if printed {
            println!();
        }
    });
    on
}

fn write_histogram(dir: &Path, file: &str, l: &Latency) -> Result<(), String> {
    std::fs::write(dir.join(file), l.percentile_distribution()).map_err(|e| format!("{file}: {e}"))
}

pub fn report(scenario: &Scenario, out: &Path, r: &LoopResult, wall: Duration, mode: Mode, with_model: bool) -> Result<bool, String> {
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
    let total_misses: u64 = r.misses.iter().sum();
    println!("{}", table_row("end-to-end tick", &r.end_to_end.summary(), (mode == Mode::Realtime).then_some(total_misses)));
    for i in 0..r.compute.len() {
        println!("{}", table_row(&format!("agent {i} compute"), &r.compute[i].summary(), None));
        println!(
            "{}",
            table_row(
                &format!("agent {i} state→command"),
                &r.state_to_command[i].summary(),
                (mode == Mode::Realtime).then_some(r.misses[i])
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
    let verdict: Option<serde_json::Value> =
        if with_model { std::fs::read_to_string(out.join("criteria.json")).ok().and_then(|t| serde_json::from_str(&t).ok()) } else { None };
    let degraded = |i: usize| verdict.as_ref().map(|v| v["agents"][i].clone()).filter(|d| !d.is_null());
    for i in 0..r.compute.len() {
        if let Some(d) = degraded(i) {
            let n = |k: &str| d[k].as_u64().unwrap_or(0);
            if n("held") + n("safe") + n("refused") + n("saturated") > 0 {
                println!(
                    "agent {i}: {} ticks held (previous command), {} safe, {} refused, {} saturated",
                    n("held"),
                    n("safe"),
                    n("refused"),
                    n("saturated")
                );
            }
        }
    }
    // A fault is the scenario's when it injected one into that agent no later than it came.
    let planned = |i: usize, k: u64| spec.faults.iter().any(|f| f.agent == i && ((f.at / spec.period).round() as u64) <= k);
    let unexpected: Vec<String> = r
        .faults
        .iter()
        .enumerate()
        .filter_map(|(i, f)| f.as_ref().filter(|(k, _)| !planned(i, *k)).map(|(k, why)| format!("agent {i} faulted at tick {k}: {why}")))
        .collect();
    for (i, f) in r.faults.iter().enumerate() {
        if let Some((k, why)) = f {
            println!(
                "fault: agent {i} at tick {k} (t = {:.3} s): {why}; its actuators held safe{}",
                *k as f64 * spec.period,
                if planned(i, *k) { " (injected by the scenario)" } else { "" }
            );
        }
    }
    if let Some(p) = &r.plant_died {
        println!("fault: {p}");
    }
    let timing = serde_json::json!({
        "mode": format!("{mode:?}"),
        "wall_s": wall.as_secs_f64(),
        "ticks": r.ticks_done,
        "period_s": spec.period,
        "wake_up_ns": (mode == Mode::Realtime).then(|| r.wake.summary()),
        "end_to_end_ns": r.end_to_end.summary(),
        "agents": (0..r.compute.len()).map(|i| serde_json::json!({"compute_ns": r.compute[i].summary(), "state_to_command_ns": r.state_to_command[i].summary(), "misses": r.misses[i], "fault": r.faults[i].as_ref().map(|(k, w)| serde_json::json!({"tick": k, "why": w})), "actuators": degraded(i)})).collect::<Vec<_>>(),
        "interrupted": r.interrupted,
        "overruns": r.overruns,
        "shifted_ns": r.shifted_ns,
        "plant_stalls": r.plant_stalls,
        "budget": serde_json::json!({"period_ns": (spec.period * 1e9) as u64, "measured_ticks": measured, "over": r.over_budget, "first_over": r.first_over, "slowest_complete": r.worst_tick.map(|(k, ns)| serde_json::json!({"tick": k, "ns": ns}))}),
    });
    std::fs::write(out.join("timing.json"), serde_json::to_string_pretty(&timing).unwrap_or_default())
        .map_err(|e| format!("timing.json: {e}"))?;

    io_summary(out);
    if !with_model {
        println!(
            "\ncriteria: not judged (hardware mode: no model holds the true state); the devices' readings: {}/io_agent*.csv",
            out.display()
        );
        let ok = !r.interrupted && r.plant_died.is_none() && r.ticks_done > 0 && unexpected.is_empty();
        println!("{}", if ok { "COMPLETED" } else { "FAIL" });
        return Ok(ok);
    }
    let verdict = verdict.ok_or("the plant wrote no criteria.json")?;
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
    let completed = !r.interrupted && r.plant_died.is_none() && verdict["fault"].is_null() && r.ticks_done > 0;
    let ok = completed && unexpected.is_empty() && all;
    println!("{}", crate::cli::simulate::verdict_line(ok, partial));
    Ok(ok)
}

/// One line per robot the IO process served (from its `io.json`), if it ran.
fn io_summary(out: &Path) {
    let Some(io) = std::fs::read_to_string(out.join("io.json")).ok().and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    else {
        return;
    };
    println!();
    for a in io["agents"].as_array().cloned().unwrap_or_default() {
        let faults: Vec<String> =
            a["faults"].as_array().cloned().unwrap_or_default().iter().filter_map(|f| f.as_str().map(String::from)).collect();
        println!(
            "io agent {}: {} periods, {} with late drive answers, {} without a new force record; CAN malformed {}, Net F/T lost {} malformed {}; device faults: {}",
            a["agent"],
            a["periods"],
            a["late_answers"],
            a["force_missing"],
            a["can"]["malformed"],
            a["netft"]["lost"],
            a["netft"]["malformed"],
            if faults.is_empty() { "none".to_string() } else { format!("{} (first at tick {})", faults.join(", "), a["first_fault_tick"]) }
        );
    }
}
