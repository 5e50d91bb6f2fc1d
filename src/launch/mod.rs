//! `cohort launch SCENARIO`: the runtime. A supervisor (this process) starts the plant and one
//! process per agent, paces them through iceoryx2 shared memory, and proves with latency
//! histograms that each period met its budget. The summary compares the run against the
//! scenario's criteria; the exit code is 0 only when it completed cleanly and they held.

mod io_summary;
mod summary;

use crate::roles;
use clap::{Args, ValueEnum};
use cohort_msgs::{CommandMsg, PlantMsg, TickMsg};
use cohort_runtime::clock::WaitStrategy;
use cohort_runtime::ipc::{names, Inlet, Outlet, RunIpc};
use cohort_runtime::resources::{bytes, Machine, Needs, RunShape};
use cohort_runtime::scheduler::ports::MonotonicClock;
use cohort_runtime::scheduler::{self, LoopConfig, Mode, Progress};
use cohort_runtime::supervise::reaper::Reaper;
use cohort_runtime::supervise::{signals, ChildProc, RunProcesses, SchedulerPorts};
use cohort_runtime::tick::{HoldPolicy, Readmit};
use cohort_runtime::timeouts::{AGENT_FINISH_WAIT, CORE_FINISH_WAIT, READY_WAIT};
use cohort_scenario::{FaultKind, IoMode};
use iceoryx2::port::listener::ListenerWaitError;
use roles::devices::DevicePlan;
use roles::plan::{LivePlan, LIVE_URL_FILE};
use roles::{Placement, RunPlan};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ModeArg {
    /// Wall-clock pacing on absolute deadlines.
    Realtime,
    /// No sleeping: tick k+1 as soon as every command of k is in (reproducible).
    Lockstep,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum WaitArg {
    /// Sleep in the kernel (default).
    Blocking,
    /// Busy-poll, for isolated cores.
    Spinning,
}

#[derive(Args)]
pub struct LaunchArgs {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    #[arg(long, value_enum, default_value = "realtime")]
    pub mode: ModeArg,
    /// Simulated seconds to run instead of the scenario's duration.
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Control period in seconds instead of the scenario's.
    #[arg(long, allow_negative_numbers = true)]
    pub period: Option<f64>,
    /// Directory for the record, histograms and summary (default: a new runs/<id>/<start
    /// time>, with runs/<id>/latest pointing at it). One holding an earlier run is refused.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Replace the earlier run in --record's directory.
    #[arg(long)]
    pub force: bool,
    /// When the record cannot be written (disk full, unwritable): `continue` the run (control
    /// never depends on recording) or `stop` it at once, as a fault. Either way it is named.
    #[arg(long, value_enum, default_value = "continue")]
    pub on_record_failure: RecordFailureArg,
    #[arg(long, value_enum, default_value = "blocking")]
    pub wait: WaitArg,
    /// Real time: the longest a late agent's previous command is held, s, instead of the
    /// scenario's `[runtime] hold_limit` (default 0.05); past it the robot is made safe.
    #[arg(long, allow_negative_numbers = true)]
    pub hold_limit: Option<f64>,
    /// SCHED_FIFO priority of the scheduler (IO 5 below, plant 10 below, agents 20 below); 0 leaves
    /// normal scheduling. Default: 80 in real time; 0 in lock-step, which has no deadlines to
    /// meet, and where a polling process at a fixed priority would starve the others on a
    /// machine with fewer cores than processes.
    #[arg(long, allow_negative_numbers = true)]
    pub priority: Option<i32>,
    /// Lock-step: how long each process polls for its next message before it sleeps, µs
    /// (an answer usually comes within one hop; sleeping costs a context switch and a wake-up).
    #[arg(long, default_value_t = 60)]
    pub poll_us: u64,
    /// Pin the scheduler, the plant and the agents to these CPUs (e.g. 1,1,0); the IO
    /// process shares the plant's.
    #[arg(long, value_delimiter = ',')]
    pub cpus: Option<Vec<usize>>,
    /// Serve the run live over the Foxglove WebSocket protocol on HOST:PORT (port 0: any free
    /// one); the URL to open in Foxglove is printed when the run starts.
    #[arg(long, value_name = "HOST:PORT")]
    pub live: Option<String>,
    /// Live view: messages per channel per second of tick time (the 3D scene at most 30).
    #[arg(long, default_value_t = 30.0, value_name = "HZ", allow_negative_numbers = true)]
    pub live_rate: f64,
    /// Serve the robots' devices through the IO process: `hil` (simulated devices over real
    /// sockets) or `hardware` (the devices in the scenario's `[agents.io]`); default: the
    /// scenario's `[io] mode`.
    #[arg(long, value_enum)]
    pub io: Option<IoArg>,
}

#[derive(Clone, Copy, Debug, PartialEq, ValueEnum)]
pub enum RecordFailureArg {
    Continue,
    Stop,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum IoArg {
    Off,
    Hil,
    Hardware,
}

/// The run's IO mode: the flag, else the scenario's.
fn io_mode(args: &LaunchArgs, scenario: &cohort_scenario::Scenario) -> IoMode {
    match args.io {
        Some(IoArg::Off) => IoMode::Off,
        Some(IoArg::Hil) => IoMode::Hil,
        Some(IoArg::Hardware) => IoMode::Hardware,
        None => scenario.spec.io.mode,
    }
}

fn io_name(m: IoMode) -> &'static str {
    match m {
        IoMode::Off => "off",
        IoMode::Hil => "hil",
        IoMode::Hardware => "hardware",
    }
}

/// The command line of a child: its role and where the run plan is.
fn child_args(role: &[&str], plan: &std::path::Path) -> Vec<String> {
    let mut a: Vec<String> = ["role"].iter().chain(role).map(|s| s.to_string()).collect();
    a.extend(["--plan".into(), plan.display().to_string()]);
    a
}

pub fn launch(args: &LaunchArgs) -> ExitCode {
    match run(args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            for line in e.lines() {
                eprintln!("cohort launch: {line}");
            }
            ExitCode::from(2)
        }
    }
}

