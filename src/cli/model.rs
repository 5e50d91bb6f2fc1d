//! `cohort model wmm`: one WMM's `H`, `h`, `J`, `J̇ż`, EE position and kinetic energy as JSON,
//! so controller designers can check the model against their own tools.

use clap::{Args, Subcommand};
use cohort_plant::params::WmmParamsSpec;
use cohort_plant::wmm::{dynamics, Coords};
use cohort_plant::WmmParams;
use nalgebra::Vector4;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Subcommand)]
pub enum ModelCommand {
    /// The reduced dynamics of one wheeled mobile manipulator at (q, ż).
    Wmm(WmmArgs),
}

#[derive(Args)]
pub struct WmmArgs {
    /// Full coordinates x,y,phi,thR,thL,th1,th2 (m, rad).
    #[arg(long, allow_hyphen_values = true)]
    q: String,
    /// Independent velocities thR_dot,thL_dot,th1_dot,th2_dot (rad/s).
    #[arg(long, allow_hyphen_values = true)]
    zd: String,
    /// TOML file with robot parameters that differ from the defaults (docs/model.md, Parameters).
    #[arg(long)]
    params: Option<PathBuf>,
}

pub fn run(cmd: ModelCommand) -> ExitCode {
    match cmd {
        ModelCommand::Wmm(args) => match wmm(&args) {
            Ok(text) => {
                println!("{text}");
                ExitCode::SUCCESS
            }
            Err(msg) => {
                eprintln!("cohort model wmm: {msg}");
                ExitCode::from(2)
            }
        },
    }
}

fn wmm(args: &WmmArgs) -> Result<String, String> {
    let q: [f64; 7] = parse_list("--q", &args.q)?;
    let zd: [f64; 4] = parse_list("--zd", &args.zd)?;
    let params = match &args.params {
        Some(path) => load_params(path)?,
        None => WmmParams::default(),
    };
    let d = dynamics(&params, &Coords::from(q), &Vector4::from(zd));
    let rows = |m: &dyn Fn(usize, usize) -> f64, r: usize, c: usize| -> Vec<Vec<f64>> {
        (0..r).map(|i| (0..c).map(|j| m(i, j)).collect()).collect()
    };
    let out = json!({
        "H": rows(&|i, j| d.mass[(i, j)], 4, 4),
        "h": d.bias.as_slice(),
        "J": rows(&|i, j| d.jacobian[(i, j)], 2, 4),
        "Jdot_zd": d.jdot_zd.as_slice(),
        "ee": d.ee.as_slice(),
        "kinetic_energy": d.kinetic_energy,
    });
    // serde_json writes the shortest representation that round-trips: full f64 precision.
    Ok(out.to_string())
}

/// Parses exactly `N` comma-separated finite numbers, naming the flag on error.
fn parse_list<const N: usize>(flag: &str, text: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!("{flag} needs {N} comma-separated numbers, got {}", parts.len()));
    }
    let mut out = [0.0; N];
    for (k, s) in parts.iter().enumerate() {
        let v: f64 = s.parse().map_err(|_| format!("{flag}: item {} ({s:?}) is not a number", k + 1))?;
        if !v.is_finite() {
            return Err(format!("{flag}: item {} ({s:?}) is not a finite number", k + 1));
        }
        out[k] = v;
    }
    Ok(out)
}

fn load_params(path: &Path) -> Result<WmmParams, String> {
    // A parameter table is a few hundred bytes; 1 MiB is the scenario files' cap.
    let text = cohort_scenario::text_file::read_text(path, cohort_scenario::Scenario::MAX_FILE_BYTES)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let spec: WmmParamsSpec = toml::from_str(&text).map_err(|e| format!("{}: {}", path.display(), one_line(&e.to_string())))?;
    spec.resolve().map_err(|e| match line_of_key(&text, &e.field) {
        Some(line) => format!("{}:{line}: {e}", path.display()),
        None => format!("{}: {e}", path.display()),
    })
}

/// The 1-based line where `key = …` is set, for error messages (arrays: `friction[2]` → `friction`).
fn line_of_key(text: &str, field: &str) -> Option<usize> {
    let key = field.split('[').next().unwrap_or(field);
    text.lines()
        .position(|l| {
            let l = l.trim_start();
            l.strip_prefix(key).is_some_and(|rest| rest.trim_start().starts_with('='))
        })
        .map(|i| i + 1)
}

fn one_line(s: &str) -> String {
    s.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" ")
}
