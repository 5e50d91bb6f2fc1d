//! Signals never end a role: a stop and continue (SIGSTOP, SIGCONT) of an agent, the plant or
//! the IO process is waited out — in lock-step the run then completes with the very record of
//! an undisturbed run; in real time the role carries on to the end of the run and what its
//! robots went through meanwhile is counted. Real processes, real signals.

mod common;

use common::{bin, json, role_pid, scenario, tmp, Serial};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

static SERIAL: Serial = Serial::new();

/// Runs `launch S5` with `extra` args into `dir`; once the run has begun (its first line is
/// printed), stops the child with `role` for `pause`, then continues it. Returns the exit
/// code and how long the run took after the stop was sent.
fn launch_with_stop(dir: &Path, extra: &[&str], role: &[&str], pause: Duration) -> (i32, Duration) {
    launch_file_with_stop("s05_two_wmm_bar.toml", dir, extra, role, Duration::ZERO, pause)
}

/// As [`launch_with_stop`], for scenario `file`, the stop sent `after` the first line.
fn launch_file_with_stop(file: &str, dir: &Path, extra: &[&str], role: &[&str], after: Duration, pause: Duration) -> (i32, Duration) {
    let mut child = Command::new(bin())
        .args(["launch", &scenario(file), "--record", dir.to_str().unwrap()])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("launch");
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    out.read_line(&mut first).unwrap();
    assert!(first.contains(" — "), "first line: {first}");
    std::thread::sleep(after);
    let pid = role_pid(dir, role).unwrap_or_else(|| panic!("no {role:?} process"));
    let stopped = Instant::now();
    // SAFETY: signalling a child process of this test's run.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    std::thread::sleep(pause);
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGCONT) };
    // Drain the rest so the supervisor never blocks on a full pipe.
    let rest = std::thread::spawn(move || out.lines().map_while(Result::ok).collect::<Vec<_>>());
    let status = child.wait().unwrap();
    let took = stopped.elapsed();
    let lines = rest.join().unwrap();
    assert!(!lines.iter().any(|l| l.contains("process exited") || l.contains("process killed")), "a role ended: {lines:?}");
    (status.code().unwrap_or(-1), took)
}

fn lockstep_stop_is_waited_out(role: &[&str], name: &str) {
    let _serial = SERIAL.lock();
    let calm = tmp("signals", &format!("{name}-calm"));
    let o = Command::new(bin())
        .args(["launch", &scenario("s05_two_wmm_bar.toml"), "--mode", "lockstep", "--duration", "8", "--record"])
        .arg(&calm)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "undisturbed run");
    let reference = std::fs::read(calm.join("record.csv")).unwrap();
    // The stop must land while the run goes on: a run that ended before it proves nothing, so
    // it is tried again (a lock-step run of 8 s of S5 takes a fraction of a second).
    for attempt in 0..5 {
        let dir = tmp("signals", &format!("{name}-{attempt}"));
        let (code, took) = launch_with_stop(&dir, &["--mode", "lockstep", "--duration", "8"], role, Duration::from_millis(1000));
        assert_eq!(code, 0, "the run completes and passes");
        if took < Duration::from_millis(1000) {
            continue; // the run was over before the stop: not a test of it
        }
        let record = std::fs::read(dir.join("record.csv")).unwrap();
        assert!(record == reference, "a stopped {role:?} changed the lock-step record");
        let timing = json(&dir.join("timing.json"));
        assert!(timing["agents"].as_array().unwrap().iter().all(|a| a["fault"].is_null()), "{timing}");
        return;
    }
    panic!("the run always ended before the stop landed: nothing was tested");
}

#[test]
fn lockstep_waits_out_a_stopped_agent() {
    lockstep_stop_is_waited_out(&["agent", "--index", "0"], "agent");
}

#[test]
fn lockstep_waits_out_a_stopped_plant() {
    lockstep_stop_is_waited_out(&["plant"], "plant");
}

