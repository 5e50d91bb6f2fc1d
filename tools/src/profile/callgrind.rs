//! Where a lock-step tick's instructions go, from `valgrind --tool=callgrind` (instruction
//! counts do not depend on how noisy the machine is). Two runs of different length are
//! profiled and subtracted, so start-up cancels, and each process's after-loop work (record,
//! figures) is taken off; the loop is then split by the inclusive cost of the functions it
//! calls: physics, controller, record and criteria, iceoryx2, the rest.

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// Inclusive instruction counts per function name, as `callgrind_annotate --inclusive=yes`
/// lists them. Only each function's own line (the one naming its object file) is kept: the
/// others split the same cost by the source file inlined code came from.
pub fn parse_inclusive(text: &str) -> BTreeMap<String, u64> {
    let mut m = BTreeMap::new();
    for line in text.lines() {
        let t = line.trim_start();
        let Some((count, rest)) = t.split_once(' ') else { continue };
        let Ok(n) = count.replace(',', "").parse::<u64>() else { continue };
        let Some(rest) = rest.trim_start().strip_prefix('(').and_then(|r| r.split_once(')')).map(|(_, r)| r.trim()) else { continue };
        if rest == TOTAL {
            m.insert(TOTAL.to_string(), n);
            continue;
        }
        // `file:function [object]`
        let Some((body, _object)) = rest.rsplit_once(" [") else { continue };
        let Some(i) = body
            .char_indices()
            .find(|&(i, c)| c == ':' && !body[i + 1..].starts_with(':') && (i == 0 || &body[i - 1..i] != ":"))
            .map(|(i, _)| i)
        else {
            continue;
        };
        *m.entry(body[i + 1..].to_string()).or_insert(0) += n;
    }
    m
}

/// The total of every function whose name starts with one of `names`.
fn sum(m: &BTreeMap<String, u64>, names: &[&str]) -> u64 {
    m.iter().filter(|(k, _)| names.iter().any(|n| k.starts_with(n))).map(|(_, v)| *v).sum()
}

/// iceoryx2's own entry points (never inlined into our code, unlike our thin wrappers).
const IPC: [&str; 7] = [
    "iceoryx2::port::listener::Listener<Service>::timed_wait",
    "iceoryx2::port::listener::Listener<Service>::blocking_wait",
    "iceoryx2::port::listener::Listener<Service>::try_wait",
    "iceoryx2::port::subscriber::Subscriber<Service,Payload,UserHeader>::receive",
    "iceoryx2::port::publisher::Publisher<Service,Payload,UserHeader>::loan_uninit",
    "iceoryx2::sample_mut::SampleMut<Service,Payload,UserHeader>::send",
    "iceoryx2::port::notifier::Notifier<Service>::__internal_notify",
];

/// Work each process does after its loop, in proportion to the ticks run (the record, the
/// figures, the summary): taken off, so that only the loop remains.
fn after_loop(role: &str) -> &'static [&'static str] {
    match role {
        "scheduler" => &["cohort_record::read_mcap", "cohort::figures::write_figures", "cohort::launch::summary::report"],
        "plant" => &["cohort::roles::plant::write_outputs"],
        _ => &[],
    }
}

/// One process's loop, split into parts; `parts` sums to at most `loop_total`.
#[derive(Debug, Clone, Serialize)]
pub struct RoleCost {
    pub role: String,
    pub loop_total: u64,
    pub parts: Vec<(String, u64)>,
}

/// The loop costs of one process: its whole-run total less the after-loop work (subtract two
/// runs of different length for the cost per tick, so that start-up cancels).
pub fn role_cost(role: &str, m: &BTreeMap<String, u64>) -> RoleCost {
    let total = m.get(TOTAL).copied().unwrap_or(0).saturating_sub(sum(m, after_loop(role)));
    let mut parts = match role {
        "scheduler" => vec![],
        "plant" => vec![
            (
                "physics (step, sensing)".to_string(),
                sum(m, &["cohort_plant::hosted::model::PlantModel::step", "cohort_plant::hosted::model::PlantModel::sense"]),
            ),
            (
                "record and criteria".to_string(),
                sum(m, &["<cohort_scenario::recorder::Recorder as", "<cohort_scenario::criteria::Metrics as"]),
            ),
        ],
        _ => vec![("controller".to_string(), sum(m, &["cohort_agents::interface::Agent::tick"]))],
    };
    parts.push(("iceoryx2 (send, receive, wait)".to_string(), sum(m, &IPC)));
    RoleCost { role: role.to_string(), loop_total: total, parts }
}

