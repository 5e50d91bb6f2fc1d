//! Latency statistics: HDR histograms (no allocation when recording), percentile summaries
//! (a budget is about the tail, not the mean), and HdrHistogram's percentile-distribution
//! text format so standard plotters read our files.

use hdrhistogram::Histogram;
use serde::Serialize;
use std::fmt::Write as _;

/// Values above this are clamped (and counted in `max`): 10 s in ns.
const HIGHEST_NS: u64 = 10_000_000_000;

/// One latency distribution, in nanoseconds.
#[derive(Debug, Clone)]
pub struct Latency {
    pub name: String,
    hist: Histogram<u64>,
    max: u64,
}

/// Percentiles of one distribution, ns.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    pub count: u64,
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub p999: u64,
    pub p9999: u64,
    pub max: u64,
    pub mean: f64,
}

impl Latency {
    /// A histogram from 1 ns to 10 s at 3 significant digits, allocated once.
    pub fn new(name: impl Into<String>) -> Self {
        let mut hist = Histogram::new_with_bounds(1, HIGHEST_NS, 3).expect("valid histogram bounds");
        hist.auto(false);
        Latency { name: name.into(), hist, max: 0 }
    }

    /// Records one value; never allocates.
    #[inline]
    pub fn record(&mut self, ns: u64) {
        self.max = self.max.max(ns);
        let _ = self.hist.record(ns.clamp(1, HIGHEST_NS));
    }

    pub fn count(&self) -> u64 {
        self.hist.len()
    }

    /// Values recorded above `ns` (to the histogram's 3 significant digits).
    pub fn count_above(&self, ns: u64) -> u64 {
        let edge = self.hist.highest_equivalent(ns.clamp(1, HIGHEST_NS));
        self.hist.count_between(edge.saturating_add(1), HIGHEST_NS)
    }

    pub fn summary(&self) -> Summary {
        // HDR buckets report a bucket's upper edge: never above the exact maximum recorded.
        let q = |p: f64| if self.hist.is_empty() { 0 } else { self.hist.value_at_quantile(p).min(self.max) };
        Summary {
            count: self.hist.len(),
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            p999: q(0.999),
            p9999: q(0.9999),
            max: self.max,
            mean: if self.hist.is_empty() { 0.0 } else { self.hist.mean() },
        }
    }

    /// Becomes a copy of `other` (same bounds): no allocation, so a real-time loop can hand a
    /// snapshot to another thread.
    pub fn copy_from(&mut self, other: &Latency) {
        self.hist.reset();
        let _ = self.hist.add(&other.hist);
        self.max = other.max;
    }

    /// Adds another histogram's counts (e.g. the same measure from several agents).
    pub fn merge(&mut self, other: &Latency) {
        let _ = self.hist.add(&other.hist);
        self.max = self.max.max(other.max);
    }

    /// HdrHistogram's percentile-distribution text, values in microseconds.
    pub fn percentile_distribution(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "{:>12} {:>14} {:>10} {:>14}\n", "Value", "Percentile", "TotalCount", "1/(1-Percentile)");
        let mut total = 0;
        if !self.hist.is_empty() {
            for v in self.hist.iter_quantiles(5) {
                total += v.count_since_last_iteration();
                let p = v.quantile_iterated_to();
                let inv = if p < 1.0 { format!("{:14.2}", 1.0 / (1.0 - p)) } else { String::new() };
                let value = v.value_iterated_to().min(self.max);
                let _ = writeln!(s, "{:12.3} {:2.12} {:10} {inv}", value as f64 / 1000.0, p, total);
            }
        }
        let m = self.summary();
        let _ = writeln!(
            s,
            "#[Mean    = {:12.3}, StdDeviation   = {:12.3}]",
            m.mean / 1000.0,
            if self.hist.is_empty() { 0.0 } else { self.hist.stdev() / 1000.0 }
        );
        let _ = writeln!(s, "#[Max     = {:12.3}, Total count    = {:12}]", m.max as f64 / 1000.0, m.count);
        let _ = writeln!(s, "#[Buckets = {:12}, SubBuckets     = {:12}]", self.hist.buckets(), self.hist.distinct_values());
        s
    }
}

/// A table row: p50, p90, p99, p99.9, p99.99, max in µs, and misses.
pub fn table_row(name: &str, s: &Summary, misses: Option<u64>) -> String {
    let us = |v: u64| v as f64 / 1000.0;
    format!(
        "{name:<28} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>8}",
        us(s.p50),
        us(s.p90),
        us(s.p99),
        us(s.p999),
        us(s.p9999),
        us(s.max),
        misses.map_or("-".to_string(), |m| m.to_string())
    )
}

/// The header matching [`table_row`].
pub fn table_header() -> String {
    format!("{:<28} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>8}", "latency (µs)", "p50", "p90", "p99", "p99.9", "p99.99", "max", "misses")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_a_known_distribution() {
        let mut l = Latency::new("test");
        for v in 1..=10_000u64 {
            l.record(v * 1000);
        }
        let s = l.summary();
        assert_eq!(s.count, 10_000);
        // 3 significant digits: within 0.1 % of the exact order statistic.
        for (got, want) in [(s.p50, 5_000_000u64), (s.p90, 9_000_000), (s.p99, 9_900_000), (s.p999, 9_990_000)] {
            assert!((got as f64 - want as f64).abs() <= want as f64 * 1e-3, "{got} vs {want}");
        }
        assert_eq!(s.max, 10_000_000);
        let text = l.percentile_distribution();
        assert!(text.contains("Percentile") && text.contains("#[Max"));
        assert!(text.lines().count() > 20);
    }

    #[test]
    fn clamps_instead_of_failing() {
        let mut l = Latency::new("big");
        l.record(0);
        l.record(u64::MAX);
        assert_eq!(l.count(), 2);
        assert_eq!(l.summary().max, u64::MAX);
    }

    #[test]
    fn no_percentile_is_above_the_maximum() {
        let mut l = Latency::new("t");
        // Values whose HDR buckets' upper edges lie above them.
        for v in [7_931_548u64, 695_800, 12_345_678, 1_000_001] {
            l.record(v);
        }
        let s = l.summary();
        for p in [s.p50, s.p90, s.p99, s.p999, s.p9999] {
            assert!(p <= s.max, "{p} > max {}", s.max);
        }
        assert_eq!(s.max, 12_345_678);
    }

    #[test]
    fn counts_above_a_threshold() {
        let mut l = Latency::new("t");
        for v in [10u64, 49_000_000, 50_000_000, 51_000_000, 2_000_000_000] {
            l.record(v);
        }
        assert_eq!(l.count_above(50_000_000), 2);
        assert_eq!(l.count_above(0), 5);
        assert_eq!(l.count_above(u64::MAX), 0);
    }
}
