//! The profiling section: why lock-step N = 2 runs at the speed it does, from
//! `cohort-tools profile` (placements, perf sched, strace, callgrind) and the plant-step bench.

use super::sections::row;
use super::sections::{bars_figure, profile_bars};
use super::{fmt_us, Inputs};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::Path;

pub fn profile(inp: &Inputs, dir: &Path, rel: &str) -> String {
    let mut s = String::from("## Lock-step: where the time goes (`cohort-tools profile`)\n\n");
    let Some(p) = &inp.profile else { return s + "Not measured in this run.\n\n" };
    let _ = writeln!(
        s,
        "Scenario `{}` (S5: two WMMs carry a bar; 4 processes), lock-step, {} simulated s per run.\n",
        p["scenario"].as_str().unwrap_or("?"),
        p["seconds"]
    );
    s += &placements(p);
    let sched = &p["sched"];
    if !sched.is_null() {
        s += &scheduler(sched);
        s += &bars_figure(dir, rel, &profile_bars(sched));
    }
    if !p["syscalls"].is_null() {
        s += &syscalls(&p["syscalls"]);
    }
    if !p["instructions"].is_null() {
        s += &instructions(&p["instructions"]);
    }
    s += &analysis(inp, p);
    s
}

fn placements(p: &Value) -> String {
    let mut s = format!("Placements, {} alternating repetitions each (median; the spinning runs are one twentieth as long):\n\n| placement | × real time (median) | runs |\n|---|---:|---|\n", p["repeats"]);
    for pl in p["placements"].as_array().into_iter().flatten() {
        let runs: Vec<String> =
            pl["x_real_time"].as_array().into_iter().flatten().filter_map(|x| x.as_f64()).map(|x| format!("{x:.1}")).collect();
        s += &row(&[
            pl["label"].as_str().unwrap_or("?").to_string(),
            format!("{:.1}", pl["median_x_real_time"].as_f64().unwrap_or(f64::NAN)),
            runs.join(", "),
        ]);
    }
    s + "\n"
}

fn scheduler(sched: &Value) -> String {
    let mut s = format!(
        "Scheduler events (`perf sched record`, the middle 80 % of one default run's loop): {} µs of wall time per tick; the CPUs were {:.0} % idle.\n\n| process | CPU µs per tick | woken → running, µs per tick | runs per tick | woken → running, µs per run |\n|---|---:|---:|---:|---:|\n",
        fmt_us(sched["tick_wall_us"].as_f64().unwrap_or(f64::NAN)),
        100.0 * sched["idle_fraction"].as_f64().unwrap_or(f64::NAN)
    );
    for r in sched["roles"].as_array().into_iter().flatten() {
        let f = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
        s += &row(&[
            r["role"].as_str().unwrap_or("?").to_string(),
            fmt_us(f("cpu_us_per_tick")),
            fmt_us(f("wake_delay_us_per_tick")),
            format!("{:.2}", f("slices_per_tick")),
            fmt_us(f("wake_delay_us_per_slice")),
        ]);
    }
    s
}

fn syscalls(v: &Value) -> String {
    let mut s = format!("\nSyscalls per tick, all four processes (`strace -f -c` of two run lengths, subtracted): {:.1} in all; one `getppid` costs {:.0} ns on this machine.\n\n| syscall | per tick |\n|---|---:|\n", v["total_per_tick"].as_f64().unwrap_or(f64::NAN), v["getppid_ns"].as_f64().unwrap_or(f64::NAN));
    for e in v["per_tick"].as_array().into_iter().flatten() {
        s += &row(&[format!("`{}`", e[0].as_str().unwrap_or("?")), format!("{:.2}", e[1].as_f64().unwrap_or(f64::NAN))]);
    }
    s
}

fn instructions(v: &Value) -> String {
    let mut s = String::from("\nUser-space instructions per tick (`valgrind --tool=callgrind --trace-children=yes` of two run lengths, subtracted, less each process's after-loop record and figures; a count, so the machine's noise barely enters):\n\n| process | loop, instructions per tick | of which |\n|---|---:|---|\n");
    for c in v.as_array().into_iter().flatten() {
        let parts: Vec<String> =
            c["parts"].as_array().into_iter().flatten().map(|p| format!("{} {}", p[0].as_str().unwrap_or("?"), p[1])).collect();
        s += &row(&[c["role"].as_str().unwrap_or("?").to_string(), c["loop_total"].to_string(), parts.join("; ")]);
    }
    s + "\n(Valgrind's floating-point emulation turns the WMM physics into NaN after a while, so the criteria fail under it; the instruction counts are unaffected: the physics has no data-dependent branches.)\n"
}