fn run(args: &LaunchArgs) -> Result<bool, String> {
    // Flags first, each named with its bound (the scenario's own values are checked at load).
    if let Some(p) = args.period {
        if !(1e-5..=1.0).contains(&p) {
            return Err(format!("--period must be from 1e-5 s (10 µs) to 1 s, got {p}"));
        }
    }
    if let Some(p) = args.priority {
        if !(0..=99).contains(&p) {
            return Err(format!("--priority must be 0 (normal scheduling) or 1 to 99 (SCHED_FIFO), got {p}"));
        }
    }
    if args.poll_us > 1_000_000 {
        return Err(format!("--poll-us must be at most 1000000 (1 s), got {}", args.poll_us));
    }
    if let Some(cpus) = &args.cpus {
        let have = cohort_runtime::realtime::cpu_ids();
        if let Some(c) = cpus.iter().find(|c| !have.is_empty() && !have.contains(c)) {
            return Err(format!("--cpus: no CPU {c} for this run; it may use CPUs {have:?}"));
        }
    }
    let scenario = roles::load(&args.scenario, args.period).map_err(|e| e.to_string())?;
    scenario.setup().map_err(|e| e.to_string())?;
    let spec = &scenario.spec;
    let mut runtime = spec.runtime;
    if let Some(h) = args.hold_limit {
        runtime.hold_limit = h;
        runtime.validate().map_err(|e| format!("--hold-limit: {}", e.message))?;
    }
    let ticks = match args.duration {
        Some(d) if d.is_finite() && d > 0.0 && d <= cohort_scenario::Scenario::MAX_DURATION => (d / spec.period).round() as u64,
        Some(d) => {
            return Err(format!("--duration must be positive seconds, at most {}, got {d}", cohort_scenario::Scenario::MAX_DURATION))
        }
        None => scenario.ticks(),
    };
    if ticks == 0 {
        return Err(format!("--duration must be at least one period ({} s): the run would have no tick", spec.period));
    }
    if !(args.live_rate > 0.0 && args.live_rate.is_finite()) {
        return Err(format!("--live-rate must be a positive rate, Hz (at most one message a tick is sent), got {}", args.live_rate));
    }
    // Everything that can refuse the launch is checked before its directory is made (or an
    // earlier run in it replaced).
    let io = io_mode(args, &scenario);
    if let Some(addr) = &args.live {
        use std::net::ToSocketAddrs;
        addr.to_socket_addrs().map_err(|e| format!("--live {addr}: not an address to listen on (HOST:PORT): {e}"))?;
    }
    // What runs that died left in /dev/shm is room for this one.
    let stale = cohort_runtime::cleanup::remove_stale();
    if !stale.is_empty() {
        log::warn!("removed shared memory left by {} earlier run(s) that died: {}", stale.len(), stale.join(", "));
    }
    let needs = machine_fit(&scenario, io, args.live.is_some())?;
    let prefix = cohort_runtime::cleanup::new_prefix();
    // Whatever ends this process (SIGKILL, a panic, the OOM killer of its own), the reaper
    // removes the run's shared memory; on a clean end we do, and dismiss it.
    let reaper_args: Vec<String> =
        ["role", "reaper", "--supervisor", &std::process::id().to_string(), "--prefix", &prefix].map(String::from).to_vec();
    let reaper = Reaper::start(&reaper_args)
        .map_err(|e| format!("could not start the shared-memory reaper: {}", cohort_runtime::supervise::describe_spawn_error(&e)))?;
    let out = match crate::cli::run_dir::prepare(args.record.as_deref(), &spec.id, args.force, "--record").and_then(|out| {
        // The scenario travels with the record, so `cohort plot RUN` needs nothing else.
        let copy = out.join("scenario.toml");
        std::fs::write(&copy, scenario.text()).map_err(|e| format!("{}: {e}", copy.display())).map(|()| out)
    }) {
        Ok(out) => out,
        Err(e) => {
            reaper.dismiss();
            return Err(e);
        }
    };
    signals::install();
    signals::name_bus_errors("cohort launch");
    let result = supervise(args, &scenario, &prefix, &out, ticks, runtime, needs);
    cohort_runtime::cleanup::remove_prefix(&prefix);
    let left = cohort_runtime::cleanup::files_with_prefix(&prefix);
    if !left.is_empty() {
        log::warn!("could not remove {} shared-memory files: {left:?}", left.len());
    }
    reaper.dismiss();
    result
}

