//! `cohort`: the one program of the Cohort runtime. Every role and tool is a subcommand.

mod alloc_count;
mod bench;
mod cli;
mod figures;
mod launch;
mod logging;
mod roles;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[global_allocator]
static ALLOCATOR: alloc_count::Counting = alloc_count::Counting;

#[derive(Parser)]
#[command(name = "cohort", version, about = "Real-time control runtime for collectives of mobile manipulators")]
struct Cli {
    /// Diagnostics level on stderr: off, error, warn (default), info, debug, trace, or
    /// module=level directives; also read from COHORT_LOG.
    #[arg(long, global = true, value_name = "LEVEL", value_parser = logging::parse_level)]
    log: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate a plant model at one state, for controller design and cross-checks.
    #[command(subcommand)]
    Model(cli::model::ModelCommand),
    /// Run a scenario in-process (plant and agents in one thread, lock-step) and check it.
    Simulate(cli::simulate::SimulateArgs),
    /// Validate scenario files without running them.
    Check(cli::simulate::CheckArgs),
    /// Run a scenario as separate processes over iceoryx2 shared memory, paced and timed.
    Launch(launch::LaunchArgs),
    /// Export a run's record (e.g. as CSV for spreadsheets).
    Export(cli::run_tools::ExportArgs),
    /// Draw a run's figures from its record.
    Plot(cli::run_tools::PlotArgs),
    /// Finish a record a run could not finish (killed, power lost, disk full): everything up to
    /// its last complete chunk, with a summary and indexes.
    Repair(cli::run_tools::RepairArgs),
    /// Re-run a run's recorded observations through its controllers and report divergence.
    Replay(cli::replay::ReplayArgs),
    /// Benchmarks to run on a target (e.g. `cohort bench jitter`).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Simulated devices speaking the real protocols (a Net F/T over UDP, CiA 402 drives over
    /// cannelloni CAN-over-UDP), to test an IO set-up without hardware.
    #[command(subcommand)]
    Device(cli::device::DeviceCommand),
    /// A process of a run (started by `launch`).
    #[command(subcommand, hide = true)]
    Role(cli::role::RoleCommand),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Scheduler wake-up latency against cyclictest's, side by side.
    Jitter(bench::jitter::JitterArgs),
    /// The full tick for growing agent counts: real-time latency and lock-step throughput.
    Chain(bench::chain::ChainArgs),
    /// One hop between two processes: our message path against raw iceoryx2 and UDP.
    Ipc(bench::ipc::IpcArgs),
    /// Ticks held and made safe in a real-time run against cyclictest's late wake-ups beside it.
    Hold(bench::hold::HoldArgs),
    /// The echo process of `bench ipc` (started by it).
    #[command(hide = true)]
    IpcEcho(bench::ipc::EchoArgs),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap prints help/version to stdout with success, usage errors to stderr.
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    logging::init(cli.log.as_deref());
    match cli.command {
        Command::Model(cmd) => cli::model::run(cmd),
        Command::Simulate(args) => cli::simulate::simulate(&args),
        Command::Check(args) => cli::simulate::check(&args),
        Command::Launch(args) => launch::launch(&args),
        Command::Role(cmd) => cli::role::run(cmd),
        Command::Device(cmd) => cli::device::run(cmd),
        Command::Export(args) => cli::run_tools::export(&args),
        Command::Plot(args) => cli::run_tools::plot(&args),
        Command::Repair(args) => cli::run_tools::repair(&args),
        Command::Replay(args) => cli::replay::replay(&args),
        Command::Bench(BenchCommand::Jitter(args)) => bench::jitter::run(&args),
        Command::Bench(BenchCommand::Chain(args)) => bench::chain::run(&args),
        Command::Bench(BenchCommand::Ipc(args)) => bench::ipc::run(&args),
        Command::Bench(BenchCommand::Hold(args)) => bench::hold::run(&args),
        Command::Bench(BenchCommand::IpcEcho(args)) => bench::ipc::run_echo(&args),
    }
}
