//! `cohort-tools profile`: why lock-step runs at the speed it does. Three views of the same
//! lock-step scenario (S5 by default), each robust in its own way on a noisy machine:
//!
//! 1. **placements**: the scenario's lock-step speed under a few process placements, in
//!    alternating repetitions (the median of each), so that a change of placement can be
//!    weighed against the noise;
//! 2. **scheduler events** (`perf sched`, where permitted): per process, CPU time and wake-up
//!    delay (woken → running) per tick, and how idle the CPUs were;
//! 3. **instructions** (`valgrind --tool=callgrind`, where installed): per process and tick,
//!    how many instructions the loop executes and in what (physics, controller, record,
//!    iceoryx2 calls);
//! 4. **syscalls** (`strace -c`, where installed): per tick and kind, and what one costs here.

mod callgrind;
pub mod sched;
mod syscalls;

use clap::Args;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};

#[derive(Args)]
pub struct ProfileArgs {
    /// The `cohort` binary to profile (default: the one beside this tool).
    #[arg(long)]
    pub cohort: Option<PathBuf>,
    /// The lock-step scenario.
    #[arg(long, default_value = "scenarios/s05_two_wmm_bar.toml")]
    pub scenario: PathBuf,
    /// Simulated seconds per lock-step run.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Alternating repetitions of every placement.
    #[arg(long, default_value_t = 3)]
    pub repeats: u32,
    /// Leave out the callgrind profile (it takes about half a minute).
    #[arg(long)]
    pub no_callgrind: bool,
    /// Directory for `profile.json`.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Process placements compared: (label, extra launch arguments, share of `--seconds`).
const PLACEMENTS: [(&str, &[&str], f64); 5] = [
    ("default (normal priority, poll 60 µs then block, any CPU)", &[], 1.0),
    ("no polling (--poll-us 0): block at once", &["--poll-us", "0"], 1.0),
    ("SCHED_FIFO 80/70/60, no polling (--priority 80 --poll-us 0)", &["--priority", "80", "--poll-us", "0"], 1.0),
    ("all on CPU 0 (--cpus 0,0,0)", &["--cpus", "0,0,0"], 1.0),
    ("spinning (--wait spinning)", &["--wait", "spinning"], 0.05),
];

#[derive(Debug, Clone, Serialize)]
struct Placement {
    label: String,
    args: Vec<String>,
    x_real_time: Vec<f64>,
    median_x_real_time: f64,
}

/// One lock-step run; returns its `timing.json`.
fn lockstep(exe: &Path, args: &ProfileArgs, extra: &[&str], seconds: f64, dir: &Path) -> Option<serde_json::Value> {
    let _ = std::fs::remove_dir_all(dir);
    Command::new(exe)
        .args(["launch"])
        .arg(&args.scenario)
        .args(["--mode", "lockstep", "--duration", &seconds.to_string(), "--record"])
        .arg(dir)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .ok()?;
    serde_json::from_str(&std::fs::read_to_string(dir.join("timing.json")).ok()?).ok()
}

fn x_real_time(t: &serde_json::Value) -> Option<f64> {
    Some(t["ticks"].as_f64()? * t["period_s"].as_f64()? / t["wall_s"].as_f64()?)
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        f64::NAN
    } else {
        s[s.len() / 2]
    }
}

/// The placements' runs, and the scenario's control period (s).
fn placements(exe: &Path, args: &ProfileArgs, tmp: &Path) -> (Vec<Placement>, f64) {
    let mut period = f64::NAN;
    let mut out: Vec<Placement> = PLACEMENTS
        .iter()
        .map(|(l, a, _)| Placement {
            label: l.to_string(),
            args: a.iter().map(|s| s.to_string()).collect(),
            x_real_time: vec![],
            median_x_real_time: f64::NAN,
        })
        .collect();
    for _ in 0..args.repeats {
        for (i, (_, extra, share)) in PLACEMENTS.iter().enumerate() {
            let t = lockstep(exe, args, extra, args.seconds * share, &tmp.join("placement"));
            if let Some(x) = t.as_ref().and_then(x_real_time) {
                out[i].x_real_time.push(x);
                period = t.as_ref().and_then(|t| t["period_s"].as_f64()).unwrap_or(period);
            }
        }
    }
    for p in &mut out {
        p.median_x_real_time = median(&p.x_real_time);
    }
    (out, period)
}