fn supervise(
    args: &LaunchArgs,
    scenario: &cohort_scenario::Scenario,
    prefix: &str,
    out: &std::path::Path,
    ticks: u64,
    runtime: cohort_scenario::RuntimeSpec,
    needs: Needs,
) -> Result<bool, String> {
    let spec = &scenario.spec;
    let hold_ticks = runtime.ticks(spec.period);
    let n = spec.agents.len();
    let ipc = RunIpc::new(prefix, n)?;
    let node = ipc.node("scheduler")?;
    let tick_out: Outlet<TickMsg> = ipc.outlet(&node, names::TICK)?;
    let commands: Inlet<CommandMsg> = ipc.inlet(&node, names::COMMAND)?;
    let ready = ipc.listener(&node, names::READY)?;
    let priority = args.priority.unwrap_or(if matches!(args.mode, ModeArg::Lockstep) { 0 } else { 80 });
    let prio = |offset: i32| (priority > 0).then_some((priority - offset).max(1));
    let cpu = |k: usize| args.cpus.as_ref().and_then(|c| c.get(k).copied());
    let io = io_mode(args, scenario);
    let devices = DevicePlan::make(scenario, io)?;
    let has_devices = devices.is_some();
    // Resolved once, here; every child reads it and builds only what it runs.
    let run_plan = RunPlan {
        scenario_file: scenario.file.clone(),
        scenario_text: scenario.text().to_string(),
        period: spec.period,
        ticks,
        prefix: prefix.to_string(),
        out: out.to_path_buf(),
        lockstep: matches!(args.mode, ModeArg::Lockstep),
        spin: matches!(args.wait, WaitArg::Spinning),
        poll_us: args.poll_us,
        io,
        devices,
        plant: Placement { priority: prio(10), cpu: cpu(1) },
        // Above the plant: the IO process keeps the devices' contract (SYNC, heartbeat, the
        // orderly end); in hardware in the loop the plant is a simulation.
        io_process: Placement { priority: prio(5), cpu: cpu(1) },
        agents: Placement { priority: prio(20), cpu: cpu(2) },
        live: args.live.as_ref().map(|addr| LivePlan { addr: addr.clone(), rate_hz: args.live_rate }),
        stop_on_record_failure: args.on_record_failure == RecordFailureArg::Stop,
        resources: needs,
    };
    let _ = std::fs::remove_file(out.join(LIVE_URL_FILE));
    let plan_file = run_plan.write()?;
    // The plant and the IO process: the run cannot go on without them.
    let mut core: Vec<ChildProc> = Vec::new();
    let mut agents: Vec<ChildProc> = Vec::with_capacity(n);
    let mut ready_count = 0;
    if io != IoMode::Hardware {
        core.push(ChildProc::spawn("plant", &child_args(&["plant"], &plan_file))?);
    }
    if has_devices {
        if io == IoMode::Hil {
            // The plant hosts the simulated devices: they must be up before the IO process
            // configures them.
            await_ready(&ready, &mut ready_count, 1, READY_WAIT, &tick_out, &mut core, &mut agents)?;
        }
        core.push(ChildProc::spawn("io", &child_args(&["io"], &plan_file))?);
    }
    for i in 0..n {
        let index = i.to_string();
        agents.push(ChildProc::spawn(&format!("agent {i}"), &child_args(&["agent", "--index", &index], &plan_file))?);
    }
    let want = core.len() + n;
    // Devices come up one robot after another, each within its start-up timeout.
    let devices: f64 = scenario.io_plan(io).iter().flatten().map(|d| d.startup_timeout).sum();
    await_ready(&ready, &mut ready_count, want, READY_WAIT + Duration::from_secs_f64(devices), &tick_out, &mut core, &mut agents)?;
    let shm_used = cohort_runtime::resources::shm_used(prefix);
    if args.live.is_some() {
        print_live(out);
    }
    let rt =
        cohort_runtime::realtime::apply(&cohort_runtime::realtime::RealtimeRequest { lock_memory: true, priority: prio(0), cpu: cpu(0) });
    let mut refusals = rt.refusals();
    // Held for the whole run: keeps the CPUs out of deep idle states (PM QoS).
    let _qos = match cohort_runtime::realtime::hold_low_wake_latency() {
        Ok(f) => Some(f),
        Err(e) => {
            refusals.push(e);
            None
        }
    };
    let mode = match args.mode {
        ModeArg::Realtime => Mode::Realtime,
        ModeArg::Lockstep => Mode::Lockstep,
    };
    let injections = spec
        .faults
        .iter()
        .map(|f| (f.tick(spec.period), f.agent, if f.kind == FaultKind::Kill { libc::SIGKILL } else { libc::SIGSTOP }))
        .collect();
    let cfg = LoopConfig {
        mode,
        agents: n,
        ticks,
        period: Duration::from_secs_f64(spec.period),
        wait: match args.wait {
            WaitArg::Blocking => WaitStrategy::Blocking,
            WaitArg::Spinning => WaitStrategy::Spinning,
        },
        hold: HoldPolicy { hold_ticks: hold_ticks.hold, readmit: hold_ticks.readmit.map_or(Readmit::Latched, Readmit::AfterInTime) },
        injections,
        poll: Duration::from_micros(args.poll_us),
    };
    let progress = Arc::new(Progress::default());
    let (show, shower) = match summary::progress_thread(progress.clone(), ticks, spec.period, out.to_path_buf(), mode) {
        Ok(t) => t,
        Err(e) => {
            stop_all(&tick_out, &mut core, &mut agents);
            return Err(format!("the progress thread could not start: {e} (a pids or ulimit -u limit?)"));
        }
    };
    let io_note = if has_devices { format!(", devices through the IO process ({})", io_name(io)) } else { String::new() };
    println!(
        "{} — {}: {} agents, {} ticks of {} ms, {:?}, {} processes{io_note}",
        spec.id,
        spec.title,
        n,
        ticks,
        spec.period * 1e3,
        mode,
        core.len() + n + 1
    );
    println!("resources: {} planned; {} of shared memory in use once every process was up", needs.describe(), bytes(shm_used));
    if mode == Mode::Realtime {
        println!(
            "hold budget {} ms ({} periods): a late agent's command holds that long, then its robot is made safe; {}",
            runtime.hold_limit * 1e3,
            hold_ticks.hold,
            match hold_ticks.readmit {
                Some(r) => format!("re-admitted after {r} answers in time"),
                None => "latched (a fault)".into(),
            }
        );
    }
    for r in &refusals {
        println!("real-time set-up: {r}; running at normal priority");
    }
    let cores = core_affinity_count();
    if matches!(args.wait, WaitArg::Spinning) && cores < n + 2 {
        println!("warning: --wait spinning with {} busy-polling processes on {cores} CPUs: they will take turns (ms each) or, under SCHED_FIFO, starve each other; spinning is for one isolated core per process", n + 2);
    }
    let started = std::time::Instant::now();
    // Lock-step waits for the plant as well as the agents (none with real devices only).
    let plant_state: Option<Inlet<PlantMsg>> = if io != IoMode::Hardware { Some(ipc.inlet(&node, names::PLANT)?) } else { None };
    let ports = SchedulerPorts::new(&tick_out, &commands, plant_state.as_ref());
    let result = scheduler::run(&cfg, &ports, &mut RunProcesses { core: &mut core, agents: &mut agents }, &MonotonicClock, &progress);
    let wall = started.elapsed();
    show.store(false, Ordering::Relaxed);
    // Its last snapshot written before the final histograms are.
    let _ = shower.join();
    let killed = stop_all_by_progress(&tick_out, &mut core, &mut agents, out);
    for role in &killed {
        println!(
            "{role}: killed after the run had stopped ({} s without writing anything, or {} s in all)",
            CORE_FINISH_WAIT.as_secs(),
            cohort_runtime::timeouts::CORE_FINISH_LIMIT.as_secs()
        );
    }
    let result = result.map_err(|e| e.to_string())?;
    // Processes that died (faults, injected kills) leave nodes iceoryx2 knows are dead.
    let dead = ipc.cleanup_dead_nodes();
    if dead > 0 {
        println!("iceoryx2: cleaned up {dead} dead node(s)");
    }
    let facts = summary::RunFacts { mode, hold: cfg.hold, with_model: io != IoMode::Hardware, planned: needs, shm_used };
    let ok = summary::report(scenario, out, &result, wall, &facts)?;
    if io != IoMode::Hardware {
        match cohort_record::read_mcap(&out.join("record.mcap"))
            .map_err(String::from)
            .and_then(|(r, _)| crate::figures::write_figures(&r, spec, &out.join("figures")))
        {
            Ok(paths) => println!("figures: {} in {}", paths.len(), out.join("figures").display()),
            Err(e) => println!("figures: none ({e})"),
        }
    }
    Ok(ok)
}

