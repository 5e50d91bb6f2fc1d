//! Helpers the end-to-end tests share: the binary under test, scenario paths, scratch
//! directories, running `cohort` and reading what it wrote.
#![allow(dead_code)] // each test crate uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_cohort")
}

pub fn scenario(name: &str) -> String {
    format!("{}/scenarios/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// A fresh directory `cohort-<suite>-<pid>-<name>` under the system's temporary directory.
pub fn tmp(suite: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("cohort-{suite}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn cohort(args: &[&str]) -> Output {
    Command::new(bin()).args(args).output().expect("run cohort")
}

/// stdout and stderr together.
pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

/// Files of the runs whose supervisor had this pid, in /dev/shm and iceoryx2's directory.
pub fn leftovers(pid: u32) -> Vec<String> {
    leftovers_with_prefix(&format!("cohort_{pid}_"))
}

/// Files whose names start with `prefix`, in /dev/shm and iceoryx2's directory.
pub fn leftovers_with_prefix(prefix: &str) -> Vec<String> {
    let mut v = Vec::new();
    fn walk(dir: &Path, prefix: &str, v: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(dir) else { return };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, prefix, v);
            } else if e.file_name().to_string_lossy().starts_with(prefix) {
                v.push(p.display().to_string());
            }
        }
    }
    walk(Path::new("/dev/shm"), prefix, &mut v);
    walk(Path::new("/tmp/iceoryx2"), prefix, &mut v);
    v
}

/// For suites whose tests each start several processes: one test at a time, so real-time
/// runs do not compete for this machine's cores.
pub struct Serial(std::sync::Mutex<()>);

impl Serial {
    pub const fn new() -> Self {
        Serial(std::sync::Mutex::new(()))
    }
    pub fn lock(&self) -> std::sync::MutexGuard<'_, ()> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The pid of the child of the run in `run` (its directory) whose role arguments contain all of
/// `role` (e.g. `["plant"]`, `["agent", "--index", "0"]`): children are
/// `cohort role … --plan RUN/plan.json`.
pub fn role_pid(run: &Path, role: &[&str]) -> Option<i32> {
    let plan = run.join("plan.json").display().to_string();
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: i32 = e.file_name().to_string_lossy().parse().ok()?;
        let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
        let args: Vec<String> = cmd.split(|&b| b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
        let has = |w: &str| args.iter().any(|a| a == w);
        (has("role") && args.contains(&plan) && role.iter().all(|w| has(w))).then_some(pid)
    })
}

/// The pid of a live process (not a zombie) whose arguments contain all of `words`.
pub fn pid_with_args(words: &[&str]) -> Option<i32> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: i32 = e.file_name().to_string_lossy().parse().ok()?;
        let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
        let args: Vec<String> = cmd.split(|&b| b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
        words.iter().all(|w| args.iter().any(|a| a == w)).then_some(pid)
    })
}

/// The run's only device trouble was a simulated Net F/T's watchdog (a robot's force sensor
/// fault, nothing malformed on any device link): the machine held it silent, not a defect.
pub fn sensor_stalled(run: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(run.join("io.json")) else { return false };
    let Ok(io) = serde_json::from_str::<serde_json::Value>(&text) else { return false };
    let agents = io["agents"].as_array().cloned().unwrap_or_default();
    let faulted = agents.iter().any(|a| a["faults"].as_array().is_some_and(|f| f.iter().any(|f| f == "force sensor fault")));
    let clean = agents.iter().all(|a| a["can"]["malformed"] == 0 && a["netft"]["malformed"] == 0 && a["master"]["malformed"] == 0);
    faulted && clean
}

/// A run through the simulated devices into `run` (`launch` runs it), tried up to three times
/// while the only trouble is the machine: the Net F/T's watchdog is 5 ms of wall-clock
/// silence, which a stalled VM can exceed even in lock-step (each retry says so); any other
/// failure, or three stalls in a row, is returned as it is.
pub fn retry_sensor_stalls(run: &Path, launch: impl Fn() -> Output) -> Output {
    for attempt in 1..=3 {
        let _ = std::fs::remove_dir_all(run);
        let o = launch();
        let stalled = !o.status.success() && sensor_stalled(run) && !text(&o).contains("panicked");
        if !stalled || attempt == 3 {
            return o;
        }
        eprintln!("attempt {attempt}: the machine held a simulated Net F/T silent past its 5 ms watchdog; trying again");
    }
    unreachable!()
}
