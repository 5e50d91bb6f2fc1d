//! `cohort-tools report` (hidden; `benches/report.sh` calls it): `docs/benchmarks.md` and its
//! figures from one run's result files. Every number, and every sentence that depends on one,
//! is generated from those files; fixed prose says only what holds whatever the numbers.

mod sections;
mod sections_hold;
mod sections_profile;

use clap::Args;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args)]
pub struct ReportArgs {
    /// The results directory the script filled (machine.txt, jitter/, ipc-paced/, …).
    #[arg(long)]
    pub results: PathBuf,
    /// Criterion's output directory (`$CARGO_TARGET_DIR/criterion`).
    #[arg(long)]
    pub criterion: PathBuf,
    /// The Markdown file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Where the SVG figures go (linked relative to the Markdown file).
    #[arg(long)]
    pub figures: PathBuf,
    /// The command that regenerates the report, quoted in it.
    #[arg(long, default_value = "benches/report.sh")]
    pub command: String,
}

/// Everything the report is built from; each part may be missing (that bench did not run).
pub struct Inputs {
    pub machine: Vec<(String, String)>,
    pub jitter: Option<Value>,
    pub ipc_paced: Option<Value>,
    pub ipc_b2b: Option<Value>,
    pub chain: Option<Value>,
    pub profile: Option<Value>,
    /// `cohort bench hold` reports, one per case run (`hold-*/hold.json`).
    pub hold: Vec<Value>,
    /// `(N, median ns)` of `plant_step`, and the free WMM step.
    pub plant_step: Vec<(u64, f64)>,
    pub free_wmm_ns: Option<f64>,
    /// Raw lines of the controller bench.
    pub controller: Vec<String>,
    pub results: PathBuf,
}

fn json(path: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

fn criterion_median(path: &Path) -> Option<f64> {
    json(&path.join("new").join("estimates.json"))?["median"]["point_estimate"].as_f64()
}

impl Inputs {
    pub fn load(args: &ReportArgs) -> Inputs {
        let r = &args.results;
        let machine = std::fs::read_to_string(r.join("machine.txt"))
            .unwrap_or_default()
            .lines()
            .filter_map(|l| l.split_once(':').map(|(k, v)| (k.trim().to_string(), v.trim().to_string())))
            .collect();
        let mut plant_step: Vec<(u64, f64)> = std::fs::read_dir(args.criterion.join("plant_step"))
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| Some((e.file_name().to_string_lossy().parse::<u64>().ok()?, criterion_median(&e.path())?)))
            .collect();
        plant_step.sort_by_key(|p| p.0);
        let controller = std::fs::read_to_string(r.join("controller_step.txt"))
            .unwrap_or_default()
            .lines()
            .filter(|l| l.contains(" p50 "))
            .map(str::to_string)
            .collect();
        Inputs {
            machine,
            jitter: json(&r.join("jitter").join("jitter.json")),
            ipc_paced: json(&r.join("ipc-paced").join("ipc.json")),
            ipc_b2b: json(&r.join("ipc-b2b").join("ipc.json")),
            chain: json(&r.join("chain").join("chain.json")),
            profile: json(&r.join("profile").join("profile.json")),
            hold: {
                let mut dirs: Vec<PathBuf> = std::fs::read_dir(r)
                    .into_iter()
                    .flatten()
                    .flatten()
                    .map(|e| e.path())
                    .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("hold-")))
                    .collect();
                dirs.sort();
                dirs.iter().filter_map(|d| json(&d.join("hold.json"))).collect()
            },
            plant_step,
            free_wmm_ns: criterion_median(&args.criterion.join("free_wmm_step")),
            controller,
            results: r.clone(),
        }
    }

    pub fn machine(&self, key: &str) -> String {
        self.machine.iter().find(|(k, _)| k == key).map_or("unknown".into(), |(_, v)| v.clone())
    }
}

/// µs from ns in a JSON value, formatted with sensible precision.
pub fn us(v: &Value) -> String {
    match v.as_f64() {
        Some(ns) => fmt_us(ns / 1000.0),
        None => "–".into(),
    }
}

pub fn fmt_us(x: f64) -> String {
    if !x.is_finite() {
        "–".into()
    } else if x < 10.0 {
        format!("{x:.2}")
    } else if x < 100.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.0}")
    }
}

pub fn ratio(a: &Value, b: &Value) -> Option<f64> {
    let (a, b) = (a.as_f64()?, b.as_f64()?);
    (b > 0.0).then_some(a / b)
}

pub fn fmt_ratio(r: Option<f64>) -> String {
    r.map_or("–".into(), |r| format!("{r:.2}"))
}

pub fn run(args: &ReportArgs) -> ExitCode {
    let inputs = Inputs::load(args);
    if let Err(e) = std::fs::create_dir_all(&args.figures) {
        eprintln!("cohort-tools report: {}: {e}", args.figures.display());
        return ExitCode::from(1);
    }
    let rel = pathdiff(&args.figures, args.out.parent().unwrap_or(Path::new(".")));
    let md = sections::document(&inputs, &args.figures, &rel, &args.command);
    match std::fs::write(&args.out, md) {
        Ok(()) => {
            println!("wrote {} and figures in {}", args.out.display(), args.figures.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("cohort-tools report: {}: {e}", args.out.display());
            ExitCode::from(1)
        }
    }
}

/// `figures` relative to `base` when it lies below it (the usual docs/ + docs/figures/).
fn pathdiff(figures: &Path, base: &Path) -> String {
    figures.strip_prefix(base).map_or_else(|_| figures.display().to_string(), |p| p.display().to_string())
}