/// What a run of `scenario` with IO `io` needs of the machine, refused (one line per short
/// resource) when the machine has less, or when IO is asked of a run with no devices: the
/// same checks for `launch` and `check`.
pub fn machine_fit(scenario: &cohort_scenario::Scenario, io: IoMode, live: bool) -> Result<Needs, String> {
    let devices = io != IoMode::Off && DevicePlan::make(scenario, io)?.is_some();
    if io != IoMode::Off && !devices {
        return Err(format!("--io {}: no agent has devices (only arm robots can be served)", io_name(io)));
    }
    let shape = RunShape { agents: scenario.spec.agents.len(), plant: io != IoMode::Hardware, io_process: devices, live };
    let needs = Needs::of(&shape);
    // Files of runs that died (a launch removes them before it gets here) are room too.
    let mut machine = Machine::probe();
    if let Some(shm) = machine.shm_free.as_mut() {
        shm.free += cohort_runtime::cleanup::stale_prefixes().iter().map(|p| cohort_runtime::resources::shm_reclaimable(p)).sum::<u64>();
    }
    let short = cohort_runtime::resources::shortages(&needs, &machine);
    if short.is_empty() {
        Ok(needs)
    } else {
        Err(short.iter().map(|s| s.to_string()).collect::<Vec<_>>().join("\n"))
    }
}

