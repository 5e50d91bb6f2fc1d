//! The IO process's part of a run's summary: per robot, its devices' counters, how its drives
//! were left, where its base pose came from, and (hardware in the loop) how far that pose was
//! from the model's and the master's contract as the drives' sockets saw it.

use super::summary::run_json;
use cohort_runtime::scheduler::Mode;
use std::path::Path;

/// One line per robot the IO process served (from its `io.json`), if it ran.
pub(super) fn io_summary(out: &Path, mode: Mode) {
    let Some(io) = run_json(out, "io.json") else {
        return;
    };
    println!();
    if let Some(n) = io["ticks_skipped"].as_u64().filter(|&n| n > 0) {
        println!("io: {n} ticks skipped after a stall (only the newest tick is served to real drives)");
    }
    if let Some(n) = io["periods_bridged"].as_u64().filter(|&n| n > 0) {
        let stopped = io["periods_bridged_stopped"].as_u64().unwrap_or(0);
        println!(
            "io: {n} periods with no tick bridged by the IO process (SYNC and heartbeat went on with the held torques{})",
            if stopped > 0 {
                format!("; {stopped} of them past the drives' watch time, with the robots quick-stopped")
            } else {
                String::new()
            }
        );
    }
    // A real CAN bus has a bitrate: what the cyclic traffic needs of a 1 Mbit/s one.
    if io["mode"] == "hardware" {
        for b in io["buses"].as_array().cloned().unwrap_or_default() {
            let load = b["load_of_1_mbit"].as_f64().unwrap_or(0.0);
            if load > 0.8 {
                println!(
                    "io bus {}: {} drives need up to {} bits a period: {:.0} % of a 1 Mbit/s CAN bus at this period{}",
                    b["bus"],
                    b["drives"],
                    b["cyclic_bits_per_period"],
                    load * 100.0,
                    if load > 1.0 { " — more than it carries (docs/hardware.md, Bus load)" } else { "" }
                );
            }
        }
    }
    for a in io["agents"].as_array().cloned().unwrap_or_default() {
        let faults: Vec<String> =
            a["faults"].as_array().cloned().unwrap_or_default().iter().filter_map(|f| f.as_str().map(String::from)).collect();
        println!(
            "io agent {}: {} periods, {} with late drive answers, {} with its drives not enabled while in control (zero torque), {} without a new force record; CAN malformed {}, Net F/T lost {} malformed {}; device faults: {}",
            a["agent"],
            a["periods"],
            a["late_answers"],
            a["ticks_drives_not_enabled"],
            a["force_missing"],
            a["can"]["malformed"],
            a["netft"]["lost"],
            a["netft"]["malformed"],
            if faults.is_empty() { "none".to_string() } else { format!("{} (first at tick {})", faults.join(", "), a["first_fault_tick"]) }
        );
        // States a robot was in besides control: held safe, commands not applicable, torque at
        // its limit.
        let count = |k: &str| a[k].as_u64().unwrap_or(0);
        let mut held = Vec::new();
        if count("ticks_held_safe") > 0 {
            held.push(format!("held safe (quick stop) {} ticks", count("ticks_held_safe")));
        }
        if count("commands_unusable") > 0 {
            held.push(format!("{} commands not applicable (zero torque held)", count("commands_unusable")));
        }
        if count("rpdos_saturated") > 0 {
            held.push(format!("{} drive commands saturated at the torque limit", count("rpdos_saturated")));
        }
        if !held.is_empty() {
            println!("io agent {}: {}", a["agent"], held.join("; "));
        }
        if a["force_sensor"] == false {
            println!("io agent {}: no wrist force sensor configured ([agents.io.netft]): the force it publishes is zero", a["agent"]);
        }
        if let Some(others) = a["shares_bus_with"].as_array().filter(|o| !o.is_empty()) {
            let names: Vec<String> = others.iter().map(|o| format!("agent {o}")).collect();
            println!("io agent {}: its drives share bus {} with {} (one master, one SYNC)", a["agent"], a["bus"], names.join(", "));
        }
        // How each drive was left: the orderly end brings it to switch on disabled and NMT
        // pre-operational; anything else is said.
        let ends = a["drives_at_end"].as_array().cloned().unwrap_or_default();
        let words: Vec<String> = ends
            .iter()
            .map(|d| {
                format!("node {} {} / {}", d["node"], d["power"].as_str().unwrap_or("unknown"), d["nmt"].as_str().unwrap_or("unknown"))
            })
            .collect();
        let orderly = ends.iter().all(|d| d["power"] == "switch on disabled" && d["nmt"] == "pre-operational");
        if !ends.is_empty() {
            println!(
                "io agent {}: drives at the end: {}{}",
                a["agent"],
                words.join(", "),
                if orderly { "" } else { " (NOT the orderly end)" }
            );
        }
    }
    pose_summary(&io, run_json(out, "devices_sim.json").as_ref());
    if mode == Mode::Realtime {
        wire_summary(out);
    }
}