#[test]
fn realtime_roles_carry_on_after_stops_of_5_ms_50_ms_and_1_s() {
    let _serial = SERIAL.lock();
    // The HIL agent: its drives are stopped while it is out and enabled again once it is back.
    let cases: [(&str, &[&str], &str); 4] = [
        ("s05_two_wmm_bar.toml", &["agent", "--index", "1"], "agent"),
        ("s05_two_wmm_bar.toml", &["plant"], "plant"),
        ("s12_force_control_hil.toml", &["io"], "io"),
        ("s12_force_control_hil.toml", &["agent", "--index", "0"], "hil-agent"),
    ];
    for (file, role, name) in cases {
        for pause_ms in [5u64, 50, 1000] {
            let name = format!("rt-{name}-{pause_ms}ms");
            let dir = tmp("signals", &name);
            // 3 s of real time; the role is stopped half a second in (past the warm-up).
            let (code, _) =
                launch_file_with_stop(file, &dir, &["--duration", "3"], role, Duration::from_millis(500), Duration::from_millis(pause_ms));
            // What the stop did may fail criteria (exit 1); it never ends a role.
            assert!(code == 0 || code == 1, "{name}: exit {code}");
            let timing = json(&dir.join("timing.json"));
            assert_eq!(timing["ticks"].as_u64(), Some(3000), "{name}: every tick released: {timing}");
            assert!(timing["plant_died"].is_null() && timing["plant_ticks_lost"] == 0, "{name}: {timing}");
            let agents = timing["agents"].as_array().unwrap();
            for a in agents {
                assert_ne!(a["fault"]["cause"].as_str(), Some("exited"), "{name}: {a}");
            }
            let criteria = json(&dir.join("criteria.json"));
            let rows = std::fs::read_to_string(dir.join("record.csv")).unwrap().lines().count() - 1;
            assert_eq!(rows, 3000, "{name}: one row per tick");
            // Whatever stopped, the robots' commands held or went safe meanwhile, and it shows.
            let misses: u64 = agents.iter().map(|a| a["misses"].as_u64().unwrap()).sum();
            let degraded: u64 = (0..agents.len())
                .map(|i| criteria["agents"][i]["held"].as_u64().unwrap() + criteria["agents"][i]["safe"].as_u64().unwrap())
                .sum();
            if name.contains("-io-") {
                // The IO process stopped: its drives' and sensor's answers stop with it.
                let io = json(&dir.join("io.json"));
                let late: u64 = io["agents"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|a| a["late_answers"].as_u64().unwrap_or(0) + a["force_missing"].as_u64().unwrap_or(0))
                    .sum();
                assert!(misses + degraded + late > 0, "{name}: the stop left no trace: {timing} {io}");
            } else {
                assert!(misses > 0 && degraded > 0, "{name}: the stop left no trace: misses {misses}, held or safe {degraded}");
            }
            if pause_ms == 1000 && !name.contains("-io-") {
                // Past the hold budget: out, then back in once in time again; a partner left
                // alone meanwhile pauses. Nobody is faulted, for good or otherwise.
                for (i, a) in agents.iter().enumerate() {
                    let stopped = name.contains("plant") || i == usize::from(name.contains("rt-agent"));
                    if stopped {
                        assert_eq!((a["out_for_lateness"].as_u64(), a["readmitted"].as_u64()), (Some(1), Some(1)), "{name}: {a}");
                    }
                    assert!(a["fault"].is_null(), "{name}: {a}");
                }
                if name.contains("rt-agent") {
                    assert!(agents[0]["paused"].as_u64().unwrap() > 0, "{name}: {timing}");
                }
                if name.contains("hil-agent") {
                    // Commands apply again after it is back: fresh ticks at the end.
                    let rec = std::fs::read_to_string(dir.join("record.csv")).unwrap();
                    let head: Vec<&str> = rec.lines().next().unwrap().split(',').collect();
                    let fresh = head.iter().position(|h| *h == "agent0.fresh").unwrap();
                    let last: Vec<&str> = rec.lines().last().unwrap().split(',').collect();
                    assert_eq!(last[fresh], "1.0", "{name}: not back in control at the end");
                }
            }
        }
    }
}

#[test]
fn sigint_and_sigterm_stop_a_lockstep_run_cleanly_and_alike() {
    let _serial = SERIAL.lock();
    let mut codes = Vec::new();
    for (sig, name) in [(libc::SIGINT, "int"), (libc::SIGTERM, "term")] {
        let dir = tmp("signals", &format!("stop-{name}"));
        let mut child = Command::new(bin())
            .args(["launch", &scenario("s10_ring_8.toml"), "--mode", "lockstep", "--record", dir.to_str().unwrap()])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut first = String::new();
        out.read_line(&mut first).unwrap();
        std::thread::sleep(Duration::from_millis(300));
        // SAFETY: signalling the supervisor this test started.
        unsafe { libc::kill(child.id() as i32, sig) };
        let rest: Vec<String> = out.lines().map_while(Result::ok).collect();
        let code = child.wait().unwrap().code();
        let timing = json(&dir.join("timing.json"));
        assert_eq!(timing["interrupted"], true, "{name}: {rest:?}");
        let ticks = timing["ticks"].as_u64().unwrap();
        assert!(ticks > 0 && ticks < 20_000, "{name}: {ticks} ticks");
        // Every released tick is in the record, one row each.
        let rows = std::fs::read_to_string(dir.join("record.csv")).unwrap().lines().count() as u64 - 1;
        assert_eq!(rows, ticks, "{name}");
        assert!(rest.iter().any(|l| l.contains("interrupted")), "{name}: {rest:?}");
        codes.push(code);
    }
    assert_eq!(codes[0], codes[1], "SIGINT and SIGTERM end a run with the same status");
    assert_eq!(codes[0], Some(1), "an interrupted run is not a pass");
}