/// The generated reading of the numbers, and what would close the gap.
fn analysis(inp: &Inputs, p: &Value) -> String {
    let mut s = String::from("\n### Reading\n\n");
    let x = p["placements"].as_array().and_then(|a| a.first()).and_then(|d| d["median_x_real_time"].as_f64());
    if let Some(x) = x {
        let _ = writeln!(
            s,
            "- Target 50× real time (20 µs of wall time per tick); measured {x:.1}× ({:.0} µs per tick): {}.",
            1000.0 / x,
            if x >= 50.0 { "met".to_string() } else { format!("missed by {:.1}×", 50.0 / x) }
        );
    }
    let sched = &p["sched"];
    let instr = p["instructions"].as_array();
    let total_instr: Option<f64> = instr.map(|a| a.iter().filter_map(|c| c["loop_total"].as_f64()).sum());
    let physics = instr
        .and_then(|a| a.iter().find(|c| c["role"] == "plant"))
        .and_then(|c| c["parts"].as_array()?.iter().find(|q| q[0].as_str().is_some_and(|n| n.starts_with("physics")))?[1].as_f64());
    let step_ns = inp.plant_step.iter().find(|q| q.0 == 2).map(|q| q.1);
    let cpu: Option<f64> = sched["roles"].as_array().map(|a| a.iter().filter_map(|r| r["cpu_us_per_tick"].as_f64()).sum());
    let wakes: Option<f64> = sched["roles"].as_array().map(|a| a.iter().filter_map(|r| r["slices_per_tick"].as_f64()).sum());
    let delay: Option<f64> = sched["roles"].as_array().map(|a| a.iter().filter_map(|r| r["wake_delay_us_per_tick"].as_f64()).sum());
    if let (Some(ti), Some(ph), Some(ns)) = (total_instr, physics, step_ns) {
        let rate = ph / ns;
        let user_us = ti / rate / 1e3;
        let _ = writeln!(s, "- The four loops execute {ti:.0} user-space instructions per tick. At the rate the plant step runs them in its own benchmark ({rate:.1} per ns: {ph:.0} instructions in {} µs), that is about {} µs of user-space time per tick.", fmt_us(ns / 1e3), fmt_us(user_us));
        if let Some(c) = cpu {
            let _ = writeln!(s, "- The processes use {} µs of CPU per tick in all (perf sched): about {} µs more than their own code needs. That is time in the kernel: syscalls, context switches and wake-ups (the `runs per tick` column: {:.1} wake-ups per tick), each of which in a virtual machine can also cost an exit to the hypervisor (an inter-processor interrupt to wake an idle vCPU).", fmt_us(c), fmt_us((c - user_us).max(0.0)), wakes.unwrap_or(f64::NAN));
        }
    }
    if let Some(d) = delay {
        let _ = writeln!(
            s,
            "- Woken processes waited {} µs per tick in all for a CPU (woken → running), part of the critical path of each tick.",
            fmt_us(d)
        );
    }
    if let Some(n) = p["syscalls"]["total_per_tick"].as_f64() {
        let get = |k: &str| {
            p["syscalls"]["per_tick"].as_array().and_then(|a| a.iter().find(|e| e[0] == k)).and_then(|e| e[1].as_f64()).unwrap_or(0.0)
        };
        let _ = writeln!(s, "- {n:.0} syscalls per tick: `fcntl` {:.1}, `recvfrom` {:.1}, `sendto` {:.1}, `setsockopt` {:.1}, `wait4` {:.1}. iceoryx2 0.10's event (a Unix datagram socket) switches the socket between blocking and non-blocking mode with two `fcntl` calls whenever a blocking wait follows a non-blocking drain (every wake-up), sets its receive timeout with `setsockopt` on every wait, and drains with one more `recvfrom`; every `notify` is a `sendto`. `wait4` is the lock-step loop asking its children whether they are still alive (`try_wait`), every 10 ms.", get("fcntl"), get("recvfrom"), get("sendto"), get("setsockopt"), get("wait4"));
    }
    s += "\nWhat the runtime does about it (the placements table compares each choice):\n\n";
    s += "1. **Poll briefly, then block** in lock-step waits (plant, agents, IO, scheduler; `--poll-us`, default 60): a process polls its subscriber, yielding the CPU between polls, before it sleeps on the event. A lock-step peer answers within about one hop, so most waits end while polling: no sleep, no wake-up, no event syscalls.\n";
    s += "2. **Normal priority in lock-step** (`--priority` defaults to 0 there, 80 in real time): with fewer cores than processes, a polling process at a fixed real-time priority keeps a woken peer of lower priority off the CPU; lock-step has no deadlines that a priority would protect.\n";
    s += "3. **Children are looked after every 10 ms**, not at every wake-up (the `wait4` calls above).\n\n";
    s += "Left: waiting on the listener's file descriptor (a WaitSet, or `poll`) and only `try_wait`-ing it would keep iceoryx2's socket non-blocking and save the two `fcntl` and the `setsockopt` of every blocking wait; placing a small run's processes on one CPU (`--cpus 0,0,0`) avoids cross-CPU wake-ups.\n\n";
    s
}
