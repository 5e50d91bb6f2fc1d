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
        "## The hold policy at work (`cohort bench hold`)\n\nEach shipped case below ran in real time with its own policy (a late command holds for the hold budget, then the robot is made safe), with cyclictest running beside it at the same period and priority for the same time. Counts, and per 10 000 ticks (or wake-ups) in brackets:\n\n",
    );
    if inp.hold.is_empty() {
        return s + "Not measured in this run.\n\n";
    }
    s += "| case | agent | misses | ticks held | ticks safe, unplanned | times out past the budget |\n|---|---:|---:|---:|---:|---:|\n";
    for h in &inp.hold {
        let id = h["scenario"].as_str().unwrap_or("?");
        let rows = h["agents"].as_array().cloned().unwrap_or_default();
        let agents = rows.iter().filter_map(|r| r["agent"].as_u64()).max().map_or(0, |m| m + 1);
        for a in 0..agents {
            let get = |what: &str| {
                let what = if what == "ticks safe" { "ticks safe, unplanned" } else { what };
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
    s += "\n| case | hold budget | cyclictest wake-ups | later than 1 period | later than the hold budget | max |\n|---|---:|---:|---:|---:|---:|\n";
    for h in &inp.hold {
        let c = &h["cyclictest"];
        let budget = format!("{:.0} ms", h["hold_ticks"].as_f64().unwrap_or(f64::NAN) * h["period_s"].as_f64().unwrap_or(f64::NAN) * 1e3);
        if c.is_null() {
            s += &row(&[h["scenario"].as_str().unwrap_or("?").to_string(), budget, "not run".into(), "–".into(), "–".into(), "–".into()]);
            continue;
        }
        s += &row(&[
            h["scenario"].as_str().unwrap_or("?").to_string(),
            budget,
            c["wakeups"].to_string(),
            c["later_than_period"].to_string(),
            c["later_than_hold_budget"].to_string(),
            format!("{} µs", super::us(&c["summary_ns"]["max"])),
        ]);
    }
    s += "\nSafe ticks the scenario planned (S11's killed agent) are left out. A tick held is a stall of one process shorter than the budget; a time out past the budget, a stall longer than it — of the kind cyclictest counts in its last column.\n\n";
    s
}
