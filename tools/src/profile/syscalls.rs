//! What the loop asks of the kernel: syscalls per lock-step tick by kind (`strace -f -c` of two
//! run lengths, subtracted, so start-up and the end-of-run record cancel), and what one cheap
//! syscall costs on this machine (a virtual machine may make every kernel entry expensive).

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};

/// `syscall → calls` from `strace -c`'s table.
pub fn parse_strace(text: &str) -> BTreeMap<String, u64> {
    let mut m = BTreeMap::new();
    for line in text.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        // % time, seconds, usecs/call, calls, [errors], syscall
        if f.len() < 5 || f[0].parse::<f64>().is_err() || f.last() == Some(&"total") {
            continue;
        }
        if let Ok(calls) = f[3].parse::<u64>() {
            m.insert(f[f.len() - 1].to_string(), calls);
        }
    }
    m
}

#[derive(Debug, Clone, Serialize)]
pub struct SyscallView {
    /// Median cost of one `getppid`, ns (the cheapest round trip into the kernel).
    pub getppid_ns: f64,
    /// Syscalls per tick, all processes of the run, by name (most first).
    pub per_tick: Vec<(String, f64)>,
    pub total_per_tick: f64,
}

/// Median ns per `getppid` over a few batches.
pub fn getppid_ns() -> f64 {
    let mut v: Vec<f64> = (0..7)
        .map(|_| {
            let t0 = std::time::Instant::now();
            for _ in 0..20_000 {
                // SAFETY: getppid has no arguments and cannot fail.
                unsafe { libc::syscall(libc::SYS_getppid) };
            }
            t0.elapsed().as_nanos() as f64 / 20_000.0
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs `launch_args` under `strace -f -c` for `short` and `long` simulated seconds.
pub fn per_tick(exe: &Path, launch_args: &[String], short: f64, long: f64, tmp: &Path, period: f64) -> Result<SyscallView, String> {
    let mut tables = Vec::new();
    for secs in [short, long] {
        let file = tmp.join("strace.txt");
        let dir = tmp.join("strace-run");
        let _ = std::fs::remove_dir_all(&dir);
        Command::new("strace")
            .arg("-f")
            .arg("-c")
            .arg("-o")
            .arg(&file)
            .arg(exe)
            .args(launch_args)
            .args(["--duration", &secs.to_string(), "--record"])
            .arg(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .map_err(|e| format!("strace: {e}"))?;
        tables.push(parse_strace(&std::fs::read_to_string(&file).map_err(|e| format!("strace: {e}"))?));
    }
    let ticks = ((long - short) / period).round().max(1.0);
    let mut per: Vec<(String, f64)> = tables[1]
        .iter()
        .map(|(k, &b)| (k.clone(), b.saturating_sub(*tables[0].get(k).unwrap_or(&0)) as f64 / ticks))
        .filter(|(_, v)| *v >= 0.05)
        .collect();
    per.sort_by(|a, b| b.1.total_cmp(&a.1));
    let total = per.iter().map(|p| p.1).sum();
    Ok(SyscallView { getppid_ns: getppid_ns(), per_tick: per, total_per_tick: total })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strace_summary_parses() {
        let t = "% time     seconds  usecs/call     calls    errors syscall
------ ----------- ----------- --------- --------- -------------------
 17.35    1.233944          83     14717           wait4
  3.71    0.263709          10     24357      9925 recvfrom
------ ----------- ----------- --------- --------- -------------------
100.00    7.113766          52    135760     10396 total
";
        let m = parse_strace(t);
        assert_eq!(m.len(), 2);
        assert_eq!((m["wait4"], m["recvfrom"]), (14717, 24357));
    }
}
