//! `cohort bench chain`: the whole tick (scheduler → plant → N agents → scheduler) for growing
//! N, in real time (end-to-end latency and misses) and lock-step (simulated seconds per wall
//! second). Each N runs a generated scenario of N unicycles on their own circles, so the
//! figures are the runtime's, not the physics'.

use clap::Args;
use std::process::{Command, ExitCode};

#[derive(Args)]
pub struct ChainArgs {
    /// Agent counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8,16,32")]
    pub agents: Vec<usize>,
    /// Simulated seconds per run.
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    pub seconds: f64,
    /// Directory for `chain.json` and each N's real-time end-to-end histogram (`.hgrm`).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
}

fn scenario(n: usize) -> String {
    let mut s =
        format!("id = \"chain-{n}\"\ntitle = \"{n} unicycles on their own circles\"\nduration = 60.0\n\n[plant]\nkind = \"unicycles\"\n");
    for i in 0..n {
        let a = std::f64::consts::TAU * i as f64 / n as f64;
        let (cx, cy) = (20.0 * a.cos(), 20.0 * a.sin());
        s += &format!(
            "\n[[agents]]\nlimits = [2.0, 3.0]\n[agents.robot]\npose = [{x}, {cy}, 1.5707963267948966]\nv_max = 2.0\nomega_max = 3.0\n[agents.controller]\nkind = \"unicycle_tracking\"\nreference = {{ x = {{ offset = {cx}, waves = [{{ amp = 1.0, freq = 0.2, phase = 1.5707963267948966 }}] }}, y = {{ offset = {cy}, waves = [{{ amp = 1.0, freq = 0.2 }}] }} }}\nlaw = {{ k = 5.0, k_theta = 5.0 }}\n",
            x = cx + 1.0
        );
    }
    s
}

fn timing(dir: &std::path::Path) -> Option<serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(dir.join("timing.json")).ok()?).ok()
}

pub fn run(args: &ChainArgs) -> ExitCode {
    let max = cohort_scenario::MAX_AGENTS;
    if let Some(n) = args.agents.iter().find(|&&n| n == 0 || n > max) {
        eprintln!("cohort bench chain: --agents must be counts from 1 to {max} (one bit each in the tick), got {n}");
        return ExitCode::from(2);
    }
    if !(args.seconds > 0.0 && args.seconds <= 3600.0) {
        eprintln!("cohort bench chain: --seconds must be within (0, 3600], got {}", args.seconds);
        return ExitCode::from(2);
    }
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => {
            eprintln!("cohort bench chain: {e}");
            return ExitCode::from(2);
        }
    };
    let root = std::env::temp_dir().join(format!("cohort-bench-chain-{}", std::process::id()));
    let mut rows = Vec::new();
    println!(
        "{:>4} {:>12} {:>12} {:>12} {:>12} {:>10} {:>10} {:>14}",
        "N", "e2e p50 µs", "e2e p99 µs", "e2e p99.9 µs", "e2e max µs", "misses", "overruns", "lock-step ×RT"
    );
    for &n in &args.agents {
        let dir = root.join(format!("n{n}"));
        let _ = std::fs::create_dir_all(&dir);
        let file = dir.join("scenario.toml");
        if std::fs::write(&file, scenario(n)).is_err() {
            continue;
        }
        let secs = args.seconds.to_string();
        let run = |mode: &str, out: &str| {
            Command::new(&exe)
                .args(["launch", file.to_str().unwrap_or_default(), "--mode", mode, "--duration", &secs, "--hold-limit", "10", "--record"])
                .arg(dir.join(out))
                .output()
        };
        let (Ok(_), Ok(_)) = (run("realtime", "rt"), run("lockstep", "ls")) else { continue };
        let (Some(rt), Some(ls)) = (timing(&dir.join("rt")), timing(&dir.join("ls"))) else {
            println!("{n:>4} (run failed)");
            continue;
        };
        let e = &rt["end_to_end_ns"];
        let us = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN) / 1000.0;
        let misses: u64 = rt["agents"].as_array().map_or(0, |a| a.iter().map(|x| x["misses"].as_u64().unwrap_or(0)).sum());
        let wall = ls["wall_s"].as_f64().unwrap_or(f64::NAN);
        let simulated = ls["ticks"].as_f64().unwrap_or(0.0) * ls["period_s"].as_f64().unwrap_or(0.0);
        println!(
            "{n:>4} {:>12.1} {:>12.1} {:>12.1} {:>12.1} {misses:>10} {:>10} {:>14.1}",
            us(&e["p50"]),
            us(&e["p99"]),
            us(&e["p999"]),
            us(&e["max"]),
            rt["overruns"].as_u64().unwrap_or(0),
            simulated / wall
        );
        if let Some(out) = &args.out {
            let _ = std::fs::create_dir_all(out);
            let _ = std::fs::copy(dir.join("rt").join("end_to_end.hgrm"), out.join(format!("chain-n{n}-end_to_end.hgrm")));
        }
        let compute_p99 =
            rt["agents"].as_array().map_or(0, |a| a.iter().filter_map(|x| x["compute_ns"]["p99"].as_u64()).max().unwrap_or(0));
        rows.push(serde_json::json!({
            "agents": n, "processes": n + 2, "end_to_end_ns": rt["end_to_end_ns"], "wake_up_ns": rt["wake_up_ns"],
            "agent_compute_p99_ns": compute_p99, "misses": misses, "ticks": rt["ticks"], "overruns": rt["overruns"],
            "lockstep_wall_s": wall, "lockstep_simulated_s": simulated, "lockstep_x_real_time": simulated / wall,
        }));
    }
    let _ = std::fs::remove_dir_all(&root);
    if let Some(out) = &args.out {
        let v =
            serde_json::json!({"seconds": args.seconds, "scenario": "N unicycles on their own circles (unicycle_tracking)", "rows": rows});
        if let Err(e) = std::fs::write(out.join("chain.json"), serde_json::to_string_pretty(&v).unwrap_or_default()) {
            eprintln!("cohort bench chain: {}: {e}", out.display());
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}
