//! `cohort-tools`: what a developer of Cohort runs, kept out of the runtime binary: the
//! benchmark report (`benches/report.sh`), the lock-step profile and percentile plots.

mod plot;
mod profile;
mod report;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "cohort-tools", version, about = "Developer tools for Cohort: benchmark report, lock-step profile, plots")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Where a lock-step tick's time goes: placements, scheduler events, instructions.
    Profile(profile::ProfileArgs),
    /// docs/benchmarks.md from a results directory (for benches/report.sh).
    Report(report::ReportArgs),
    /// Latency-percentile SVG of .hgrm files (for the report).
    Plot(plot::PlotArgs),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match cli.command {
        Command::Profile(args) => profile::run(&args),
        Command::Report(args) => report::run(&args),
        Command::Plot(args) => plot::run(&args),
    }
}