/// The live view's address, as the plant bound it, and the link that opens it in Foxglove.
fn print_live(out: &std::path::Path) {
    match std::fs::read_to_string(out.join(LIVE_URL_FILE)) {
        Ok(url) => {
            let encoded: String = url
                .bytes()
                .map(|b| if b.is_ascii_alphanumeric() || b == b'.' { (b as char).to_string() } else { format!("%{b:02X}") })
                .collect();
            println!("live: {url} (Foxglove: open connection, Foxglove WebSocket; or https://app.foxglove.dev/~/view?ds=foxglove-websocket&ds.url={encoded})");
        }
        Err(e) => println!("live: the plant did not say where it serves ({e})"),
    }
}

fn core_affinity_count() -> usize {
    std::thread::available_parallelism().map(|c| c.get()).unwrap_or(1)
}

/// Tells the plant (and through it every agent) to finish, then waits, then kills.
fn stop_all(tick_out: &Outlet<TickMsg>, core: &mut [ChildProc], agents: &mut [ChildProc]) {
    let _ = tick_out.send_with(|t| t.stop = 1);
    for c in core.iter_mut() {
        c.finish(CORE_FINISH_WAIT);
    }
    for a in agents.iter_mut() {
        a.signal(libc::SIGCONT);
        a.finish(AGENT_FINISH_WAIT);
    }
}

