//! `cohort simulate SCENARIO`: the in-process closed loop (plant and agents in one thread, the
//! runtime's tick order, lock-step), with the scenario's criteria, a CSV record and figures.
//! `cohort check SCENARIO` validates a file without running it.

use clap::Args;
use cohort_record::{RecordStream, StreamOptions};
use cohort_scenario::closed_loop::ClosedLoop;
use cohort_scenario::criteria::Metrics;
use cohort_scenario::recorder::{Both, Recorder};
use cohort_scenario::Scenario;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Args)]
pub struct SimulateArgs {
    /// Scenario file (TOML), e.g. scenarios/s05_two_wmm_bar.toml.
    pub scenario: PathBuf,
    /// Where the record and figures go (default: a new runs/<id>/<start time>, with
    /// runs/<id>/latest pointing at it). One holding an earlier run is refused.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace the earlier run in --out's directory.
    #[arg(long)]
    pub force: bool,
    /// Simulated seconds to run instead of the scenario's duration.
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Record one tick in this many (the criteria always see every tick).
    #[arg(long, default_value_t = 1)]
    pub record_every: u64,
}

/// A plain `progress:` line every five seconds of wall time: a long run is never silent, on a
/// terminal or in a log.
struct ProgressLines {
    ticks: u64,
    period: f64,
    last: Instant,
}

impl cohort_scenario::closed_loop::Observer for ProgressLines {
    fn on_tick(&mut self, v: &cohort_scenario::closed_loop::TickView<'_>) {
        if v.tick.is_multiple_of(1000) && self.last.elapsed() >= std::time::Duration::from_secs(5) {
            self.last = Instant::now();
            println!("progress: t = {:.3} s of {:.3} s", v.time, self.ticks as f64 * self.period);
        }
    }
}

#[derive(Args)]
pub struct CheckArgs {
    /// Scenario files to validate.
    #[arg(required = true)]
    pub scenarios: Vec<PathBuf>,
}

pub fn check(args: &CheckArgs) -> ExitCode {
    let mut ok = true;
    for path in &args.scenarios {
        // What `launch` would refuse is refused here too: the file, then the machine's room.
        match Scenario::load(path) {
            Ok(s) => match crate::launch::machine_fit(&s, s.spec.io.mode, false) {
                Ok(needs) => println!(
                    "{}: ok ({}, {} agents, {} s; a launch takes {})",
                    path.display(),
                    s.spec.id,
                    s.spec.agents.len(),
                    s.spec.duration,
                    needs.describe()
                ),
                Err(e) => {
                    for line in e.lines() {
                        eprintln!("{}: this machine cannot launch it: {line}", path.display());
                    }
                    ok = false;
                }
            },
            Err(e) => {
                eprintln!("{e}");
                ok = false;
            }
        }
    }
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    }
}

