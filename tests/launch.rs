//! `cohort launch` end to end: real processes, real iceoryx2 shared memory. Lock-step runs
//! are compared bit for bit with the in-process loop; real-time runs assert only what holds
//! on a noisy shared machine (every command accounted for, misses counted, clean exit).

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{bin, cohort, json, leftovers, scenario, text, Serial};

static SERIAL: Serial = Serial::new();

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock()
}

fn tmp(name: &str) -> std::path::PathBuf {
    common::tmp("launch", name)
}

#[test]
fn lockstep_run_is_bit_identical_to_the_in_process_loop() {
    let _serial = serial();
    for (file, secs) in [("s05_two_wmm_bar.toml", "3"), ("s03_unicycles_head_on.toml", "3"), ("s09_force_control.toml", "2")] {
        let dir = tmp(&format!("eq-{file}"));
        let run = dir.join("run");
        let sim = dir.join("sim");
        let o = cohort(&["launch", &scenario(file), "--mode", "lockstep", "--duration", secs, "--record", run.to_str().unwrap()]);
        assert!(run.join("record.csv").exists(), "{file}: {}", text(&o));
        cohort(&["simulate", &scenario(file), "--duration", secs, "--record-every", "1", "--out", sim.to_str().unwrap()]);
        let a = std::fs::read(run.join("record.csv")).unwrap();
        let b = std::fs::read(sim.join("record.csv")).unwrap();
        assert!(a.len() > 1000 && a == b, "{file}: multi-process record differs from in-process");
        // The MCAP record reads back to the same numbers.
        let exported = dir.join("export.csv");
        let e = cohort(&["export", run.to_str().unwrap(), "--csv", "--out", exported.to_str().unwrap()]);
        assert!(e.status.success(), "{}", text(&e));
        let mut x: Vec<String> = std::fs::read_to_string(&exported).unwrap().lines().map(String::from).collect();
        let mut y: Vec<String> = String::from_utf8(a).unwrap().lines().map(String::from).collect();
        assert_eq!(x.len(), y.len());
        // Columns come back in MCAP channel order; compare as sorted name → column maps.
        let cols = |rows: &mut Vec<String>| {
            let names: Vec<String> = rows[0].split(',').map(String::from).collect();
            let mut m = std::collections::BTreeMap::new();
            for (i, n) in names.iter().enumerate() {
                m.insert(
                    n.clone(),
                    rows[1..].iter().map(|r| r.split(',').nth(i).unwrap().parse::<f64>().unwrap().to_bits()).collect::<Vec<_>>(),
                );
            }
            m
        };
        assert!(cols(&mut x) == cols(&mut y), "{file}: MCAP export differs from the CSV record");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn s11_across_processes_kills_an_agent_and_passes() {
    let _serial = serial();
    let dir = tmp("s11");
    let o = cohort(&["launch", &scenario("s11_agent_failure.toml"), "--mode", "lockstep", "--record", dir.to_str().unwrap()]);
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(out.contains("fault: agent 2 at tick 5000") && out.contains("injected by the scenario"), "{out}");
    let v = json(&dir.join("criteria.json"));
    let det = v["criteria"].as_array().unwrap().iter().find(|c| c["name"] == "fault_detection_periods").unwrap();
    assert!(det["passed"].as_bool().unwrap() && det["measured"].as_f64().unwrap() <= 3.0, "{det}");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn start(args: &[&str]) -> Child {
    Command::new(bin()).args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
}

/// Waits until the run is underway (its children's shared memory exists).
fn wait_running(pid: u32) {
    let t0 = Instant::now();
    while leftovers(pid).len() < 10 && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
}

#[test]
fn sigint_and_sigterm_stop_the_run_cleanly() {
    let _serial = serial();
    for sig in [libc::SIGINT, libc::SIGTERM] {
        let dir = tmp(&format!("sig{sig}"));
        let mut child = start(&[
            "launch",
            &scenario("s05_two_wmm_bar.toml"),
            "--duration",
            "60",
            "--hold-limit",
            "10",
            "--record",
            dir.to_str().unwrap(),
        ]);
        let pid = child.id();
        wait_running(pid);
        assert!(!leftovers(pid).is_empty(), "the run should be using shared memory");
        unsafe { libc::kill(pid as i32, sig) };
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            assert!(t0.elapsed() < Duration::from_secs(20), "run did not stop on signal {sig}");
            std::thread::sleep(Duration::from_millis(20));
        };
        let out = child.wait_with_output().unwrap();
        let out = text(&out);
        assert!(!status.success(), "an interrupted run must not report success");
        assert!(out.contains("interrupted"), "{out}");
        assert!(leftovers(pid).is_empty(), "left behind: {:?}", leftovers(pid));
        // The record was finished properly: it reads back.
        let e = cohort(&["export", dir.to_str().unwrap(), "--csv", "--out", dir.join("x.csv").to_str().unwrap()]);
        assert!(e.status.success(), "{}", text(&e));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn after_sigkill_of_everything_the_next_launch_works_and_cleans_up() {
    let _serial = serial();
    let dir = tmp("sigkill");
    let mut child = start(&[
        "launch",
        &scenario("s05_two_wmm_bar.toml"),
        "--duration",
        "60",
        "--hold-limit",
        "10",
        "--record",
        dir.join("a").to_str().unwrap(),
    ]);
    let pid = child.id();
    wait_running(pid);
    // Everything, the reaper first (as a power cut would): nothing is left to clean up.
    let reaper = common::pid_with_args(&["reaper", "--supervisor", &pid.to_string()]).expect("the run's reaper");
    unsafe { libc::kill(reaper, libc::SIGKILL) };
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    child.wait().unwrap();
    std::thread::sleep(Duration::from_millis(300)); // the children die of PR_SET_PDEATHSIG
    assert!(!leftovers(pid).is_empty(), "a SIGKILLed run and reaper leave their files (nothing could remove them)");
    let o = cohort(&[
        "launch",
        &scenario("s03_unicycles_head_on.toml"),
        "--mode",
        "lockstep",
        "--duration",
        "1",
        "--record",
        dir.join("b").to_str().unwrap(),
    ]);
    let out = text(&o);
    assert!(dir.join("b/record.csv").exists(), "{out}");
    assert!(out.contains("removed shared memory left by"), "{out}");
    assert!(leftovers(pid).is_empty(), "stale files remain: {:?}", leftovers(pid));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn two_runs_in_parallel_never_meet() {
    let _serial = serial();
    let dir = tmp("parallel");
    let a = start(&[
        "launch",
        &scenario("s03_unicycles_head_on.toml"),
        "--mode",
        "lockstep",
        "--duration",
        "4",
        "--record",
        dir.join("a").to_str().unwrap(),
    ]);
    let b = start(&[
        "launch",
        &scenario("s03_unicycles_head_on.toml"),
        "--mode",
        "lockstep",
        "--duration",
        "4",
        "--record",
        dir.join("b").to_str().unwrap(),
    ]);
    let (oa, ob) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let ra = std::fs::read(dir.join("a/record.csv")).unwrap_or_default();
    let rb = std::fs::read(dir.join("b/record.csv")).unwrap_or_default();
    assert!(ra.len() > 1000 && ra == rb, "parallel runs disagree:\n{}\n{}", text(&oa), text(&ob));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_scenario_files_name_file_line_and_field() {
    let _serial = serial();
    let dir = tmp("bad");
    let good = std::fs::read_to_string(scenario("s05_two_wmm_bar.toml")).unwrap();
    let cases = [
        ("unknown-key.toml", good.replace("ee_stiffness = 200.0", "ee_stiffnes = 200.0"), "ee_stiffnes"),
        ("missing-field.toml", good.replace("bar = 0.4\n", "").replace("mass = 2.0\n", ""), "mass"),
        ("wrong-type.toml", good.replacen("kp = [100.0, 100.0, 100.0]", "kp = \"stiff\"", 1), "kp"),
        ("negative-mass.toml", good.replace("mass = 2.0", "mass = -2.0"), "field `plant.payload.mass`"),
        ("nan-gain.toml", good.replacen("ee_damping = 40.0", "ee_damping = nan", 1), "field `agents[0].controller.ee_damping`"),
        (
            "zero-radius.toml",
            good.replacen("[agents.robot]\n", "[agents.robot]\nparams = { r = 0.0 }\n", 1),
            "field `agents[0].robot.params.r`",
        ),
    ];
    for (name, body, needle) in cases {
        let path = dir.join(name);
        std::fs::write(&path, &body).unwrap();
        for cmd in ["check", "launch"] {
            let o = cohort(&[cmd, path.to_str().unwrap()]);
            let err = String::from_utf8_lossy(&o.stderr).to_string();
            assert_eq!(o.status.code(), Some(2), "{cmd} {name}: {err}");
            assert!(err.contains(&format!("{}:", path.display())) && err.contains(needle), "{cmd} {name}: {err}");
            // A line number follows the file name.
            let after = err.split(&format!("{}:", path.display())).nth(1).unwrap_or("");
            assert!(after.chars().next().is_some_and(|c| c.is_ascii_digit()), "{cmd} {name}: no line in {err}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn realtime_run_accounts_for_every_command() {
    let _serial = serial();
    let dir = tmp("rt");
    let o =
        cohort(&["launch", &scenario("s05_two_wmm_bar.toml"), "--duration", "2", "--hold-limit", "10", "--record", dir.to_str().unwrap()]);
    let out = text(&o);
    let t = json(&dir.join("timing.json"));
    assert_eq!(t["ticks"].as_u64(), Some(2000), "{out}");
    assert_eq!(t["interrupted"].as_bool(), Some(false));
    for a in t["agents"].as_array().unwrap() {
        // Every tick but the last is answered in time or counted as a miss: nothing is lost.
        let answered = a["compute_ns"]["count"].as_u64().unwrap();
        let misses = a["misses"].as_u64().unwrap();
        assert_eq!(answered + misses, 1999, "{a}");
        assert!(a["fault"].is_null(), "{a}");
    }
    assert!(t["end_to_end_ns"]["count"].as_u64().unwrap() > 0);
    assert!(dir.join("end_to_end.hgrm").exists() && dir.join("wake_up.hgrm").exists());
    // The run plan's shared memory covers what the run really held once it was up.
    let (planned, used) = (t["resources"]["planned"]["shm_bytes"].as_u64().unwrap(), t["resources"]["shm_bytes_used"].as_u64().unwrap());
    assert!(used > 1_000_000 && used <= planned, "used {used} of {planned} planned");
    assert_eq!(t["resources"]["planned"]["processes"].as_u64(), Some(5), "{}", t["resources"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn replay_reproduces_a_lockstep_run_and_catches_a_changed_controller() {
    let _serial = serial();
    let dir = tmp("replay");
    let o = cohort(&[
        "launch",
        &scenario("s11_agent_failure.toml"),
        "--mode",
        "lockstep",
        "--duration",
        "6",
        "--record",
        dir.to_str().unwrap(),
    ]);
    assert!(dir.join("record.mcap").exists(), "{}", text(&o));
    let r = cohort(&["replay", dir.to_str().unwrap()]);
    assert!(r.status.success(), "{}", text(&r));
    assert_eq!(text(&r).matches("reproduced bit for bit").count(), 4, "{}", text(&r));
    // The same observations through a controller with another gain must diverge.
    let s = std::fs::read_to_string(dir.join("scenario.toml")).unwrap();
    std::fs::write(dir.join("scenario.toml"), s.replacen("ee_stiffness = 200.0", "ee_stiffness = 201.0", 1)).unwrap();
    let r = cohort(&["replay", dir.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(1), "{}", text(&r));
    assert!(text(&r).contains("agent 0:") && text(&r).contains("commands differ"), "{}", text(&r));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A real-time run applies exactly the lock-step run's commands until its first deadline miss,
/// so its states agree bit for bit up to there (docs/architecture.md: a real-time run with zero
/// misses produces the same states as lock-step).
#[test]
fn realtime_states_equal_lockstep_states_until_the_first_miss() {
    let _serial = serial();
    let dir = tmp("rt-vs-ls");
    let file = scenario("s03_unicycles_head_on.toml");
    cohort(&["launch", &file, "--mode", "lockstep", "--duration", "1.5", "--record", dir.join("ls").to_str().unwrap()]);
    cohort(&["launch", &file, "--duration", "1.5", "--hold-limit", "10", "--record", dir.join("rt").to_str().unwrap()]);
    let rows = |p: &Path| -> (Vec<String>, Vec<Vec<String>>) {
        let text = std::fs::read_to_string(p).unwrap();
        let mut lines = text.lines();
        let head: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
        (head, lines.map(|l| l.split(',').map(String::from).collect()).collect())
    };
    let (h, ls) = rows(&dir.join("ls/record.csv"));
    let (h2, rt) = rows(&dir.join("rt/record.csv"));
    assert_eq!(h, h2);
    assert_eq!(ls.len(), rt.len());
    let fresh: Vec<usize> = h.iter().enumerate().filter(|(_, n)| n.ends_with(".fresh")).map(|(i, _)| i).collect();
    assert_eq!(fresh.len(), 2);
    // The first tick (after tick 0) whose applied commands were not all fresh: a miss.
    let first_miss = (1..rt.len()).find(|&k| fresh.iter().any(|&c| rt[k][c] != "1.0")).unwrap_or(rt.len());
    eprintln!("real time: first deadline miss at tick {first_miss} of {}", rt.len());
    // States up to and including the first miss tick come from identical commands.
    for k in 0..first_miss {
        assert_eq!(ls[k], rt[k], "tick {k} differs before any miss");
    }
    assert!(first_miss > 1, "no comparable ticks at all");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Our process loops allocate nothing: each process's steady-state allocations equal the
/// samples it sent, the one small block iceoryx2 0.10 allocates per loan (its own code).
#[test]
fn process_loops_allocate_only_what_iceoryx2_does_per_sample() {
    let _serial = serial();
    for file in ["s05_two_wmm_bar.toml", "s11_agent_failure.toml", "s09_force_control.toml"] {
        let dir = tmp(&format!("alloc-{file}"));
        let o = cohort(&["launch", &scenario(file), "--mode", "lockstep", "--duration", "2", "--record", dir.to_str().unwrap()]);
        let mut roles = 0;
        for e in std::fs::read_dir(&dir).unwrap().flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name.starts_with("alloc_") {
                let v = json(&e.path());
                assert!(v["ticks"].as_u64().unwrap() > 1000, "{file} {name}: {v}");
                assert_eq!(v["allocations"], v["sends"], "{file} {name}: {v}");
                roles += 1;
            }
        }
        assert!(roles >= 2, "{file}: no allocation reports: {}", text(&o));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// Lock-step never skips a tick: with every agent killed early, the plant alone paces the run,
/// and the record has one row per tick, each at its own time (once, 3 378 rows were recorded
/// for 30 000 ticks, row times wrong).
#[test]
fn lockstep_keeps_every_tick_when_every_agent_is_dead() {
    let _serial = serial();
    let dir = std::env::temp_dir().join(format!("cohort-launch-{}-all-dead", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut toml = std::fs::read_to_string(scenario("s05_two_wmm_bar.toml")).unwrap();
    toml.push_str("\n[[faults]]\nagent = 0\nat = 0.2\nkind = \"kill\"\n\n[[faults]]\nagent = 1\nat = 0.2\nkind = \"kill\"\n");
    let file = dir.join("all_dead.toml");
    std::fs::write(&file, toml).unwrap();
    let run = dir.join("run");
    let o = cohort(&["launch", file.to_str().unwrap(), "--mode", "lockstep", "--duration", "6", "--record", run.to_str().unwrap()]);
    let timing = json(&run.join("timing.json"));
    assert_eq!(timing["ticks"].as_u64(), Some(6000), "{}", text(&o));
    let csv = std::fs::read_to_string(run.join("record.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 6000, "one row per tick");
    for (k, row) in rows.iter().enumerate() {
        let t: f64 = row.split(',').next().unwrap().parse().unwrap();
        assert_eq!(t, k as f64 * 1e-3, "row {k} is at its tick's time");
    }
    let agents = timing["agents"].as_array().unwrap();
    assert!(agents.iter().all(|a| a["fault"]["tick"].as_u64() == Some(200)), "{timing}");
}

/// A run's tools use the scenario as the run used it: after `--period 0.002` a lock-step run
/// still replays bit for bit (replay once read the file's 1 ms period and differed from tick 49).
#[test]
fn replay_follows_the_run_plan_overrides() {
    let _serial = serial();
    let run = std::env::temp_dir().join(format!("cohort-launch-{}-period", std::process::id()));
    let _ = std::fs::remove_dir_all(&run);
    let r = run.to_str().unwrap();
    let o = cohort(&[
        "launch",
        &scenario("s01_unicycle_circle.toml"),
        "--mode",
        "lockstep",
        "--period",
        "0.002",
        "--duration",
        "2",
        "--record",
        r,
    ]);
    assert!(run.join("plan.json").exists(), "{}", text(&o));
    let o = cohort(&["replay", r]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(text(&o).contains("every command reproduced bit for bit"), "{}", text(&o));
}

/// Over-limit torques are saturated at the limit and counted, as a drive does, never refused:
/// S5 with a 2 m/s payload reference needs more than the 40 N·m limit for a few ticks, and
/// moves, tracks and passes (it used to refuse every command from tick 1 on and never move).
/// `simulate` and `launch` give the same verdict.
#[test]
fn saturated_commands_still_apply_and_both_runners_agree() {
    let _serial = serial();
    let dir = tmp("fast-s5");
    let toml = std::fs::read_to_string(scenario("s05_two_wmm_bar.toml")).unwrap().replace("rate = 0.1", "rate = 2.0");
    let file = dir.join("s05_fast.toml");
    std::fs::write(&file, toml).unwrap();
    let run = dir.join("run");
    let o = cohort(&["launch", file.to_str().unwrap(), "--mode", "lockstep", "--record", run.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let verdict = json(&run.join("criteria.json"));
    for a in verdict["agents"].as_array().unwrap() {
        let saturated = a["saturated"].as_u64().unwrap();
        assert!((1..100).contains(&saturated), "saturated briefly: {verdict}");
        assert_eq!(a["refused"].as_u64(), Some(0));
    }
    let csv = std::fs::read_to_string(run.join("record.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "agent0.saturated").expect("a saturated column");
    let marked = csv.lines().skip(1).filter(|l| l.split(',').nth(col) == Some("1.0")).count();
    assert_eq!(marked as u64, verdict["agents"][0]["saturated"].as_u64().unwrap(), "the record marks each saturated tick");
    let moved: f64 =
        csv.lines().last().unwrap().split(',').nth(header.iter().position(|h| *h == "payload.x").unwrap()).unwrap().parse().unwrap();
    assert!(moved > 35.0, "the payload moved 2 m/s for 20 s: x = {moved}");
    let s = cohort(&["simulate", file.to_str().unwrap(), "--out", dir.join("sim").to_str().unwrap()]);
    assert_eq!(s.status.code(), o.status.code(), "simulate and launch agree: {}", text(&s));
}

/// A bad flag gets its own one-line refusal, naming the flag and its bound, and exit 2 — a
/// negative number included (not clap's "use '-- -1'"), and in `simulate` and `bench` too.
#[test]
fn bad_flags_are_refused_naming_the_flag_and_its_bound() {
    let s5 = scenario("s05_two_wmm_bar.toml");
    for (args, flag, bound) in [
        (vec!["launch", &s5, "--duration", "-1"], "--duration", "positive"),
        (vec!["launch", &s5, "--period", "0"], "--period", "1e-5"),
        (vec!["launch", &s5, "--priority", "200"], "--priority", "1 to 99"),
        (vec!["launch", &s5, "--hold-limit", "-0.5"], "--hold-limit", ""),
        (vec!["launch", &s5, "--live", "127.0.0.1:0", "--live-rate", "-3"], "--live-rate", "positive"),
        (vec!["launch", &s5, "--live", "127.0.0.1"], "--live", "HOST:PORT"),
        (vec!["simulate", &s5, "--duration=-1"], "--duration", "positive"),
        (vec!["simulate", &s5, "--record-every", "0"], "--record-every", "1 (every tick) or more"),
        (vec!["simulate", &s5, "--duration", "1e-9"], "--duration", "at least one period"),
        (vec!["launch", &s5, "--duration", "1e-9"], "--duration", "at least one period"),
        (vec!["launch", &s5, "--poll-us", "99999999999"], "--poll-us", "1000000"),
        (vec!["launch", &s5, "--cpus", "0,4096"], "--cpus", "no CPU 4096"),
        (vec!["bench", "chain", "--agents", "65"], "--agents", "1 to 64"),
        (vec!["bench", "chain", "--seconds", "-1"], "--seconds", "3600"),
        (vec!["bench", "jitter", "--priority", "200"], "--priority", "1 to 99"),
        (vec!["bench", "hold", &s5, "--priority", "0"], "--priority", "1 to 99"),
        (vec!["bench", "hold", &s5, "--duration", "-1"], "--duration", "3600"),
        (vec!["device", "netft", "--rate", "0"], "--rate", "1 to 7000"),
        (vec!["device", "netft", "--buffered", "256"], "--buffered", "1 to 255"),
        (vec!["device", "netft", "--loss", "-0.5"], "--loss", "0 to 1"),
    ] {
        let o = cohort(&args);
        let out = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {out}");
        assert!(out.contains(flag) && out.contains(bound) && out.trim().lines().count() == 1, "{args:?}: {out}");
    }
}
