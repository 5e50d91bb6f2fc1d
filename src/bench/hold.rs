//! `cohort bench hold`: how often this machine makes the runtime hold a command or make a robot
//! safe, against how often cyclictest (rt-tests) wakes up later than the hold budget and than
//! one period — measured in the same run, cyclictest at the scheduler's period and priority
//! beside a real-time launch. Per 10 000 ticks, so runs of any length compare.

use super::jitter::read_histogram;
use clap::Args;
use cohort_runtime::stats::Latency;
use std::path::PathBuf;
use std::process::{Command, ExitCode, Stdio};

#[derive(Args)]
pub struct HoldArgs {
    /// Scenario to launch in real time.
    pub scenario: PathBuf,
    /// Simulated (and wall) seconds.
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    pub duration: f64,
    /// SCHED_FIFO priority of cyclictest (the scheduler's is 80 by default).
    #[arg(long, default_value_t = 80, allow_negative_numbers = true)]
    pub priority: i32,
    /// Directory for the run, `hold.json` and cyclictest's histogram (default: a temporary one).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn json(p: &std::path::Path) -> Result<serde_json::Value, String> {
    let t = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
    serde_json::from_str(&t).map_err(|e| format!("{}: {e}", p.display()))
}

fn per_10k(n: u64, of: u64) -> f64 {
    if of == 0 {
        0.0
    } else {
        n as f64 * 1e4 / of as f64
    }
}

pub fn run(args: &HoldArgs) -> ExitCode {
    // A flag or file refused is a usage error (2); a measurement that failed is 1.
    if let Err(e) = usage(args) {
        eprintln!("cohort bench hold: {e}");
        return ExitCode::from(2);
    }
    match measure(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cohort bench hold: {e}");
            ExitCode::from(1)
        }
    }
}

fn usage(args: &HoldArgs) -> Result<(), String> {
    if !(args.duration > 0.0 && args.duration <= 3600.0) {
        return Err(format!("--duration must be within (0, 3600] s, got {}", args.duration));
    }
    if !(1..=99).contains(&args.priority) {
        return Err(format!("--priority must be 1 to 99 (cyclictest's SCHED_FIFO priority), got {}", args.priority));
    }
    cohort_scenario::Scenario::load(&args.scenario).map(|_| ()).map_err(|e| e.to_string())
}

fn measure(args: &HoldArgs) -> Result<(), String> {
    let scenario = cohort_scenario::Scenario::load(&args.scenario).map_err(|e| e.to_string())?;
    let period = scenario.spec.period;
    let hold = scenario.spec.runtime.ticks(period).hold;
    let budget_ns = (f64::from(hold) * period * 1e9) as u64;
    let out = args.out.clone().unwrap_or_else(|| std::env::temp_dir().join(format!("cohort-bench-hold-{}", std::process::id())));
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let hist = out.join("cyclictest.txt");
    let period_us = ((period * 1e6).round() as u64).max(1);
    let loops = (args.duration / period).round() as u64;
    let cyclic = Command::new("cyclictest")
        .args(["-q", "-m", "-i", &period_us.to_string(), "-l", &loops.to_string(), "-h", "100000", "-p", &args.priority.to_string()])
        .arg(format!("--histfile={}", hist.display()))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn();
    let cyclic = match cyclic {
        Ok(c) => Some(c),
        Err(e) => {
            println!("cyclictest not run ({e}; Debian/Ubuntu: apt-get install rt-tests): the runtime's side only");
            None
        }
    };
    let run_dir = out.join("run");
    let launch = Command::new(&exe)
        .args(["launch", &args.scenario.display().to_string(), "--duration", &args.duration.to_string(), "--record"])
        .arg(&run_dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map_err(|e| format!("launch: {e}"))?;
    let mut wakeups = Latency::new("cyclictest wake-up");
    let mut overflows = 0;
    let have_cyclic = match cyclic {
        Some(c) => {
            let o = c.wait_with_output().map_err(|e| format!("cyclictest: {e}"))?;
            if !o.status.success() {
                return Err(format!("cyclictest failed: {}", String::from_utf8_lossy(&o.stderr)));
            }
            let text = std::fs::read_to_string(&hist).map_err(|e| format!("{}: {e}", hist.display()))?;
            overflows = read_histogram(&text, &mut wakeups);
            true
        }
        None => false,
    };
    let timing = json(&run_dir.join("timing.json")).map_err(|e| format!("{e} (launch exited {launch})"))?;
    let criteria = json(&run_dir.join("criteria.json"))?;
    let ticks = timing["ticks"].as_u64().unwrap_or(0);
    let agents = timing["agents"].as_array().cloned().unwrap_or_default();
    let n = |v: &serde_json::Value, k: &str| v[k].as_u64().unwrap_or(0);
    println!(
        "{} in real time, {ticks} ticks of {} ms, hold budget {} ms; {} agents; launch exited {launch}",
        scenario.spec.id,
        period * 1e3,
        hold as f64 * period * 1e3,
        agents.len()
    );
    println!("\n{:<34} {:>10} {:>14}", "per agent", "count", "per 10 000");
    let mut rows = Vec::new();
    for (i, a) in agents.iter().enumerate() {
        let d = &criteria["agents"][i];
        for (what, count) in [
            ("misses", n(a, "misses")),
            ("ticks held", n(d, "held")),
            ("ticks safe, unplanned", n(d, "unplanned_safe")),
            ("out past the hold budget", n(a, "out_for_lateness")),
        ] {
            println!("{:<34} {count:>10} {:>14.2}", format!("agent {i} {what}"), per_10k(count, ticks));
            rows.push(serde_json::json!({"agent": i, "what": what, "count": count, "per_10k": per_10k(count, ticks)}));
        }
    }
    let cyclic_json = if have_cyclic {
        let total = wakeups.count();
        let late_period = wakeups.count_above((period * 1e9) as u64);
        let late_budget = wakeups.count_above(budget_ns);
        println!("{:<34} {late_period:>10} {:>14.2}", "cyclictest wake-ups > 1 period", per_10k(late_period, total));
        println!(
            "{:<34} {late_budget:>10} {:>14.2}",
            format!("cyclictest wake-ups > {} ms (budget)", budget_ns as f64 / 1e6),
            per_10k(late_budget, total)
        );
        println!("cyclictest: {total} wake-ups, max {:.3} ms, {overflows} beyond its 100 ms histogram", wakeups.summary().max as f64 / 1e6);
        Some(
            serde_json::json!({"wakeups": total, "later_than_period": late_period, "later_than_hold_budget": late_budget, "overflows": overflows, "summary_ns": wakeups.summary()}),
        )
    } else {
        None
    };
    let report = serde_json::json!({
        "scenario": scenario.spec.id, "ticks": ticks, "period_s": period, "hold_ticks": hold,
        "agents": rows, "cyclictest": cyclic_json, "run": run_dir.display().to_string(),
    });
    let file = out.join("hold.json");
    std::fs::write(&file, serde_json::to_string_pretty(&report).unwrap_or_default()).map_err(|e| format!("{}: {e}", file.display()))?;
    println!("\nreport: {}", file.display());
    Ok(())
}