/// Stops every process like [`stop_all`], waiting for the plant and the IO process as long as
/// the run's files grow (their writers finishing on a slow disk). Returns those it killed.
fn stop_all_by_progress(
    tick_out: &Outlet<TickMsg>,
    core: &mut [ChildProc],
    agents: &mut [ChildProc],
    out: &std::path::Path,
) -> Vec<String> {
    let _ = tick_out.send_with(|t| t.stop = 1);
    let written = || -> u64 {
        ["record.mcap", "record.csv", "criteria.json"].iter().filter_map(|f| std::fs::metadata(out.join(f)).ok()).map(|m| m.len()).sum()
    };
    let mut killed = Vec::new();
    for c in core.iter_mut() {
        if c.alive() {
            std::thread::sleep(Duration::from_millis(200));
            if c.alive() {
                println!("waiting for the {} to finish writing the record…", c.role);
            }
        }
        if c.finish_while_progressing(CORE_FINISH_WAIT, &written) {
            killed.push(c.role.clone());
        }
    }
    for a in agents.iter_mut() {
        a.signal(libc::SIGCONT);
        a.finish(AGENT_FINISH_WAIT);
    }
    killed
}

/// Waits until `want` children in all have said their ports exist; one that dies first is
/// reported with its last words, and everything started is stopped.
fn await_ready(
    ready: &cohort_runtime::ipc::EventListener,
    count: &mut usize,
    want: usize,
    limit: Duration,
    tick_out: &Outlet<TickMsg>,
    core: &mut [ChildProc],
    agents: &mut [ChildProc],
) -> Result<(), String> {
    let t0 = std::time::Instant::now();
    while *count < want {
        match ready.timed_wait(|a| *count += a.count.max(1) as usize, cohort_runtime::timeouts::READY_SLICE) {
            // A signal (Ctrl-C, a stop and continue) cuts the wait short: look, then wait again.
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
            Err(e) => return Err(format!("ready: {e:?}")),
        }
        let failed = core.iter_mut().chain(agents.iter_mut()).find_map(|c| {
            (!c.alive()).then(|| {
                let how = c.exited.map_or("ended".into(), |s| cohort_runtime::supervise::describe_exit(&s));
                format!("{} failed to start ({how}): {}", c.role, c.last_words())
            })
        });
        if let Some(why) = failed {
            // Give the stderr forwarder a moment to catch the child's last words.
            std::thread::sleep(cohort_runtime::timeouts::LAST_WORDS_WAIT);
            stop_all(tick_out, core, agents);
            return Err(why);
        }
        if t0.elapsed() > limit || signals::stop_requested() {
            stop_all(tick_out, core, agents);
            return Err(format!("children did not come up within {:.0} s", limit.as_secs_f64()));
        }
    }
    Ok(())
}
