//! Tools on a run's directory: `cohort export RUN --csv`, `cohort plot RUN` and `cohort repair RUN`,
//! reading the MCAP record (not the CSV the plant also wrote), so they work on any copy.

use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args)]
pub struct ExportArgs {
    /// The run's directory (holding record.mcap), or runs/<id> for its latest run.
    pub run: PathBuf,
    /// Write CSV (the only format for now); to --out or to stdout.
    #[arg(long, required = true)]
    pub csv: bool,
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Args)]
pub struct PlotArgs {
    /// The run's directory (holding record.mcap, and plan.json or scenario.toml), or
    /// runs/<id> for its latest run.
    pub run: PathBuf,
    /// Where the figures go (default RUN/figures).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Args)]
pub struct RepairArgs {
    /// The run's directory (holding record.mcap), or runs/<id> for its latest run.
    pub run: PathBuf,
}

pub fn repair(args: &RepairArgs) -> ExitCode {
    let path = super::run_dir::resolve(&args.run).join("record.mcap");
    match cohort_record::repair_mcap(&path) {
        Ok(cohort_record::Repair::AlreadyFinished) => {
            println!("{}: already finished, left as it was", path.display());
            ExitCode::SUCCESS
        }
        Ok(cohort_record::Repair::Finished { messages, channels, cut }) => {
            let why = cut.map_or(String::new(), |c| format!("; it ended at: {c}"));
            println!("{}: finished, {messages} messages on {channels} channels kept{why}", path.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("cohort repair: {e}");
            ExitCode::from(2)
        }
    }
}

pub fn export(args: &ExportArgs) -> ExitCode {
    let run = super::run_dir::resolve(&args.run);
    let (record, unfinished) = match cohort_record::read_mcap(&run.join("record.mcap")) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("cohort export: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(u) = &unfinished {
        eprintln!("cohort export: {u}");
    }
    let written = match &args.out {
        Some(p) => std::fs::File::create(p)
            .and_then(|f| write_csv(&record, &mut std::io::BufWriter::new(f)))
            .map(|()| println!("{} rows × {} columns → {}", record.rows(), record.names.len(), p.display()))
            .map_err(|e| format!("{}: {e}", p.display())),
        None => match write_csv(&record, &mut std::io::BufWriter::new(std::io::stdout().lock())) {
            // A reader that stops early (`| head`) is not an error.
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
            r => r.map_err(|e| format!("stdout: {e}")),
        },
    };
    match written {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cohort export: {e}");
            ExitCode::from(2)
        }
    }
}

/// The record as CSV, row by row (full `f64` precision), never as one string in memory.
fn write_csv(record: &cohort_record::Record, out: &mut impl std::io::Write) -> std::io::Result<()> {
    writeln!(out, "{}", record.names.join(","))?;
    for r in 0..record.rows() {
        for (k, c) in record.columns.iter().enumerate() {
            if k > 0 {
                out.write_all(b",")?;
            }
            write!(out, "{:?}", c[r])?;
        }
        out.write_all(b"\n")?;
    }
    out.flush()
}

pub fn plot(args: &PlotArgs) -> ExitCode {
    let run = || -> Result<Vec<PathBuf>, String> {
        let run = super::run_dir::resolve(&args.run);
        let (record, unfinished) = cohort_record::read_mcap(&run.join("record.mcap"))?;
        if let Some(u) = unfinished {
            eprintln!("cohort plot: {u}");
        }
        let scenario = crate::roles::plan::scenario_of_run(&run)?;
        let out = args.out.clone().unwrap_or_else(|| run.join("figures"));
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
