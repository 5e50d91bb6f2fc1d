//! `cohort bench ipc`: one hop between two processes (publish + wake), through our message
//! path, the raw iceoryx2 API and a UDP loopback socket, each blocking and spinning, in one run.
//!
//! Method: ping–pong between this process and a re-executed echo. Each message carries
//! `CLOCK_MONOTONIC` stamps in its payload (the clock every process of a machine shares), so
//! each round trip gives two **one-way** hop latencies: ping sent → echo woke with it, and
//! pong sent → we woke with it. Both directions are pooled. The round trip / 2 is kept as a
//! cross-check. Variants run in alternating blocks (rotating order), so each sees the same
//! machine; on a shared machine only the ratios measured side by side mean much.

mod echo;
mod output;
mod paths;
mod side;
mod wire;

pub use echo::{run as run_echo, EchoArgs};

use clap::{Args, ValueEnum};
use cohort_msgs::{CommandMsg, SensorMsg, TickMsg};
use cohort_runtime::clock::{now_ns, wait_until, WaitStrategy};
use cohort_runtime::realtime::{apply, RealtimeRequest};
use cohort_runtime::stats::Latency;
use side::{schedule, Role, Side, VARIANTS};
use std::io::BufRead;
use std::path::PathBuf;
use std::process::{Command, ExitCode, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use wire::{Stamps, Wire};

/// Round trips at the start of every block that are not recorded (caches, first samples).
const WARMUP: u64 = 20;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum MessageArg {
    /// CommandMsg (agent → scheduler, plant, neighbours).
    Command,
    /// SensorMsg (plant → agent), the largest.
    Sensor,
    /// TickMsg (scheduler → plant), the smallest.
    Tick,
}

#[derive(Args)]
pub struct IpcArgs {
    /// Recorded round trips per variant (each gives two one-way hops).
    #[arg(long, default_value_t = 5000)]
    pub samples: u64,
    /// Alternating blocks: every variant runs once per block (short blocks spread a burst of
    /// noise over every variant).
    #[arg(long, default_value_t = 20)]
    pub blocks: u64,
    /// Pause between round trips, µs: 1000 sends one message per 1 kHz control period, as a
    /// run does (the receiver is idle in between); 0 sends back to back.
    #[arg(long, default_value_t = 1000)]
    pub interval_us: u64,
    /// The runtime message carried; its size is the payload of every path.
    #[arg(long, value_enum, default_value = "command")]
    pub message: MessageArg,
    /// SCHED_FIFO priority of both processes (0: normal scheduling; spinning under SCHED_FIFO
    /// on every CPU can starve the machine).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub priority: i32,
    /// CPUs to pin the pinger and the echo to, e.g. 0,1.
    #[arg(long, value_delimiter = ',')]
    pub cpus: Option<Vec<usize>>,
    /// Directory for `ipc.json` and one `.hgrm` per variant.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// What one variant measured.
pub struct Measured {
    pub hop: Latency,
    pub rtt: Latency,
    /// Heap allocations in this process over the recorded round trips (iceoryx2's own).
    pub allocations: u64,
}

/// Bumped on every round trip; a watchdog ends a run that stopped moving (echo died).
static PROGRESS: AtomicU64 = AtomicU64::new(0);

fn watchdog(prefix: String, child: u32) {
    std::thread::spawn(move || {
        let mut last = u64::MAX;
        loop {
            std::thread::sleep(Duration::from_secs(10));
            let now = PROGRESS.load(Ordering::Relaxed);
            if now == last {
                eprintln!("cohort bench ipc: no round trip in 10 s; the echo process is stuck or gone");
                // SAFETY: kill with our own child's pid.
                unsafe { libc::kill(child as libc::pid_t, libc::SIGKILL) };
                cohort_runtime::cleanup::remove_prefix(&prefix);
                std::process::exit(1);
            }
            last = now;
        }
    });
}

fn measure<T: Wire, const W: usize>(args: &IpcArgs, prefix: &str) -> Result<Vec<Measured>, String> {
    let mut side = Side::new::<T, W>(prefix, Role::Pinger)?;
    let per_block = args.samples.div_ceil(args.blocks);
    let exe = std::env::current_exe().map_err(|e| format!("own executable: {e}"))?;
    let mut cmd = Command::new(exe);
    cmd.args(["bench", "ipc-echo", "--prefix", prefix, "--message"])
        .arg(format!("{:?}", args.message).to_lowercase())
        .args(["--blocks", &args.blocks.to_string(), "--per-block", &(per_block + WARMUP).to_string()])
        .arg("--udp-ports")
        .arg(side.udp_ports().iter().map(|p| p.to_string()).collect::<Vec<_>>().join(","));
    if args.priority > 0 {
        cmd.args(["--priority", &args.priority.to_string()]);
    }
    if let Some(c) = args.cpus.as_ref().and_then(|c| c.get(1)) {
        cmd.args(["--cpu", &c.to_string()]);
    }
    let mut child = cmd.stdin(Stdio::null()).stdout(Stdio::piped()).spawn().map_err(|e| format!("echo process: {e}"))?;
    let mut line = String::new();
    let stdout = child.stdout.take().ok_or("echo stdout")?;
    std::io::BufReader::new(stdout).read_line(&mut line).map_err(|e| format!("echo: {e}"))?;
    let Some(ports) = line.trim().strip_prefix("ready ") else {
        let _ = child.kill();
        let _ = child.wait();
        return Err(format!("the echo process did not start ({:?})", line.trim()));
    };
    let ports: Vec<u16> = ports.split(',').filter_map(|p| p.parse().ok()).collect();
    side.connect_udp::<T>(&ports)?;
    let report = apply(&RealtimeRequest {
        lock_memory: true,
        priority: (args.priority > 0).then_some(args.priority),
        cpu: args.cpus.as_ref().and_then(|c| c.first().copied()),
    });
    for r in report.refusals() {
        println!("real-time set-up: {r}; carrying on");
    }
    watchdog(prefix.to_string(), child.id());

    let mut results: Vec<Measured> =
        VARIANTS.iter().map(|v| Measured { hop: Latency::new(v.label()), rtt: Latency::new(v.label()), allocations: 0 }).collect();
    let interval = args.interval_us * 1000;
    let mut seq = 0u64;
    let mut failure = None;
    'blocks: for v in schedule(args.blocks) {
        let ep = side.endpoint(v)?;
        let r = &mut results[v];
        let mut next = now_ns();
        let mut allocs_at = 0;
        for k in 0..per_block + WARMUP {
            if k == WARMUP {
                allocs_at = crate::alloc_count::allocations();
            }
            if interval > 0 {
                next = wait_until(next.max(now_ns()), WaitStrategy::Blocking) + interval;
            }
            seq += 1;
            let t0 = now_ns();
            let pong = ep.send(&Stamps { seq, sent: t0, ..Stamps::default() }).and_then(|_| ep.recv());
            let t3 = now_ns();
            let s = match pong {
                Ok(s) if s.seq == seq && s.sent == t0 => s,
                Ok(s) => {
                    failure = Some(format!("{}: pong {} for ping {seq}", VARIANTS[v].label(), s.seq));
                    break 'blocks;
                }
                Err(e) => {
                    failure = Some(format!("{}: {e}", VARIANTS[v].label()));
                    break 'blocks;
                }
            };
            PROGRESS.fetch_add(1, Ordering::Relaxed);
            if k >= WARMUP {
                r.hop.record(s.echo_received.saturating_sub(t0));
                r.hop.record(t3.saturating_sub(s.echo_sent));
                r.rtt.record((t3 - t0) / 2);
            }
        }
        r.allocations += crate::alloc_count::allocations() - allocs_at;
    }
    if failure.is_some() {
        let _ = child.kill();
    }
    let status = child.wait().map_err(|e| format!("echo: {e}"))?;
    drop(side);
    match failure {
        Some(f) => Err(f),
        None if !status.success() => Err(format!("the echo process failed ({status})")),
        None => Ok(results),
    }
}

pub fn run(args: &IpcArgs) -> ExitCode {
    if !(1..=10_000_000).contains(&args.samples) || !(1..=10_000).contains(&args.blocks) || args.interval_us > 1_000_000 {
        eprintln!(
            "cohort bench ipc: --samples must be 1 to 1e7, --blocks 1 to 10000 and --interval-us at most 1000000 (1 s), got {}, {} and {}",
            args.samples, args.blocks, args.interval_us
        );
        return ExitCode::from(2);
    }
    if !(0..=99).contains(&args.priority) {
        eprintln!("cohort bench ipc: --priority must be 0 (normal scheduling) or 1 to 99 (SCHED_FIFO), got {}", args.priority);
        return ExitCode::from(2);
    }
    let stale = cohort_runtime::cleanup::remove_stale();
    if !stale.is_empty() {
        eprintln!("removed shared memory left by {} earlier run(s) that died", stale.len());
    }
    let prefix = cohort_runtime::cleanup::new_prefix();
    // As a launch does: however this process ends, the reaper removes its shared memory.
    let reaper_args: Vec<String> =
        ["role", "reaper", "--supervisor", &std::process::id().to_string(), "--prefix", &prefix].map(String::from).to_vec();
    let reaper = match cohort_runtime::supervise::reaper::Reaper::start(&reaper_args) {
        Ok(r) => r,
        Err(e) => {
            eprintln!(
                "cohort bench ipc: could not start the shared-memory reaper: {}",
                cohort_runtime::supervise::describe_spawn_error(&e)
            );
            return ExitCode::from(1);
        }
    };
    cohort_runtime::supervise::signals::name_bus_errors("cohort bench ipc");
    let (name, bytes) = match args.message {
        MessageArg::Command => (CommandMsg::NAME, std::mem::size_of::<CommandMsg>()),
        MessageArg::Sensor => (SensorMsg::NAME, std::mem::size_of::<SensorMsg>()),
        MessageArg::Tick => (TickMsg::NAME, std::mem::size_of::<TickMsg>()),
    };
    let per_block = args.samples.div_ceil(args.blocks);
    println!(
        "cohort bench ipc: {name} ({bytes} bytes), {} blocks × {per_block} round trips per variant (+{WARMUP} warm-up each), interval {} µs, priority {}, cpus {}",
        args.blocks,
        args.interval_us,
        args.priority,
        args.cpus.as_ref().map_or("any".into(), |c| format!("{c:?}"))
    );
    // Keep CPUs out of deep idle states while measuring, as the jitter bench and runs do.
    let _qos = cohort_runtime::realtime::hold_low_wake_latency().map_err(|e| println!("{e}; wake-ups from idle may be slower")).ok();
    let result = match args.message {
        MessageArg::Command => measure::<CommandMsg, { std::mem::size_of::<CommandMsg>() / 8 }>(args, &prefix),
        MessageArg::Sensor => measure::<SensorMsg, { std::mem::size_of::<SensorMsg>() / 8 }>(args, &prefix),
        MessageArg::Tick => measure::<TickMsg, { std::mem::size_of::<TickMsg>() / 8 }>(args, &prefix),
    };
    let removed = cohort_runtime::cleanup::remove_prefix(&prefix);
    let left = cohort_runtime::cleanup::files_with_prefix(&prefix);
    reaper.dismiss();
    let code = match result {
        Ok(results) => {
            let meta = output::Meta {
                message: name,
                bytes,
                blocks: args.blocks,
                per_block,
                interval_us: args.interval_us,
                priority: args.priority,
                cpus: args.cpus.clone(),
            };
            output::print(&results);
            match args.out.as_ref().map(|dir| output::write(dir, &meta, &results)) {
                Some(Err(e)) => {
                    eprintln!("cohort bench ipc: {e}");
                    ExitCode::from(1)
                }
                _ => ExitCode::SUCCESS,
            }
        }
        Err(e) => {
            eprintln!("cohort bench ipc: {e}");
            ExitCode::from(1)
        }
    };
    println!("iceoryx2 prefix {prefix}: {removed} leftover file(s) removed, {} left", left.len());
    if !left.is_empty() {
        eprintln!("warning: could not remove {left:?}");
    }
    code
}
