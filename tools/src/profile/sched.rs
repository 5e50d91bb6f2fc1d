//! Where a lock-step tick's wall time goes, from the kernel's scheduler events: `perf sched
//! record` around one run, then `perf sched timehist`, whose every line is one slice a task
//! ran (with the time it waited before, and its scheduling delay: from being woken to running).
//! Per process of the run, over the middle of the loop, that gives CPU time and wake-up delay
//! per tick; the idle task's slices give how much of the CPUs sat idle.

use serde::Serialize;

/// One `timehist` line.
#[derive(Debug, Clone, PartialEq)]
pub struct Slice {
    /// End of the slice, s (the clock perf was told to use).
    pub at: f64,
    pub comm: String,
    pub tid: u32,
    pub pid: u32,
    pub sch_delay_ms: f64,
    pub run_ms: f64,
}

/// Parses `perf sched timehist` output; header and odd lines are skipped.
pub fn parse(text: &str) -> Vec<Slice> {
    let mut v = Vec::new();
    for line in text.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 6 || !f[1].starts_with('[') {
            continue;
        }
        let (Ok(at), Ok(delay), Ok(run)) = (f[0].parse::<f64>(), f[f.len() - 2].parse::<f64>(), f[f.len() - 1].parse::<f64>()) else {
            continue;
        };
        let task = f[2..f.len() - 3].join(" ");
        if task == "<idle>" {
            v.push(Slice { at, comm: task, tid: 0, pid: 0, sch_delay_ms: delay, run_ms: run });
            continue;
        }
        let Some((comm, ids)) = task.rsplit_once('[') else { continue };
        let ids = ids.trim_end_matches(']');
        let (tid, pid) = match ids.split_once('/') {
            Some((t, p)) => (t.parse().unwrap_or(0), p.parse().unwrap_or(0)),
            None => {
                let p = ids.parse().unwrap_or(0);
                (p, p)
            }
        };
        v.push(Slice { at, comm: comm.to_string(), tid, pid, sch_delay_ms: delay, run_ms: run });
    }
    v
}

/// One process's share of the window, per tick.
#[derive(Debug, Clone, Serialize)]
pub struct RoleTime {
    pub role: String,
    pub cpu_us_per_tick: f64,
    pub wake_delay_us_per_tick: f64,
    pub slices_per_tick: f64,
    pub wake_delay_us_per_slice: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct SchedSummary {
    pub window_s: f64,
    pub ticks_in_window: f64,
    pub tick_wall_us: f64,
    /// Share of all CPUs' time in the window that was idle.
    pub idle_fraction: f64,
    pub roles: Vec<RoleTime>,
}

/// Sums the slices of the run's main threads over the middle 80 % of the span in which the
/// first agent ran (the loop: agents run only then). `launch_pid` is the supervisor; `forked`
/// what it started, in order (its threads too: only those seen running as processes are kept),
/// i.e. the plant and the agents. `tick_wall_us` is the loop's wall time per tick (from the
/// run's `timing.json`).
pub fn summarise(slices: &[Slice], launch_pid: u32, forked: &[u32], cpus: usize, tick_wall_us: f64) -> Option<SchedSummary> {
    let children: Vec<u32> =
        forked.iter().copied().filter(|&p| slices.iter().any(|s| s.pid == p && s.tid == p && s.comm == "cohort")).collect();
    let agent0 = *children.get(1)?;
    let span: Vec<f64> = slices.iter().filter(|s| s.pid == agent0).map(|s| s.at).collect();
    let (a, b) = (span.first()?, span.last()?);
    let (w0, w1) = (a + 0.1 * (b - a), b - 0.1 * (b - a));
    let window = w1 - w0;
    if window <= 0.0 || tick_wall_us <= 0.0 {
        return None;
    }
    let ticks = window * 1e6 / tick_wall_us;
    let inside = |s: &&Slice| s.at >= w0 && s.at <= w1;
    let idle_ms: f64 = slices.iter().filter(inside).filter(|s| s.pid == 0).map(|s| s.run_ms).sum();
    let mut roles = Vec::new();
    for (i, pid) in std::iter::once(launch_pid).chain(children.iter().copied()).enumerate() {
        let mine: Vec<&Slice> = slices.iter().filter(inside).filter(|s| s.pid == pid && s.tid == pid).collect();
        let (run, delay, n) =
            (mine.iter().map(|s| s.run_ms).sum::<f64>(), mine.iter().map(|s| s.sch_delay_ms).sum::<f64>(), mine.len() as f64);
        let role = match i {
            0 => "scheduler".to_string(),
            1 => "plant".to_string(),
            k => format!("agent {}", k - 2),
        };
        roles.push(RoleTime {
            role,
            cpu_us_per_tick: run * 1e3 / ticks,
            wake_delay_us_per_tick: delay * 1e3 / ticks,
            slices_per_tick: n / ticks,
            wake_delay_us_per_slice: if n > 0.0 { delay * 1e3 / n } else { 0.0 },
        });
    }
    Some(SchedSummary {
        window_s: window,
        ticks_in_window: ticks,
        tick_wall_us,
        idle_fraction: idle_ms / 1e3 / (window * cpus as f64),
        roles,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = "           time    cpu  task name                       wait time  sch delay   run time
                        [tid/pid]                          (msec)     (msec)     (msec)
--------------- ------  ------------------------------  ---------  ---------  ---------
   10.000000 [0000]  cohort[100]                         0.000      0.000      0.010
   10.000010 [0001]  cohort[101]                         0.000      0.002      0.020
   10.000020 [0001]  cohort[102]                         0.000      0.003      0.005
   10.000030 [0000]  <idle>                              0.000      0.000      0.015
   10.000040 [0001]  kworker/u8:3-kv[10675]              0.000      1.491      0.016
   10.000050 [0000]  cohort[103/100]                     0.000      0.000      0.001
   10.000100 [0001]  cohort[102]                         0.000      0.001      0.005
";

    #[test]
    fn timehist_lines_parse() {
        let s = parse(SAMPLE);
        assert_eq!(s.len(), 7);
        assert_eq!((s[0].comm.as_str(), s[0].tid, s[0].pid, s[0].run_ms), ("cohort", 100, 100, 0.010));
        assert_eq!((s[4].comm.as_str(), s[4].pid), ("kworker/u8:3-kv", 10675));
        assert_eq!((s[5].tid, s[5].pid), (103, 100));
        assert_eq!(s[3].comm, "<idle>");
    }

    #[test]
    fn roles_follow_start_order() {
        let s = parse(SAMPLE);
        let m = summarise(&s, 100, &[103, 101, 102, 999], 2, 10.0).unwrap();
        let names: Vec<&str> = m.roles.iter().map(|r| r.role.as_str()).collect();
        assert_eq!(names, ["scheduler", "plant", "agent 0"]);
    }
}
