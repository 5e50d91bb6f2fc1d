//! The report's section on the hold policy at work: ticks held and made safe in real-time runs
//! of the shipped cases, against cyclictest's late wake-ups measured beside them
//! (`cohort bench hold`).

use super::sections::row;
use super::Inputs;
use serde_json::Value;

fn per_10k(v: &Value) -> String {
    v.as_f64().map_or("–".into(), |x| format!("{x:.2}"))
}

pub fn hold(inp: &Inputs) -> String {
    let mut s = String::from(
        "## The hold policy at work (`cohort bench hold`)\n\nEach shipped case below ran in real time with the default policy (a late command holds for the 50 ms hold budget, then the robot is made safe), with cyclictest running beside it at the same period and priority for the same time. Per 10 000 ticks (or wake-ups):\n\n",
    );
    if inp.hold.is_empty() {
        return s + "Not measured in this run.\n\n";
    }
    s += "| case | agent | misses | ticks held | ticks safe | out past the budget |\n|---|---:|---:|---:|---:|---:|\n";
    for h in &inp.hold {
        let id = h["scenario"].as_str().unwrap_or("?");
        let rows = h["agents"].as_array().cloned().unwrap_or_default();
        let agents = rows.iter().filter_map(|r| r["agent"].as_u64()).max().map_or(0, |m| m + 1);
        for a in 0..agents {
            let get = |what: &str| {
                rows.iter()
                    .find(|r| r["agent"] == a && r["what"] == what)
                    .map_or("–".into(), |r| format!("{} ({})", r["count"], per_10k(&r["per_10k"])))
            };
            s += &row(&[
                format!("{id}, {} ticks", h["ticks"]),
                a.to_string(),
                get("misses"),
                get("ticks held"),
                get("ticks safe"),
                get("out past the hold budget"),
            ]);
        }
    }
    s += "\n| case | cyclictest wake-ups | later than 1 period | later than the hold budget | max |\n|---|---:|---:|---:|---:|\n";
    for h in &inp.hold {
        let c = &h["cyclictest"];
        if c.is_null() {
            s += &row(&[h["scenario"].as_str().unwrap_or("?").to_string(), "not run".into(), "–".into(), "–".into(), "–".into()]);
            continue;
        }
        s += &row(&[
            h["scenario"].as_str().unwrap_or("?").to_string(),
            c["wakeups"].to_string(),
            c["later_than_period"].to_string(),
            c["later_than_hold_budget"].to_string(),
            format!("{} µs", super::us(&c["summary_ns"]["max"])),
        ]);
    }
    s += "\nA safe tick that the scenario planned (S11's killed agent) is counted with the others; the summary of each run (`unplanned_safe`, `control_lost`) separates them. Where cyclictest saw no wake-up later than the hold budget, no robot should have been made safe for lateness: a tick held is a stall of one process, a tick safe one of more than 50 ms.\n\n";
    s
}
