//! `cohort bench jitter`: the scheduler's wake-up latency against cyclictest's (rt-tests) at the
//! same period, priority and CPU, in alternating blocks so both see the same machine. Only the
//! ratio measured side by side means anything on a shared machine.

use clap::Args;
use cohort_runtime::clock::{Pacer, WaitStrategy};
use cohort_runtime::realtime::{apply, RealtimeRequest};
use cohort_runtime::stats::{table_header, table_row, Latency, Summary};
use std::process::{Command, ExitCode};
use std::time::Duration;

#[derive(Args)]
pub struct JitterArgs {
    /// Period, µs.
    #[arg(long, default_value_t = 1000)]
    pub period_us: u64,
    /// Total measured seconds per side.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub seconds: f64,
    /// Alternating blocks per side.
    #[arg(long, default_value_t = 10)]
    pub blocks: u32,
    /// SCHED_FIFO priority (0: normal scheduling).
    #[arg(long, default_value_t = 80, allow_negative_numbers = true)]
    pub priority: i32,
    /// Pin both sides to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Directory for `jitter.json` and both distributions as `.hgrm` files.
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
}

/// One block of our pacing loop, on a thread of its own (priority and CPU applied there).
/// Returns what the operating system refused of the real-time set-up (nothing: all granted).
fn ours(args: &JitterArgs, ticks: u64, into: &mut Latency) -> Vec<String> {
    let (period, prio, cpu) = (Duration::from_micros(args.period_us), args.priority, args.cpu);
    let (lat, refused) = std::thread::scope(|s| {
        s.spawn(move || {
            let refused = apply(&RealtimeRequest { lock_memory: true, priority: (prio > 0).then_some(prio), cpu }).refusals();
            let mut l = Latency::new("cohort");
            let mut pacer = Pacer::new(period, Duration::from_millis(1), WaitStrategy::Blocking);
            for k in 0..ticks {
                let late = pacer.wait(k);
                l.record(late);
                // As the runtime does (and cyclictest, which skips missed intervals): after a
                // stall, wait for the next release rather than counting a burst of catch-ups.
                pacer.shift_after_overrun(late);
            }
            (l, refused)
        })
        .join()
        .expect("pacing thread")
    });
    into.merge(&lat);
    refused.iter().map(|r| r.to_string()).collect()
}

/// One block of cyclictest; its µs histogram goes into `into`. `None` if it is not installed.
fn theirs(args: &JitterArgs, ticks: u64, into: &mut Latency) -> Result<bool, String> {
    let hist = std::env::temp_dir().join(format!("cohort-cyclictest-{}.txt", std::process::id()));
    let mut cmd = Command::new("cyclictest");
    cmd.args(["-q", "-m", "-i", &args.period_us.to_string(), "-l", &ticks.to_string(), "-h", "100000"]);
    cmd.arg(format!("--histfile={}", hist.display()));
    if args.priority > 0 {
        cmd.args(["-p", &args.priority.to_string()]);
    }
    if let Some(c) = args.cpu {
        cmd.args(["-a", &c.to_string()]);
    }
    let out = match cmd.output() {
        Ok(o) => o,
        Err(_) => return Ok(false),
    };
    if !out.status.success() {
        return Err(format!("cyclictest failed: {}", String::from_utf8_lossy(&out.stderr)));
    }
    let text = std::fs::read_to_string(&hist).map_err(|e| format!("{}: {e}", hist.display()))?;
    let _ = std::fs::remove_file(&hist);
    read_histogram(&text, into);
    Ok(true)
}

/// Reads a cyclictest `--histfile` (one `µs count` line per bucket, `#` comments with the
/// maximum and the overflows) into `into`; returns the overflows (wake-ups beyond the last
/// bucket, recorded at the maximum; a maximum within the buckets is in its bucket already).
pub fn read_histogram(text: &str, into: &mut Latency) -> u64 {
    let (mut max_us, mut overflows) = (0u64, 0u64);
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("# Max Latencies:") {
            max_us = rest.split_whitespace().next().and_then(|v| v.parse().ok()).unwrap_or(0);
        }
        if let Some(rest) = line.strip_prefix("# Histogram Overflows:") {
            overflows = rest.split_whitespace().next().and_then(|v| v.parse().ok()).unwrap_or(0);
        }
        if line.starts_with('#') {
            continue;
        }
        let mut it = line.split_whitespace();
        if let (Some(v), Some(c)) = (it.next(), it.next()) {
            let (v, c): (u64, u64) = (v.parse().unwrap_or(0), c.parse().unwrap_or(0));
            for _ in 0..c {
                into.record(v * 1000);
            }
        }
    }
    // Wake-ups beyond the last bucket are in no bucket: recorded at the maximum.
    for _ in 0..overflows {
        into.record(max_us * 1000);
    }
    overflows
}

