//! Tools on a finished run's directory: `cohort export RUN --csv` and `cohort plot RUN`, both
//! reading the MCAP record (not the CSV the plant also wrote), so they work on any copy.

use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args)]
pub struct ExportArgs {
    /// The run's directory (holding record.mcap).
    pub run: PathBuf,
    /// Write CSV (the only format for now); to --out or to stdout.
    #[arg(long, required = true)]
    pub csv: bool,
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Args)]
pub struct PlotArgs {
    /// The run's directory (holding record.mcap, and plan.json or scenario.toml).
    pub run: PathBuf,
    /// Where the figures go (default RUN/figures).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn export(args: &ExportArgs) -> ExitCode {
    let record = match cohort_record::read_mcap(&args.run.join("record.mcap")) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("cohort export: {e}");
            return ExitCode::from(2);
        }
    };
    let csv = record.to_csv();
    match &args.out {
        Some(p) => match std::fs::write(p, csv) {
            Ok(()) => {
                println!("{} rows × {} columns → {}", record.rows(), record.names.len(), p.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("cohort export: {}: {e}", p.display());
                ExitCode::from(2)
            }
        },
        None => {
            print!("{csv}");
            ExitCode::SUCCESS
        }
    }
}

pub fn plot(args: &PlotArgs) -> ExitCode {
    let run = || -> Result<Vec<PathBuf>, String> {
        let record = cohort_record::read_mcap(&args.run.join("record.mcap"))?;
        let scenario = crate::roles::plan::scenario_of_run(&args.run)?;
        let out = args.out.clone().unwrap_or_else(|| args.run.join("figures"));
        crate::figures::write_figures(&record, &scenario.spec, &out)
    };
    match run() {
        Ok(paths) => {
            paths.iter().for_each(|p| println!("figure: {}", p.display()));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("cohort plot: {e}");
            ExitCode::from(2)
        }
    }
}