/// Runs one lock-step launch while `perf sched record` watches the whole machine.
fn perf_sched(exe: &Path, args: &ProfileArgs, tmp: &Path) -> Result<sched::SchedSummary, String> {
    let data = tmp.join("sched.data");
    let mut perf = Command::new("perf")
        .args(["sched", "record", "-k", "CLOCK_MONOTONIC", "-o"])
        .arg(&data)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("perf: {e}"))?;
    std::thread::sleep(std::time::Duration::from_millis(500));
    let dir = tmp.join("perf-run");
    let _ = std::fs::remove_dir_all(&dir);
    let mut launch = Command::new(exe)
        .arg("launch")
        .arg(&args.scenario)
        .args(["--mode", "lockstep", "--duration", &args.seconds.to_string(), "--record"])
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("launch: {e}"))?;
    let launch_pid = launch.id();
    let _ = launch.wait();
    // SAFETY: SIGINT to the perf process we started; it then writes its file and exits.
    unsafe { libc::kill(perf.id() as libc::pid_t, libc::SIGINT) };
    let _ = perf.wait();
    let timing: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("timing.json")).map_err(|e| format!("perf run: {e}"))?)
            .map_err(|e| e.to_string())?;
    let tick_us = timing["wall_s"].as_f64().unwrap_or(0.0) * 1e6 / timing["ticks"].as_f64().unwrap_or(1.0);
    let text = |a: &[&str]| -> Result<String, String> {
        let o = Command::new("perf").args(a).arg("-i").arg(&data).stderr(Stdio::null()).output().map_err(|e| format!("perf: {e}"))?;
        Ok(String::from_utf8_lossy(&o.stdout).into_owned())
    };
    // The supervisor's children in start order: the plant, then agent 0, 1, …
    let forks = text(&["script"])?;
    let children: Vec<u32> = forks
        .lines()
        .filter(|l| l.contains("sched_process_fork") && l.contains(&format!(" pid={launch_pid} ")))
        .filter_map(|l| l.split("child_pid=").nth(1)?.split_whitespace().next()?.parse().ok())
        .collect();
    let slices = sched::parse(&text(&["sched", "timehist"])?);
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let _ = std::fs::remove_file(&data);
    sched::summarise(&slices, launch_pid, &children, cpus, tick_us).ok_or("no scheduler events of the run".into())
}