/// Where each WMM's base pose came from (odometry alone, or re-anchored on a pose input, and
/// for how long it ran on odometry alone), and in hardware in the loop how far it was from
/// the model's true pose.
fn pose_summary(io: &serde_json::Value, sim: Option<&serde_json::Value>) {
    for a in io["agents"].as_array().cloned().unwrap_or_default() {
        if a["robot"] != "wmm" {
            continue;
        }
        let p = &a["pose_input"];
        if p.is_object() {
            println!(
                "io agent {}: base pose from wheel odometry re-anchored on {} poses from {} (odometry off by at most {:.4} mm, {:.4} mrad); the pose input fell silent {} time{}, {} ticks on odometry alone",
                a["agent"],
                p["received"],
                p["address"].as_str().unwrap_or("?"),
                p["odometry_off_max_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
                p["odometry_off_max_rad"].as_f64().unwrap_or(f64::NAN) * 1e3,
                p["silences"],
                if p["silences"] == 1 { "" } else { "s" },
                p["ticks_on_odometry_alone"],
            );
            if p["foreign"].as_u64().unwrap_or(0) > 0 || p["malformed"].as_u64().unwrap_or(0) > 0 {
                println!(
                    "io agent {}: the pose input dropped {} datagrams from other senders than its source and {} malformed ones",
                    a["agent"], p["foreign"], p["malformed"]
                );
            }
        } else {
            println!("io agent {}: base pose from wheel odometry alone (no pose input)", a["agent"]);
        }
        let truth = sim.and_then(|s| s["robots"].as_array().and_then(|r| r.iter().find(|r| r["agent"] == a["agent"]).cloned()));
        if let Some(b) = truth.as_ref().map(|r| &r["base_pose"]).filter(|b| b.is_object()) {
            println!(
                "io agent {}: base pose against the model's: at most {:.4} mm and {:.4} mrad off, {:.4} mm at the end",
                a["agent"],
                b["error_max_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
                b["heading_error_max_rad"].as_f64().unwrap_or(f64::NAN) * 1e3,
                b["error_end_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
            );
        }
    }
}

/// Hardware in the loop, real time: the master's contract as the simulated drives received it
/// (kernel receive times on their socket, from the first NMT start to the end), from
/// `devices_sim.json`. (In lock-step, ticks are not wall time: gaps say nothing there.)
fn wire_summary(out: &Path) {
    let Some(sim) = run_json(out, "devices_sim.json") else {
        return;
    };
    for r in sim["robots"].as_array().cloned().unwrap_or_default() {
        let w = &r["wire"];
        let (Some(sync), Some(hb)) = (w["sync_gap_max_ms"].as_f64(), w["heartbeat_gap_max_ms"].as_f64()) else { continue };
        println!(
            "io agent {}: on the wire (drives' kernel timestamps, start to end{}): longest gap without SYNC {sync:.1} ms, without the master's heartbeat {hb:.1} ms",
            r["agent"],
            if w["ended"] == true { "" } else { "; the end never reached the drives" }
        );
    }
}
