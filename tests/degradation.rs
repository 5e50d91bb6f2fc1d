//! Real time that degrades and says so, end to end with real processes: a death faults at once,
//! a late agent is held for the hold budget and then made safe, a lone survivor halts with a
//! named fault, and every held, safe or refused tick of a 30 s run is in the record, the
//! summary and `timing.json` alike. Lock-step cases are exact; real-time cases assert what
//! holds on a noisy machine, and try again when the machine spoils a precondition.

mod common;

use common::{cohort, json, scenario, text, tmp, Serial};
use std::path::Path;

static SERIAL: Serial = Serial::new();

/// A record's columns by name.
struct Record {
    names: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Record {
    fn read(path: &Path) -> Record {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut lines = text.lines();
        let names = lines.next().unwrap().split(',').map(String::from).collect();
        let rows = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
        Record { names, rows }
    }

    fn col(&self, name: &str) -> Vec<f64> {
        let c = self.names.iter().position(|n| n == name).unwrap_or_else(|| panic!("no column {name}"));
        self.rows.iter().map(|r| r[c]).collect()
    }

    /// Ticks (rows) where `name` is set.
    fn set(&self, name: &str) -> Vec<usize> {
        self.col(name).iter().enumerate().filter(|(_, &v)| v != 0.0).map(|(k, _)| k).collect()
    }
}

/// S5 with one injected fault of agent 1 at 1 s.
fn s5_with_fault(dir: &Path, kind: &str) -> String {
    let good = std::fs::read_to_string(scenario("s05_two_wmm_bar.toml")).unwrap();
    let body = good.replace("[criteria]", &format!("[[faults]]\nagent = 1\nat = 1.0\nkind = \"{kind}\"\n\n[criteria]"));
    let file = dir.join(format!("s5-{kind}.toml"));
    std::fs::write(&file, body).unwrap();
    file.display().to_string()
}

#[test]
fn a_lone_survivor_halts_with_a_named_fault_in_launch_and_simulate_alike() {
    let _serial = SERIAL.lock();
    let dir = tmp("degradation", "lone");
    let file = s5_with_fault(&dir, "kill");
    let run = dir.join("run");
    let o = cohort(&["launch", &file, "--mode", "lockstep", "--duration", "2", "--record", run.to_str().unwrap()]);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(1), "an unplanned loss of control fails the run: {out}");
    let t = json(&run.join("timing.json"));
    let (dead, survivor) = (&t["agents"][1]["fault"], &t["agents"][0]["fault"]);
    assert_eq!((dead["tick"].as_u64(), dead["cause"].as_str(), dead["injected"].as_bool()), (Some(1000), Some("exited"), Some(true)));
    // The survivor is told at the next tick that its partner is out, and halts at once.
    assert_eq!((survivor["tick"].as_u64(), survivor["cause"].as_str()), (Some(1001), Some("halted")), "{t}");
    assert!(survivor["why"].as_str().unwrap().contains("too few partners"), "{survivor}");
    assert!(out.contains("unplanned: agent 0 faulted at tick 1001: halted: too few partners"), "{out}");
    let c = json(&run.join("criteria.json"));
    let lost = c["criteria"].as_array().unwrap().iter().find(|r| r["name"] == "control_lost").unwrap().clone();
    assert_eq!((lost["measured"].as_f64(), lost["passed"].as_bool()), (Some(998.0), Some(false)), "{lost}");
    assert_eq!(c["agents"][0]["unplanned_safe"].as_u64(), Some(998));
    assert_eq!(c["agents"][1]["unplanned_safe"].as_u64(), Some(0), "the killed agent's safe ticks were planned");
    // The record marks every one of those ticks; simulate gives the same record and verdict.
    let rec = Record::read(&run.join("record.csv"));
    assert_eq!(rec.set("agent0.safe"), (1002..2000).collect::<Vec<_>>());
    let sim = dir.join("sim");
    let s = cohort(&["simulate", &file, "--duration", "2", "--record-every", "1", "--out", sim.to_str().unwrap()]);
    assert_eq!(s.status.code(), Some(1), "{}", text(&s));
    assert!(text(&s).contains("halted: too few partners"), "{}", text(&s));
    assert!(std::fs::read(sim.join("record.csv")).unwrap() == std::fs::read(run.join("record.csv")).unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Real time, S5, 1.5 s: agent 1 killed or frozen at tick 1000. A death is faulted at the first
/// deadline it misses, and the survivor halts for good, named; a frozen agent's command holds
/// for exactly the hold budget (50 ms) and then its robot is made safe, without a fault, and
/// the survivor pauses (it could come back); with `readmit = "latched"` the freeze is a fault.
#[test]
fn realtime_death_faults_at_once_and_a_freeze_holds_for_the_budget_then_goes_safe() {
    let _serial = SERIAL.lock();
    let dir = tmp("degradation", "rt-faults");
    for kind in ["kill", "freeze", "latched"] {
        let mut file = s5_with_fault(&dir, if kind == "kill" { "kill" } else { "freeze" });
        if kind == "latched" {
            let latched = dir.join("s5-latched.toml");
            std::fs::write(&latched, std::fs::read_to_string(&file).unwrap() + "\n[runtime]\nreadmit = \"latched\"\n").unwrap();
            file = latched.display().to_string();
        }
        let mut tested = false;
        for attempt in 0..4 {
            let run = dir.join(format!("{kind}-{attempt}"));
            let o = cohort(&["launch", &file, "--duration", "1.5", "--record", run.to_str().unwrap()]);
            let out = text(&o);
            let t = json(&run.join("timing.json"));
            assert_eq!(t["ticks"].as_u64(), Some(1500), "{kind}: the run goes on to its end: {out}");
            let rec = Record::read(&run.join("record.csv"));
            let fresh = rec.col("agent1.fresh");
            let degraded_before = rec.set("agent1.safe").first().is_some_and(|&k| k < 1000) || (1..1000).any(|k| fresh[k] == 0.0);
            if degraded_before {
                // The machine stalled agent 1 before the fault: not the case under test.
                eprintln!("{kind} attempt {attempt}: agent 1 degraded before the fault; trying again");
                continue;
            }
            let safe = rec.set("agent1.safe");
            let first_safe = *safe.first().unwrap_or_else(|| panic!("{kind}: agent 1 never made safe: {out}"));
            assert_eq!(safe, (first_safe..1500).collect::<Vec<_>>(), "{kind}: safe to the end");
            let fault = &t["agents"][1]["fault"];
            let survivor = &t["agents"][0];
            match kind {
                "kill" => {
                    assert_eq!(fault["cause"].as_str(), Some("exited"), "{t}");
                    let k = fault["tick"].as_u64().unwrap();
                    // The kill goes out with tick 1000: the first answer it misses is to 1000.
                    assert!((1000..=1002).contains(&k), "detected at tick {k}");
                    assert_eq!(fault["injected"].as_bool(), Some(true), "{fault}");
                    assert!(first_safe as u64 <= k + 1, "safe from the next release: {first_safe} vs fault {k}");
                    assert_eq!(survivor["fault"]["cause"].as_str(), Some("halted"), "{t}");
                    assert!(out.contains("halted: too few partners left in"), "{out}");
                }
                "freeze" => {
                    assert!(fault.is_null(), "lateness is not a fault: {fault}");
                    assert_eq!(t["agents"][1]["out_for_lateness"].as_u64(), Some(1), "{t}");
                    // Stopped with tick 1000: its answers to 1000 … 1049 missed and held, the
                    // 51st miss puts it out at the release of 1051.
                    assert_eq!(first_safe, 1051, "held for the budget, then safe");
                    let c = json(&run.join("criteria.json"));
                    assert!(c["agents"][1]["held"].as_u64().unwrap() >= 49, "{}", c["agents"][1]);
                    // Its partner is only out for lateness: the survivor pauses, safe, not faulted.
                    assert!(survivor["fault"].is_null(), "{t}");
                    assert!(survivor["paused"].as_u64().unwrap() >= 400, "{t}");
                    assert!(out.contains("ticks paused (too few partners in)"), "{out}");
                }
                _ => {
                    assert_eq!((fault["cause"].as_str(), fault["injected"].as_bool()), (Some("late"), Some(true)), "{t}");
                    assert_eq!(fault["tick"].as_u64(), Some(1050), "{fault}");
                    assert_eq!(survivor["fault"]["cause"].as_str(), Some("halted"), "{t}");
                }
            }
            tested = true;
            break;
        }
        assert!(tested, "{kind}: the machine stalled agent 1 before its fault in every attempt: nothing was tested");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// S5 and S11 in real time for 30 s with the default settings: whatever this machine does, no
/// robot is ever at zero torque, or holding, without the record, the summary and `timing.json`
/// saying so, and a failing verdict says why.
#[test]
fn thirty_seconds_of_realtime_s5_and_s11_report_every_degraded_tick() {
    let _serial = SERIAL.lock();
    for (file, n) in [("s05_two_wmm_bar.toml", 2usize), ("s11_agent_failure.toml", 4)] {
        let dir = tmp("degradation", &format!("soak-{n}"));
        let o = cohort(&["launch", &scenario(file), "--duration", "30", "--record", dir.to_str().unwrap()]);
        let out = text(&o);
        let t = json(&dir.join("timing.json"));
        let c = json(&dir.join("criteria.json"));
        assert_eq!(t["ticks"].as_u64(), Some(30_000), "{file}: {out}");
        let rec = Record::read(&dir.join("record.csv"));
        assert_eq!(rec.rows.len(), 30_000, "{file}: one row per tick");
        for i in 0..n {
            let a = |s: &str| format!("agent{i}.{s}");
            let (safe, fresh, refused) = (rec.col(&a("safe")), rec.col(&a("fresh")), rec.col(&a("refused")));
            // Held: neither safe nor refused (a refused command held over a miss is refused).
            let held = (1..rec.rows.len()).filter(|&k| safe[k] == 0.0 && fresh[k] == 0.0 && refused[k] == 0.0).count() as u64;
            let d = &c["agents"][i];
            // The record, criteria.json and timing.json count the same ticks.
            assert_eq!(safe.iter().filter(|&&v| v != 0.0).count() as u64, d["safe"].as_u64().unwrap(), "{file} agent {i}");
            assert_eq!(held, d["held"].as_u64().unwrap(), "{file} agent {i}");
            assert_eq!(t["agents"][i]["actuators"], *d, "{file} agent {i}");
            // A command held is a deadline miss (or an answer the plant did not get in time).
            assert!(held <= t["agents"][i]["misses"].as_u64().unwrap() + 5, "{file} agent {i}: {held} held");
            // No unreported zero-torque tick: an all-zero command is the safe state or refused.
            let cmd: Vec<Vec<f64>> = (0..4).map(|k| rec.col(&a(&format!("command[{k}]")))).collect();
            for k in 1..rec.rows.len() {
                if cmd.iter().all(|c| c[k] == 0.0) {
                    assert!(safe[k] != 0.0 || refused[k] != 0.0, "{file}: agent {i} at zero torque at tick {k}, unreported");
                }
            }
            if d["held"].as_u64().unwrap() + d["safe"].as_u64().unwrap() > 0 {
                assert!(out.contains(&format!("agent {i}: ")), "{file}: agent {i}'s degraded ticks not in the summary: {out}");
            }
        }
        if o.status.code() != Some(0) {
            let says_why = out.lines().any(|l| l.ends_with(" FAIL") || l.starts_with("unplanned:") || l.starts_with("DIVERGED"));
            assert!(says_why, "{file}: a failing verdict must say why: {out}");
        }
        eprintln!(
            "{file}: exit {:?}; {}",
            o.status.code(),
            out.lines().filter(|l| l.starts_with("agent ") && l.contains("held")).collect::<Vec<_>>().join("; ")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn a_diverging_run_is_flagged_as_diverged() {
    let _serial = SERIAL.lock();
    let dir = tmp("degradation", "diverged");
    // S5 at a tenth of a second per period: the sampled loop is unstable.
    let o =
        cohort(&["launch", &scenario("s05_two_wmm_bar.toml"), "--mode", "lockstep", "--period", "0.1", "--record", dir.to_str().unwrap()]);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(out.contains("DIVERGED at tick"), "{out}");
    let c = json(&dir.join("criteria.json"));
    assert!(c["diverged"]["value"].as_f64().unwrap().abs() > 1e3, "{c}");
    assert_eq!(json(&dir.join("timing.json"))["diverged"], c["diverged"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn hold_policy_bounds_name_the_flag_or_the_field() {
    let dir = tmp("degradation", "bounds");
    let o = cohort(&["launch", &scenario("s05_two_wmm_bar.toml"), "--hold-limit=-1", "--record", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("--hold-limit: must be between 0 and 10 s, got -1"), "{}", text(&o));
    let good = std::fs::read_to_string(scenario("s05_two_wmm_bar.toml")).unwrap();
    let file = dir.join("s.toml");
    std::fs::write(&file, format!("{good}\n[runtime]\nhold_limit = 20.0\n")).unwrap();
    let o = cohort(&["check", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let line = good.lines().count() + 3;
    assert!(text(&o).contains(&format!("{}:{line}: field `runtime.hold_limit`", file.display())), "{}", text(&o));
    std::fs::remove_dir_all(&dir).unwrap();
}