/// Two callgrind-profiled runs (one and three times `seconds / 4`), subtracted per tick.
fn instructions(exe: &Path, args: &ProfileArgs, tmp: &Path) -> Result<Vec<callgrind::RoleCost>, String> {
    let mut runs = Vec::new();
    for (k, secs) in [(1, args.seconds / 4.0), (3, 3.0 * args.seconds / 4.0)] {
        let dir = tmp.join(format!("callgrind-{k}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
        let status = Command::new("valgrind")
            .args(["--tool=callgrind", "--trace-children=yes"])
            .arg(format!("--callgrind-out-file={}/cg.%p.out", dir.display()))
            .arg(exe)
            .arg("launch")
            .arg(&args.scenario)
            .args(["--mode", "lockstep", "--duration", &secs.to_string(), "--record"])
            .arg(dir.join("run"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .map_err(|e| format!("valgrind: {e}"))?;
        let _ = status;
        let timing: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("run").join("timing.json")).map_err(|e| format!("callgrind run: {e}"))?)
                .map_err(|e| e.to_string())?;
        runs.push((timing["ticks"].as_u64().unwrap_or(0), callgrind::read_dir(&dir)?));
    }
    let ((t1, short), (t3, long)) = (&runs[0], &runs[1]);
    Ok(short.iter().filter_map(|(role, s)| Some(callgrind::per_tick(s, long.get(role)?, t3.saturating_sub(*t1)))).collect())
}

fn works(cmd: &str, args: &[&str]) -> bool {
    Command::new(cmd).args(args).stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok_and(|s| s.success())
}

pub fn run(args: &ProfileArgs) -> ExitCode {
    // The runtime binary to profile: --cohort, or the one built beside this tool.
    let exe = match args.cohort.clone().or_else(|| std::env::current_exe().ok().and_then(|e| Some(e.parent()?.join("cohort")))) {
        Some(e) if e.is_file() => e,
        other => {
            eprintln!("cohort-tools profile: no cohort binary at {other:?} (build it: cargo build --release, or pass --cohort PATH)");
            return ExitCode::from(2);
        }
    };
    let tmp = std::env::temp_dir().join(format!("cohort-bench-profile-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&tmp);
    println!("lock-step {} for {} s simulated; placements × {} alternating", args.scenario.display(), args.seconds, args.repeats);
    let (places, period) = placements(&exe, args, &tmp);
    println!("\n{:<60} {:>10}  runs", "placement", "× real time");
    for p in &places {
        println!(
            "{:<60} {:>10.1}  {:?}",
            p.label,
            p.median_x_real_time,
            p.x_real_time.iter().map(|x| (x * 10.0).round() / 10.0).collect::<Vec<_>>()
        );
    }
    let sched = if works("perf", &["sched", "record", "-o", "/dev/null", "true"]) {
        perf_sched(&exe, args, &tmp).map_err(|e| println!("perf sched: {e}")).ok()
    } else {
        println!("perf sched is not available here; no scheduler view");
        None
    };
    if let Some(s) = &sched {
        println!(
            "\nscheduler events (perf sched), middle of the loop: {:.1} µs wall per tick, CPUs {:.0} % idle",
            s.tick_wall_us,
            100.0 * s.idle_fraction
        );
        println!("{:<10} {:>12} {:>16} {:>12} {:>16}", "process", "CPU µs/tick", "wake delay µs/tick", "runs/tick", "delay µs/run");
        for r in &s.roles {
            println!(
                "{:<10} {:>12.1} {:>16.1} {:>12.2} {:>16.1}",
                r.role, r.cpu_us_per_tick, r.wake_delay_us_per_tick, r.slices_per_tick, r.wake_delay_us_per_slice
            );
        }
    }
    let instr = if args.no_callgrind {
        None
    } else if works("valgrind", &["--version"]) {
        instructions(&exe, args, &tmp).map_err(|e| println!("callgrind: {e}")).ok()
    } else {
        println!("valgrind is not installed; no instruction view");
        None
    };
    let sys = if works("strace", &["-V"]) && period > 0.0 {
        let la: Vec<String> = vec!["launch".into(), args.scenario.display().to_string(), "--mode".into(), "lockstep".into()];
        syscalls::per_tick(&exe, &la, args.seconds / 4.0, 3.0 * args.seconds / 4.0, &tmp, period).map_err(|e| println!("strace: {e}")).ok()
    } else {
        println!("strace is not installed; no syscall view");
        None
    };
    if let Some(s) = &sys {
        println!(
            "
syscalls per tick, all processes (strace -c, difference of two run lengths): {:.1}; one getppid costs {:.0} ns here",
            s.total_per_tick, s.getppid_ns
        );
        for (name, n) in &s.per_tick {
            println!("  {name:<16} {n:>6.2}");
        }
    }
    if let Some(costs) = &instr {
        println!("\ninstructions per tick (callgrind, difference of two run lengths)");
        for c in costs {
            let parts: Vec<String> = c.parts.iter().map(|(n, v)| format!("{n} {v}")).collect();
            println!("{:<10} {:>9}  of which {}", c.role, c.loop_total, parts.join(", "));
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    if let Some(dir) = &args.out {
        let v = serde_json::json!({"scenario": args.scenario, "seconds": args.seconds, "repeats": args.repeats, "placements": places, "sched": sched, "instructions": instr, "syscalls": sys});
        if let Err(e) = std::fs::create_dir_all(dir)
            .and_then(|_| std::fs::write(dir.join("profile.json"), serde_json::to_string_pretty(&v).unwrap_or_default()))
        {
            eprintln!("cohort-tools profile: {}: {e}", dir.display());
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}