pub fn simulate(args: &SimulateArgs) -> ExitCode {
    let scenario = match Scenario::load(&args.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    match run(&scenario, args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        // A refusal (a flag, a file, the run's directory) is not a failed criterion: exit 2.
        Err(e) => {
            eprintln!("cohort simulate: {e}");
            ExitCode::from(2)
        }
    }
}

fn run(scenario: &Scenario, args: &SimulateArgs) -> Result<bool, String> {
    let spec = &scenario.spec;
    let ticks = match args.duration {
        Some(d) if d.is_finite() && d > 0.0 && d <= cohort_scenario::Scenario::MAX_DURATION => (d / spec.period).round() as u64,
        Some(d) => {
            return Err(format!(
                "--duration must be a positive number of seconds, at most {}, got {d}",
                cohort_scenario::Scenario::MAX_DURATION
            ))
        }
        None => scenario.ticks(),
    };
    if ticks == 0 {
        return Err(format!("--duration must be at least one period ({} s): the run would have no tick", spec.period));
    }
    if args.record_every == 0 {
        return Err("--record-every must be 1 (every tick) or more, got 0".into());
    }
    let out = super::run_dir::prepare(args.out.as_deref(), &spec.id, args.force, "--out")?;
    let mut sim = ClosedLoop::new(scenario).map_err(|e| e.to_string())?;
    let mut metrics = Metrics::new(scenario);
    // The same record as a launch's (streamed MCAP and CSV, the scenario beside them), so
    // `plot`, `replay` and `export` work on it; in-process, nothing may be dropped.
    // The text as loaded (never a copy of the file: it may be this very file).
    let copy = out.join("scenario.toml");
    std::fs::write(&copy, scenario.text()).map_err(|e| format!("{}: {e}", copy.display()))?;
    let opts = StreamOptions { lossless: true, ..StreamOptions::default() };
    let stream = RecordStream::start(&out, cohort_scenario::recorder::layout(scenario), opts).map_err(|e| e.to_string())?;
    let mut recorder = Recorder::with_sink(scenario, args.record_every, stream);
    println!(
        "{} — {}: {} agents, {} ticks of {} ms (lock-step, in-process)",
        spec.id,
        spec.title,
        spec.agents.len(),
        ticks,
        spec.period * 1e3
    );
    let started = Instant::now();
    let mut progress = ProgressLines { ticks, period: spec.period, last: Instant::now() };
    let fault = sim.run(ticks, &mut Both(&mut metrics, &mut Both(&mut recorder, &mut progress))).err();
    let wall = started.elapsed().as_secs_f64();
    let simulated = sim.tick_count() as f64 * spec.period;
    println!("simulated {simulated:.3} s in {wall:.2} s wall ({:.1}× real time)", simulated / wall.max(1e-9));
    if let Some(f) = &fault {
        println!("plant fault at t = {simulated:.3} s: {f}");
    }
    for (i, d) in metrics.degradation().iter().enumerate() {
        if d.any() {
            println!(
                "agent {i}: {} ticks held (previous command), {} safe ({} unplanned), {} refused, {} saturated, {} neighbour drops, {} returns",
                d.held, d.safe, d.unplanned_safe, d.refused, d.saturated, d.neighbour_drops, d.neighbour_returns
            );
        }
    }
    for (i, h) in sim.halts().iter().enumerate() {
        if let Some((k, why)) = h {
            println!("fault: agent {i} at tick {k} (t = {:.3} s): halted: {why}; its actuators held safe", *k as f64 * spec.period);
        }
    }
    if let Some(d) = metrics.diverged() {
        println!("{d}");
    }
    println!("\ncriterion                        measured    bound");
    let results = metrics.results();
    for r in &results {
        println!("{r}");
    }
    let written = recorder.into_sink().finish();
    println!("\nrecord: {0}/record.mcap, {0}/record.csv ({1} rows)", out.display(), written.rows);
    if let Some(line) = written.incomplete() {
        println!("{line}");
    }
    match cohort_record::read_mcap(&out.join("record.mcap"))
        .map_err(String::from)
        .and_then(|(r, _)| crate::figures::write_figures(&r, spec, &out.join("figures")))
    {
        Ok(paths) => paths.iter().for_each(|p| println!("figure: {}", p.display())),
        Err(e) => eprintln!("figures: {e}"),
    }
    // The same rule as `cohort launch`: no plant fault, every criterion held (refusals included).
    // A halt for good is never planned (as in `cohort launch`, an unplanned fault fails).
    let halted = sim.halts().iter().any(Option::is_some);
    let passed = fault.is_none() && !halted && metrics.diverged().is_none() && results.iter().all(|r| r.passed);
    let partial = results.iter().filter(|r| r.not_judged.is_some()).count();
    println!("{}", verdict_line(passed, partial));
    Ok(passed)
}

/// The verdict a person reads: PASS, FAIL, or a pass that says how much went unjudged.
pub fn verdict_line(passed: bool, not_judged: usize) -> String {
    match (passed, not_judged) {
        (false, _) => "FAIL".into(),
        (true, 0) => "PASS".into(),
        (true, 1) => "PASS (partial: 1 criterion not judged, its window lies beyond the run)".into(),
        (true, n) => format!("PASS (partial: {n} criteria not judged, their windows lie beyond the run)"),
    }
}
