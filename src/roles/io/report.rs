//! What the IO process leaves behind: `io.json` (every counter, each drive's end state, the
//! pose input's tally) and `io_agent<i>.csv` (the readings it published, tick by tick), and
//! the warnings of what went wrong.

use super::{Row, Served, MAX_RECORD_TICKS};
use cohort_io::robot::RobotCodec;
use cohort_io::station::{fault_names, Station};
use std::fmt::Write as _;
use std::io::Write;

fn drive_end_words(d: &cohort_io::station::DriveEnd) -> String {
    use cohort_io::cia402::{nmt_state_name, power_state_name};
    format!(
        "node {} was left in {} / NMT {} (the orderly end did not finish)",
        d.node,
        d.power.map_or("an unknown power state", power_state_name),
        d.nmt.map_or("unknown", nmt_state_name)
    )
}

/// How one drive was left: after the orderly end, switch on disabled and pre-operational.
fn drive_end_json(d: &cohort_io::station::DriveEnd) -> serde_json::Value {
    use cohort_io::cia402::{nmt_state_name, power_state_name};
    serde_json::json!({
        "node": d.node,
        "power": d.power.map(power_state_name),
        "nmt": d.nmt.map(nmt_state_name),
        "phase": d.phase.to_string(),
        "watches_master": d.watches_master,
        "consumer_off": d.consumer_off,
        "rpdos_saturated": d.rpdos_saturated,
    })
}

