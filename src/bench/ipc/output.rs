//! What `cohort bench ipc` prints and writes: one row per variant (one-way hop percentiles),
//! the ratio ours / raw iceoryx2 at p50 and p99 per wait strategy, and, with `--out`, a JSON
//! summary and one HdrHistogram percentile file per variant for plots.

use super::side::{Path, VARIANTS};
use super::Measured;
use cohort_runtime::stats::Summary;
use std::path::Path as FsPath;

/// The run's settings, for the JSON summary.
pub struct Meta {
    pub message: &'static str,
    pub bytes: usize,
    pub blocks: u64,
    pub per_block: u64,
    pub interval_us: u64,
    pub priority: i32,
    pub cpus: Option<Vec<usize>>,
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

fn ratio(a: u64, b: u64) -> Option<f64> {
    (b > 0).then(|| a as f64 / b as f64)
}

/// `(ours, raw)` summaries of one wait strategy.
fn pair(results: &[Measured], spin: bool) -> Option<(Summary, Summary)> {
    let find = |p: Path| VARIANTS.iter().position(|v| v.path == p && v.spin == spin).map(|i| results[i].hop.summary());
    Some((find(Path::Ours)?, find(Path::Raw)?))
}

pub fn print(results: &[Measured]) {
    println!("\none-way hop latency (µs): CLOCK_MONOTONIC stamps in the payload, both directions pooled");
    println!(
        "{:<24} {:>8} {:>9} {:>9} {:>9} {:>9} {:>10} {:>11} {:>10}",
        "variant", "hops", "p50", "p90", "p99", "p99.9", "max", "rtt/2 p50", "allocs/rt"
    );
    for (v, r) in VARIANTS.iter().zip(results) {
        let s = r.hop.summary();
        let trips = r.rtt.count().max(1);
        println!(
            "{:<24} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>11.1} {:>10.2}",
            v.label(),
            s.count,
            us(s.p50),
            us(s.p90),
            us(s.p99),
            us(s.p999),
            us(s.max),
            us(r.rtt.summary().p50),
            r.allocations as f64 / trips as f64
        );
    }
    println!();
    for spin in [false, true] {
        if let Some((o, r)) = pair(results, spin) {
            let f = |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.2}"));
            println!(
                "ratio ours/raw {:<9} p50 {}  p99 {}",
                if spin { "spinning" } else { "blocking" },
                f(ratio(o.p50, r.p50)),
                f(ratio(o.p99, r.p99))
            );
        }
    }
}

pub fn write(dir: &FsPath, meta: &Meta, results: &[Measured]) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut variants = Vec::new();
    for (v, r) in VARIANTS.iter().zip(results) {
        let file = format!("ipc-{}.hgrm", v.stem());
        std::fs::write(dir.join(&file), r.hop.percentile_distribution()).map_err(|e| format!("{file}: {e}"))?;
        variants.push(serde_json::json!({
            "name": v.label(), "path": v.path_name(), "wait": v.wait_name(), "hgrm": file,
            "hop_ns": r.hop.summary(), "rtt_half_ns": r.rtt.summary(),
            "allocations_per_round_trip": r.allocations as f64 / r.rtt.count().max(1) as f64,
        }));
    }
    let ratios: serde_json::Map<String, serde_json::Value> = [false, true]
        .into_iter()
        .filter_map(|spin| {
            let (o, r) = pair(results, spin)?;
            Some((
                (if spin { "spinning" } else { "blocking" }).to_string(),
                serde_json::json!({"p50": ratio(o.p50, r.p50), "p99": ratio(o.p99, r.p99)}),
            ))
        })
        .collect();
    let v = serde_json::json!({
        "method": "one-way hop latency from CLOCK_MONOTONIC stamps in the payload, both directions of a ping-pong pooled",
        "message": meta.message, "bytes": meta.bytes, "blocks": meta.blocks, "round_trips_per_block": meta.per_block,
        "interval_us": meta.interval_us, "priority": meta.priority, "cpus": meta.cpus,
        "variants": variants, "ratio_ours_raw": ratios,
    });
    let path = dir.join("ipc.json");
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap_or_default()).map_err(|e| format!("{}: {e}", path.display()))
}
