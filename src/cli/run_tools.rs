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
    let path = super::run_dir::resolve(&args.run).join("record.mcap");
    let result = match &args.out {
        Some(p) => std::fs::File::create(p).map_err(|e| format!("{}: {e}", p.display())).and_then(|f| {
            let mut csv = Csv { out: std::io::BufWriter::new(f), rows: 0, columns: 0 };
            let cut = stream(&path, &mut csv, &p.display().to_string())?;
            println!("{} rows × {} columns → {}", csv.rows, csv.columns, p.display());
            Ok(cut)
        }),
        None => {
            let mut csv = Csv { out: std::io::BufWriter::new(std::io::stdout().lock()), rows: 0, columns: 0 };
            stream(&path, &mut csv, "stdout")
        }
    };
    match result {
        Ok(cut) => {
            if let Some(u) = cut {
                eprintln!("cohort export: {u}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("cohort export: {e}");
            ExitCode::from(2)
        }
    }
}

/// Streams the record at `path` into `csv`, row by row; a reader that stops early (`| head`)
/// is not an error. `to`: where the CSV goes, for messages.
fn stream<W: std::io::Write>(path: &std::path::Path, csv: &mut Csv<W>, to: &str) -> Result<Option<String>, String> {
    let read =
        cohort_record::stream_rows(path, csv).and_then(|cut| csv.out.flush().map(|()| cut).map_err(cohort_record::RecordError::Output));
    match read {
        Ok(cut) => Ok(cut),
        Err(cohort_record::RecordError::Output(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(None),
        Err(cohort_record::RecordError::Output(e)) => Err(format!("{to}: {e}")),
        Err(e) => Err(e.to_string()),
    }
}

/// The record as CSV, row by row (full `f64` precision), never held in memory.
struct Csv<W: std::io::Write> {
    out: W,
    rows: u64,
    columns: usize,
}

impl<W: std::io::Write> cohort_record::RowVisitor for Csv<W> {
    fn names(&mut self, names: &[String]) -> std::io::Result<()> {
        self.columns = names.len();
        writeln!(self.out, "{}", names.join(","))
    }

    fn row(&mut self, row: &[f64]) -> std::io::Result<()> {
        for (k, v) in row.iter().enumerate() {
            if k > 0 {
                self.out.write_all(b",")?;
            }
            write!(self.out, "{v:?}")?;
        }
        self.rows += 1;
        self.out.write_all(b"\n")
    }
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