/// `late`: ticks the plant's state came late for (HIL), ticks skipped after a stall, and the
/// periods the IO process ran on its own while no tick came: bridged (all, and those past the
/// drives' watch time, quick-stopped), and after the run's last tick.
pub(super) fn write_report(
    args: &crate::roles::RoleArgs,
    stations: &[Station],
    served: &[Served],
    late: (u64, u64, [u64; 3]),
) -> Result<(), String> {
    let (plant_late, skipped, [bridged, bridged_stopped, after_last]) = late;
    let mut agents = Vec::new();
    for s in served {
        let st = &stations[s.bus];
        let c = st.counters(s.slot);
        let path = args.out.join(format!("io_agent{}.csv", s.agent));
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?);
        // A WMM's rows say whether this tick's base pose came from the pose input.
        let pose_column = if s.pose.is_some() { ",pose_fresh" } else { "" };
        let _ = writeln!(
            f,
            "tick,{},{},drives_fresh,force_fresh,faults{pose_column}",
            sensing_columns(&s.codec).join(","),
            torque_columns(&s.codec).join(",")
        );
        let (width, joints) = (sensing_columns(&s.codec).len(), s.codec.joints());
        for row in &s.record {
            let Row { tick, sensed, sample: x, torques, pose_fresh } = row;
            let mut line = tick.to_string();
            for v in sensed[..width].iter().chain(&torques[..joints]) {
                let _ = write!(line, ",{v}");
            }
            let _ = write!(line, ",{},{},{}", u8::from(x.drives_fresh), u8::from(x.force_fresh), x.faults);
            if s.pose.is_some() {
                let _ = write!(line, ",{}", u8::from(*pose_fresh));
            }
            let _ = writeln!(f, "{line}");
        }
        for (k, e) in &s.events {
            if e.is_routine() {
                log::info!("io: agent {}: tick {k}: {e}", s.agent);
            } else {
                log::warn!("io: agent {}: tick {k}: {e}", s.agent);
            }
        }
        for d in st.drive_states(s.slot) {
            let left_defined = d.power == Some(cohort_io::cia402::PowerState::SwitchOnDisabled)
                && d.nmt == Some(cohort_io::cia402::cob::NmtState::PreOperational);
            if !left_defined && !matches!(d.phase, cohort_io::cia402::NodePhase::Failed(_)) {
                log::warn!("io: agent {}: {}", s.agent, drive_end_words(&d));
            }
            if d.consumer_off == Some(false) {
                log::warn!(
                    "io: agent {}: node {} did not acknowledge 0x1016:01 = 0: it may still watch the master's heartbeat",
                    s.agent,
                    d.node
                );
            }
        }
        if s.events_dropped > 0 {
            log::warn!("io: agent {}: {} more device events not kept", s.agent, s.events_dropped);
        }
        if s.record.len() == s.record.capacity() && s.record.capacity() == MAX_RECORD_TICKS {
            log::warn!("io: agent {}: io_agent{}.csv keeps the first {MAX_RECORD_TICKS} ticks only", s.agent, s.agent);
        }
        if s.faults_seen != 0 {
            log::warn!(
                "io: agent {}: device faults {:?} (first at tick {:?}); its drives were quick-stopped",
                s.agent,
                fault_names(s.faults_seen),
                s.first_fault.map(|f| f.0)
            );
        }
        agents.push(serde_json::json!({
            "agent": s.agent,
            "periods": c.periods,
            "late_answers": c.late_answers,
            "ticks_drives_not_enabled": s.not_enabled_in,
            "ticks_held_safe": s.ticks_held_safe,
            "commands_unusable": s.commands_unusable,
            "rpdos_saturated": st.drive_states(s.slot).iter().map(|d| d.rpdos_saturated).sum::<u64>(),
            "force_missing": c.force_missing,
            "faults": fault_names(s.faults_seen),
            "first_fault_tick": s.first_fault.map(|f| f.0),
            "events": s.events.iter().map(|(k, e)| format!("tick {k}: {e}")).collect::<Vec<_>>(),
            "events_dropped": s.events_dropped,
            "drives_at_end": st.drive_states(s.slot).iter().map(drive_end_json).collect::<Vec<_>>(),
            "force_sensor": st.has_force(s.slot),
            "bus": s.bus,
            "shares_bus_with": served.iter().filter(|o| o.bus == s.bus && o.agent != s.agent).map(|o| o.agent).collect::<Vec<_>>(),
            "robot": match s.codec { RobotCodec::Arm { .. } => "arm", RobotCodec::Wmm { .. } => "wmm" },
            "pose_input": s.pose.as_ref().map(super::pose::BasePose::json),
            "can": {"frames_sent": c.can.frames_sent, "frames_received": c.can.frames_received, "packets_sent": c.can.packets_sent, "packets_received": c.can.packets_received, "malformed": c.can.malformed, "foreign": c.can.foreign, "seq_gaps": c.can.seq_gaps, "send_errors": c.can.send_errors, "recv_errors": c.can.recv_errors, "dropped": c.can.dropped},
            "master": {"steps": c.master.steps, "syncs": c.master.syncs_sent, "rpdos": c.master.rpdos_sent, "tpdos": c.master.tpdos_received, "heartbeats": c.master.heartbeats_received, "emcys": c.master.emcys_received, "sdo_requests": c.master.sdo_requests, "malformed": c.master.malformed, "unexpected": c.master.unexpected, "tpdos_after_end": c.master.tpdos_after_end, "foreign": c.master.foreign, "events_dropped": c.master.events_dropped, "fault_reactions": c.master.fault_reactions},
            "netft": {"datagrams": c.netft.datagrams, "received": c.netft.received, "lost": c.netft.lost, "duplicate": c.netft.duplicate, "out_of_order": c.netft.out_of_order, "resyncs": c.netft.resyncs, "warnings": c.netft.warnings, "faults": c.netft.faults, "malformed": c.netft.malformed, "foreign": c.netft.foreign, "socket_errors": c.netft.socket_errors, "send_errors": c.netft.send_errors, "starts_sent": c.netft.starts_sent},
        }));
    }
    // The bus-wide counters once per bus (each agent's `can` and `master` are its bus's).
    let buses: Vec<serde_json::Value> = stations
        .iter()
        .enumerate()
        .map(|(b, st)| {
            let c = st.counters(0);
            // What this bus's cyclic traffic would load a classic CAN bus with, worst case.
            let bits = cohort_io::cia402::pdo::cyclic_bits_per_period(st.drives());
            serde_json::json!({
                "bus": b,
                "drives": st.drives(),
                "cyclic_bits_per_period": bits,
                "load_of_1_mbit": bits as f64 / (args.scenario.spec.period * 1e6),
                "agents": served.iter().filter(|s| s.bus == b).map(|s| s.agent).collect::<Vec<_>>(),
                "can": {"frames_sent": c.can.frames_sent, "frames_received": c.can.frames_received, "malformed": c.can.malformed, "send_errors": c.can.send_errors, "recv_errors": c.can.recv_errors},
                "master": {"syncs": c.master.syncs_sent, "rpdos": c.master.rpdos_sent, "tpdos": c.master.tpdos_received, "emcys": c.master.emcys_received, "malformed": c.master.malformed, "fault_reactions": c.master.fault_reactions},
            })
        })
        .collect();
    let report = serde_json::json!({"mode": format!("{:?}", args.io).to_lowercase(), "buses": buses, "plant_late": plant_late, "ticks_skipped": skipped, "periods_bridged": bridged, "periods_bridged_stopped": bridged_stopped, "periods_after_last_tick": after_last, "agents": agents});
    let path = args.out.join("io.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report).unwrap_or_default()).map_err(|e| format!("{}: {e}", path.display()))
}

/// The columns of the sensing in `io_agent<i>.csv`: the robot kind's message layout.
fn sensing_columns(codec: &RobotCodec) -> &'static [&'static str] {
    match codec {
        RobotCodec::Arm { .. } => &["q1", "q2", "qd1", "qd2", "fx", "fy"],
        RobotCodec::Wmm { .. } => &[
            "x", "y", "phi", "theta_r", "theta_l", "theta_1", "theta_2", "dtheta_r", "dtheta_l", "dtheta_1", "dtheta_2", "fx", "fy",
            "fx_link2", "fy_link2",
        ],
    }
}

/// The torque columns, one per drive in joint order.
fn torque_columns(codec: &RobotCodec) -> &'static [&'static str] {
    match codec {
        RobotCodec::Arm { .. } => &["tau1", "tau2"],
        RobotCodec::Wmm { .. } => &["tau_r", "tau_l", "tau_1", "tau_2"],
    }
}