fn ratio(a: u64, b: u64) -> String {
    if b == 0 {
        "-".into()
    } else {
        format!("{:.2}", a as f64 / b as f64)
    }
}

pub fn run(args: &JitterArgs) -> ExitCode {
    if args.period_us == 0 || args.period_us > 1_000_000 || args.blocks == 0 || !(args.seconds > 0.0 && args.seconds <= 3600.0) {
        eprintln!(
            "cohort bench jitter: --period-us must be 1 to 1000000, --blocks positive and --seconds within (0, 3600], got {}, {} and {}",
            args.period_us, args.blocks, args.seconds
        );
        return ExitCode::from(2);
    }
    if !(0..=99).contains(&args.priority) {
        eprintln!("cohort bench jitter: --priority must be 0 (normal scheduling) or 1 to 99 (SCHED_FIFO), got {}", args.priority);
        return ExitCode::from(2);
    }
    // Same machine set-up as cyclictest (which holds this itself while it runs).
    let _qos = cohort_runtime::realtime::hold_low_wake_latency().map_err(|e| println!("{e}; wake-ups from idle may be slower")).ok();
    let per_block = ((args.seconds * 1e6 / args.period_us as f64) / args.blocks as f64).round().max(1.0) as u64;
    let mut a = Latency::new("cohort scheduler wake-up");
    let mut b = Latency::new("cyclictest");
    let mut have_cyclictest = true;
    println!(
        "{} blocks of {per_block} periods of {} µs each side, priority {}, cpu {:?}",
        args.blocks, args.period_us, args.priority, args.cpu
    );
    let mut refused = Vec::new();
    for _ in 0..args.blocks {
        refused = ours(args, per_block, &mut a);
        if have_cyclictest {
            match theirs(args, per_block, &mut b) {
                Ok(true) => {}
                Ok(false) => {
                    have_cyclictest = false;
                    println!("cyclictest is not installed (Debian/Ubuntu: apt-get install rt-tests); measuring our side only");
                }
                Err(e) => {
                    eprintln!("{e}");
                    return ExitCode::from(1);
                }
            }
        }
    }
    for r in &refused {
        println!("real-time set-up refused: {r}");
    }
    println!("\n{}", table_header());
    let (sa, sb) = (a.summary(), b.summary());
    println!("{}", table_row(&a.name, &sa, None));
    if have_cyclictest {
        println!("{}", table_row(&b.name, &sb, None));
        let r = |f: fn(&Summary) -> u64| ratio(f(&sa), f(&sb));
        println!(
            "{:<28} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10}",
            "ratio cohort / cyclictest",
            r(|s| s.p50),
            r(|s| s.p90),
            r(|s| s.p99),
            r(|s| s.p999),
            r(|s| s.p9999),
            r(|s| s.max)
        );
    }
    if let Some(dir) = &args.out {
        if let Err(e) = write(dir, args, &a, have_cyclictest.then_some(&b), &refused) {
            eprintln!("cohort bench jitter: {e}");
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}

/// `jitter.json` (settings, what was granted, both summaries) and one `.hgrm` per side.
fn write(dir: &std::path::Path, args: &JitterArgs, ours: &Latency, cyclictest: Option<&Latency>, refused: &[String]) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let put = |file: &str, text: String| std::fs::write(dir.join(file), text).map_err(|e| format!("{file}: {e}"));
    put("jitter-cohort.hgrm", ours.percentile_distribution())?;
    if let Some(c) = cyclictest {
        put("jitter-cyclictest.hgrm", c.percentile_distribution())?;
    }
    let v = serde_json::json!({
        "period_us": args.period_us, "seconds": args.seconds, "blocks": args.blocks,
        "priority": args.priority, "cpu": args.cpu,
        "sched_fifo_granted": args.priority > 0 && !refused.iter().any(|r| r.starts_with("SCHED_FIFO")),
        "refused": refused,
        "cohort_ns": ours.summary(),
        "cyclictest_ns": cyclictest.map(|c| c.summary()),
    });
    put("jitter.json", serde_json::to_string_pretty(&v).unwrap_or_default())
}