const TOTAL: &str = "PROGRAM TOTALS";

/// Per-tick difference of two profiles of the same role (`long` ran `ticks` more ticks).
pub fn per_tick(short: &RoleCost, long: &RoleCost, ticks: u64) -> RoleCost {
    let d = |a: u64, b: u64| b.saturating_sub(a) / ticks.max(1);
    let parts = short.parts.iter().zip(&long.parts).map(|((n, a), (_, b))| (n.clone(), d(*a, *b))).collect();
    RoleCost { role: short.role.clone(), loop_total: d(short.loop_total, long.loop_total), parts }
}

/// The role of a profile file, from the command line callgrind recorded in it.
pub fn role_of(file: &Path) -> Option<String> {
    let text = std::fs::read_to_string(file).ok()?;
    let cmd = text.lines().find_map(|l| l.strip_prefix("cmd:"))?;
    let words: Vec<&str> = cmd.split_whitespace().collect();
    match words.get(1..3)? {
        ["launch", _] => Some("scheduler".into()),
        ["role", "plant"] => Some("plant".into()),
        ["role", "agent"] => words.iter().position(|w| *w == "--index").and_then(|i| words.get(i + 1)).map(|i| format!("agent {i}")),
        _ => None,
    }
}

/// Profiles in `dir`, each annotated, by role.
pub fn read_dir(dir: &Path) -> Result<BTreeMap<String, RoleCost>, String> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?.flatten() {
        let Some(role) = role_of(&e.path()) else { continue };
        // Run away from the sources: where it finds them, callgrind_annotate splits a
        // function's inclusive cost over the files it was inlined from.
        let o = Command::new("callgrind_annotate")
            .args(["--inclusive=yes", "--threshold=100", "--auto=no"])
            .arg(e.path())
            .current_dir("/")
            .output()
            .map_err(|e| format!("callgrind_annotate: {e}"))?;
        let m = parse_inclusive(&String::from_utf8_lossy(&o.stdout));
        out.insert(role.clone(), role_cost(&role, &m));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inclusive_lines_parse_and_split_lines_are_ignored() {
        let text = "--------------------------------------------------------------------------------
1,400,000,000 (100.0%)  PROGRAM TOTALS
--------------------------------------------------------------------------------
1,334,460,897 (99.94%)  /w/src/roles/plant.rs:cohort::roles::plant::run [/w/cohort]
1,067,571,115 (79.95%)  /w/src/roles/plant.rs:cohort::roles::plant::write_outputs [/w/cohort]
  549,537,891 (41.16%)  /rustc/x/library/alloc/src/vec/spec_from_iter.rs:cohort::roles::plant::run
  174,153,946 (13.04%)  /w/plant/src/hosted/model.rs:cohort_plant::hosted::model::PlantModel::step [/w/cohort]
   17,665,185 ( 1.32%)  /x/iceoryx2-0.10.0/src/port/subscriber.rs:iceoryx2::port::subscriber::Subscriber<Service,Payload,UserHeader>::receive [/w/cohort]
    7,810,615 ( 0.58%)  /x/iceoryx2-0.10.0/src/port/notifier.rs:iceoryx2::port::notifier::Notifier<Service>::__internal_notify [/w/cohort]
   10,000,000 ( 0.58%)  ???:__libc_sendto [/usr/lib/libc.so.6]
";
        let m = parse_inclusive(text);
        assert_eq!(m["cohort::roles::plant::run"], 1_334_460_897);
        assert_eq!(m["__libc_sendto"], 10_000_000);
        let c = role_cost("plant", &m);
        assert_eq!(c.loop_total, 1_400_000_000 - 1_067_571_115);
        assert_eq!(c.parts[0].1, 174_153_946);
        assert_eq!(c.parts[2].1, 17_665_185 + 7_810_615);
        let long = RoleCost {
            role: "plant".into(),
            loop_total: c.loop_total + 3000,
            parts: c.parts.iter().map(|(n, v)| (n.clone(), v + 1000)).collect(),
        };
        let t = per_tick(&c, &long, 1000);
        assert_eq!((t.loop_total, t.parts[0].1), (3, 1));
    }
}
