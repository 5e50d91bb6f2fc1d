//! The IO process: for the robots it serves it takes the plant's place towards the agents.
//! Each tick it sends the held torque commands to the drives (SYNC + RPDOs), waits for their
//! answers and the newest force record, and publishes the same sensor message the plant
//! would. In hardware-in-the-loop runs it first waits for the plant to have put the tick's
//! state into the simulated devices. Device faults quick-stop the robot's drives at once
//! and travel to its agent as flags.

use super::devices::station_config;
use cohort_io::cia402::MasterEvent;
use cohort_io::station::{fault_names, ArmSample, ArmStation};
use cohort_msgs::{pack_sensing, CommandMsg, PlantMsg, SensorMsg, TickMsg};
use cohort_plant::hosted::CommandKind;
use cohort_plant::hosted::Sensing;
use cohort_plant::sensors::ArmObservation;
use cohort_runtime::clock::now_ns;
use cohort_runtime::ipc::{names, Inlet, Outlet, RunIpc};
use cohort_runtime::tick::{AgentSet, Applied, Intake};
use cohort_scenario::IoMode;
use nalgebra::Vector2;
use std::io::Write;
use std::time::{Duration, Instant};

/// Lock-step waits for devices and the plant are bounded by this, not by the period.
use cohort_runtime::timeouts::LOCKSTEP_DEVICE_WAIT;

/// One served robot.
struct Served {
    agent: usize,
    station: ArmStation,
    out: Outlet<SensorMsg>,
    held: Option<[f64; 2]>,
    /// The drives may be enabled: `false` while the agent is held in its safe state.
    enabled: bool,
    fresh: Option<CommandMsg>,
    first_fault: Option<(u64, u32)>,
    /// Ticks its agent was in control but the drives were not enabled (coming back from a
    /// stop, or stopped by a device fault): zero torque, whatever the command.
    not_enabled_in: u64,
    faults_seen: u32,
    /// Per tick: q, qd, force, torque sent, fault flags (preallocated; written at the end).
    record: Vec<(u64, ArmSample, [f64; 2])>,
    /// The master's events (EMCY, faults, state changes) with their tick, the first few.
    events: Vec<(u64, MasterEvent)>,
    events_dropped: u64,
}

/// Ticks of `io_agent<i>.csv` kept at most (10 minutes at 1 kHz, about 50 MB).
const MAX_RECORD_TICKS: usize = 600_000;
/// Master events kept per robot.
const MAX_EVENTS_KEPT: usize = 256;

pub fn run(args: &super::RoleArgs) -> Result<(), String> {
    let scenario = &args.scenario;
    let period = Duration::from_secs_f64(scenario.spec.period);
    let n = scenario.spec.agents.len();
    let plan = args.devices.as_ref().ok_or("an IO process without a device plan")?;
    let specs = scenario.io_plan(args.io);
    let hil = args.io == IoMode::Hil;
    let ipc = RunIpc::new(&args.prefix, n)?;
    let node = ipc.node("io")?;
    let ticks: Inlet<TickMsg> = ipc.inlet(&node, names::TICK)?;
    let commands: Inlet<CommandMsg> = ipc.inlet(&node, names::COMMAND)?;
    let plant: Option<Inlet<PlantMsg>> = if hil { Some(ipc.inlet(&node, names::PLANT)?) } else { None };
    let ready = ipc.notifier(&node, names::READY)?;
    let capacity = (args.ticks as usize + 2).min(MAX_RECORD_TICKS);
    // Everything that can stall — shared memory, memory locking, the real-time priority,
    // sockets, preallocation — happens before any drive leaves pre-operational: from the
    // first NMT start on, SYNC and the master heartbeat must never pause.
    let mut served = Vec::new();
    let mut startup = Duration::ZERO;
    for e in &plan.agents {
        let spec = specs.get(e.agent).cloned().flatten().ok_or_else(|| format!("agent {} has no devices", e.agent))?;
        let cfg = station_config(&spec, e, args.lockstep)?;
        let station = ArmStation::open(&cfg).map_err(|why| format!("agent {}: {why}", e.agent))?;
        startup = startup.max(Duration::from_secs_f64(spec.startup_timeout));
        served.push(Served {
            agent: e.agent,
            station,
            out: ipc.outlet(&node, &names::sensor(e.agent))?,
            held: None,
            enabled: true,
            fresh: None,
            first_fault: None,
            not_enabled_in: 0,
            faults_seen: 0,
            record: Vec::with_capacity(capacity),
            events: Vec::with_capacity(MAX_EVENTS_KEPT),
            events_dropped: 0,
        });
    }
    let report = cohort_runtime::realtime::apply(&args.realtime);
    for r in report.refusals() {
        log::warn!("io: {r}; carrying on");
    }
    // Every robot comes up together: no robot's drives wait out another's start-up.
    // A failure ends every robot's drives that did come up, in order, before it is reported.
    let end_all = |served: &mut Vec<Served>| {
        let mut stations: Vec<&mut ArmStation> = served.iter_mut().map(|s| &mut s.station).collect();
        cohort_io::station::end_together(&mut stations, period);
    };
    let up = {
        let mut stations: Vec<&mut ArmStation> = served.iter_mut().map(|s| &mut s.station).collect();
        cohort_io::station::bring_up_together(&mut stations, period, startup)
    };
    if let Err((i, why)) = up {
        end_all(&mut served);
        return Err(format!("agent {}: {why}", plan.agents[i].agent));
    }
    for s in served.iter_mut() {
        if args.lockstep {
            s.station.set_answer_timeout(LOCKSTEP_DEVICE_WAIT);
            // Lock-step hardware in the loop: each tick brings exactly one answer per drive and
            // one force record; a missing one is a fault at once (no wall-clock timeout).
            s.station.set_strict(hil);
        }
    }
    if let Err(e) = ready.notify() {
        end_all(&mut served);
        return Err(format!("ready: {e:?}"));
    }
    // Torques are held through periods with no tick for at most the drives' own watch on
    // the master (3 heartbeat periods): past it the IO process quick-stops them itself.
    // A tick more than half a period late: the IO process runs the period itself.
    let bridge_after = period * 3 / 2;
    let bridge_hold = specs.iter().flatten().map(|s| Duration::from_millis(3 * u64::from(s.drives.heartbeat_ms))).min().unwrap_or(period);
    let mut window = crate::alloc_count::Window::default();
    let poll = args.poll;
    // Real drives are on the period's clock: a command the scheduler saw but that has not
    // reached this process yet is waited for a quarter period at most (then the held one
    // goes out), so SYNC is never late for it.
    let command_wait = if args.lockstep { args.seen_sample_wait() } else { args.seen_sample_wait().min(period / 4) };
    let mut plant_tick: Option<u64> = None;
    let mut plant_late = 0u64;
    // Real time: ticks that queued up while this process was stopped, never sent to the drives.
    let mut skipped = 0u64;
    let mut ticking = false;
    // The last tick served: the end's events are reported at it.
    let mut last_tick = 0u64;
    // When SYNC last went out, and the periods the IO process ran on its own between ticks.
    let mut last_sent = Instant::now();
    let mut last_tick_at = Instant::now();
    let (mut bridged, mut bridged_stopped, mut after_last) = (0u64, 0u64, 0u64);
    // Whatever ends the loop (the stop tick, or an error), the drives are quick-stopped and
    // the report is written.
    let mut serve = || -> Result<(), String> {
        loop {
            if ticking && args.lockstep {
                ticks.wait_polling_first(poll, None)?;
            } else if ticking {
                // Until a bridged period would be due (never a busy loop: at that point one is).
                let until_due = (last_sent + bridge_after).saturating_duration_since(Instant::now());
                ticks.wait_polling_first(poll.min(until_due), Some(until_due))?;
            } else {
                ticks.wait(Some(period))?;
            }
            let mut got = false;
            while let Some(mut t) = ticks.next()? {
                if !args.lockstep {
                    // Real drives live in real time: after a stall only the newest tick is
                    // served (old torques would be sent late); a tick older than a period with
                    // a newer one queued is skipped, and counted.
                    let stale_ns = period.as_nanos() as u64;
                    while t.stop == 0 && now_ns().saturating_sub(t.release_ns) > stale_ns {
                        let Some(newer) = ticks.next()? else { break };
                        skipped += 1;
                        t = newer;
                    }
                }
                got = true;
                ticking = true;
                if t.stop != 0 {
                    return Ok(());
                }
                let k = t.tick;
                last_tick = k;
                window.tick(k, served.len() as u64);
                // Hardware in the loop: the simulated devices must hold the state of tick k.
                if let Some(p) = &plant {
                    let limit = if args.lockstep { LOCKSTEP_DEVICE_WAIT } else { period };
                    if !await_plant(p, k, &mut plant_tick, Instant::now() + limit)? {
                        plant_late += 1;
                    }
                }
                take_commands(&commands, &t, &mut served, command_wait)?;
                let now = Instant::now();
                for s in served.iter_mut() {
                    s.station.send(now, s.held, s.enabled);
                }
                last_sent = now;
                last_tick_at = now;
                let answers_by = now + if args.lockstep { LOCKSTEP_DEVICE_WAIT } else { period };
                for s in served.iter_mut() {
                    let sample = s.station.collect(answers_by);
                    if sample.faults != 0 && s.first_fault.is_none() {
                        s.first_fault = Some((k, sample.faults));
                    }
                    s.faults_seen |= sample.faults;
                    s.not_enabled_in += u64::from(s.enabled && !sample.enabled);
                    s.out.send_with(|m| {
                        m.tick = k;
                        m.stamp_ns = now_ns();
                        m.agent = s.agent as u32;
                        // The arm's one sensing codec, as the plant's own readings would be sent.
                        (m.kind, m.sensed) = pack_sensing(&Sensing::Arm(ArmObservation {
                            q: Vector2::from(sample.q),
                            qd: Vector2::from(sample.qd),
                            contact_force: Vector2::from(sample.force),
                        }));
                        m.fresh_mask = t.apply_mask;
                        m.out_mask = t.out_mask;
                        m.faulted_mask = t.faulted_mask;
                        m.faults = sample.faults;
                    })?;
                    if s.record.len() < s.record.capacity() {
                        s.record.push((k, sample, s.held.unwrap_or([0.0; 2])));
                    }
                    while let Some(e) = s.station.master().pop_event() {
                        if s.events.len() < s.events.capacity() {
                            s.events.push((k, e));
                        } else {
                            s.events_dropped += 1;
                        }
                    }
                }
            }
            let now = Instant::now();
            if !got && !ticking {
                // Before the first tick: keep SYNC going, or the drives' PDO and heartbeat
                // supervision would run out while the agents start.
                for s in served.iter_mut() {
                    s.station.keep_alive(now);
                }
                last_sent = now;
            } else if !got && !args.lockstep && now >= last_sent + bridge_after {
                // Real time, and no tick for a period and a half (the scheduler stalled, or the
                // run is ending): the bus goes on with the held torques, counted — for as long
                // as the drives would wait themselves, then with a quick stop.
                // After the run's last tick, the periods until the stop are the run ending:
                // the robots are quick-stopped at once, and it is not a stall.
                let ended = last_tick + 1 >= args.ticks;
                let stopped = ended || now.saturating_duration_since(last_tick_at) > bridge_hold;
                for s in served.iter_mut() {
                    if stopped {
                        s.station.keep_alive_holding(now, None, false);
                    } else {
                        s.station.keep_alive_holding(now, s.held, s.enabled);
                    }
                }
                last_sent = now;
                if ended {
                    after_last += 1;
                } else {
                    bridged += 1;
                    bridged_stopped += u64::from(stopped);
                }
            }
        }
    };
    let result = serve();
    window.close();
    for s in served.iter_mut() {
        let _ = s.out.send_with(|m| m.stop = 1);
    }
    // The orderly end of every robot's drives, together, before anything else can stall.
    end_all(&mut served);
    for s in served.iter_mut() {
        while let Some(e) = s.station.master().pop_event() {
            if s.events.len() < s.events.capacity() {
                s.events.push((last_tick, e));
            } else {
                s.events_dropped += 1;
            }
        }
    }
    window.write(&args.out, "io");
    let written = write_report(args, &served, (plant_late, skipped, [bridged, bridged_stopped, after_last]));
    result.and(written)
}

/// Waits until the plant has published tick `k` (or `deadline`); false when it did not.
fn await_plant(p: &Inlet<PlantMsg>, k: u64, seen: &mut Option<u64>, deadline: Instant) -> Result<bool, String> {
    loop {
        p.drain(|m| *seen = Some(seen.map_or(m.tick, |s| s.max(m.tick))))?;
        if seen.is_some_and(|s| s >= k) {
            return Ok(true);
        }
        let now = Instant::now();
        if now >= deadline {
            return Ok(false);
        }
        p.wait(Some((deadline - now).min(cohort_runtime::timeouts::WAIT_SLICE)))?;
    }
}

/// The commands of tick k−1 the scheduler has declared in (a sample reaches its subscribers
/// one after another: wait briefly for each), held per robot; a robot held safe is stopped.
fn take_commands(commands: &Inlet<CommandMsg>, t: &TickMsg, served: &mut [Served], wait: Duration) -> Result<(), String> {
    let mut intake = Intake::new(t.tick, AgentSet::from_bits(t.apply_mask), AgentSet::from_bits(t.safe_mask));
    let mine: AgentSet = served.iter().map(|s| s.agent).collect();
    for s in served.iter_mut() {
        s.fresh = None;
    }
    let mut state = (&mut intake, &mut *served);
    commands.drain_until(
        &mut state,
        wait,
        |(intake, served), c| {
            if let Some(s) = served.iter_mut().find(|s| s.agent == c.agent as usize) {
                if intake.offer(s.agent, c.tick) {
                    s.fresh = Some(*c);
                }
            }
        },
        |(intake, _)| intake.complete(mine),
    )?;
    for s in served.iter_mut() {
        match intake.apply(s.agent, s.fresh) {
            // A refused or malformed command holds zero torque (the drives stay enabled); a
            // command after the safe state (the agent was re-admitted) enables them again.
            Applied::Fresh(c) => {
                s.enabled = true;
                s.held = c.command().filter(|c| c.kind == CommandKind::ArmTorques).map(|c| [c.values[0], c.values[1]]);
            }
            Applied::Held => {}
            Applied::Safe => {
                s.enabled = false;
                s.held = None;
            }
        }
    }
    Ok(())
}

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
    })
}

/// `late`: ticks the plant's state came late for (HIL), ticks skipped after a stall, and the
/// periods the IO process ran on its own while no tick came: bridged (all, and those past the
/// drives' watch time, quick-stopped), and after the run's last tick.
fn write_report(args: &super::RoleArgs, served: &[Served], late: (u64, u64, [u64; 3])) -> Result<(), String> {
    let (plant_late, skipped, [bridged, bridged_stopped, after_last]) = late;
    let mut agents = Vec::new();
    for s in served {
        let c = s.station.counters();
        let path = args.out.join(format!("io_agent{}.csv", s.agent));
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?);
        let _ = writeln!(f, "tick,q1,q2,qd1,qd2,fx,fy,tau1,tau2,drives_fresh,force_fresh,faults");
        for (k, x, tau) in &s.record {
            let _ = writeln!(
                f,
                "{k},{},{},{},{},{},{},{},{},{},{},{}",
                x.q[0],
                x.q[1],
                x.qd[0],
                x.qd[1],
                x.force[0],
                x.force[1],
                tau[0],
                tau[1],
                u8::from(x.drives_fresh),
                u8::from(x.force_fresh),
                x.faults
            );
        }
        for (k, e) in &s.events {
            if e.is_routine() {
                log::info!("io: agent {}: tick {k}: {e}", s.agent);
            } else {
                log::warn!("io: agent {}: tick {k}: {e}", s.agent);
            }
        }
        for d in s.station.drive_states() {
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
            "force_missing": c.force_missing,
            "faults": fault_names(s.faults_seen),
            "first_fault_tick": s.first_fault.map(|f| f.0),
            "events": s.events.iter().map(|(k, e)| format!("tick {k}: {e}")).collect::<Vec<_>>(),
            "events_dropped": s.events_dropped,
            "drives_at_end": s.station.drive_states().iter().map(drive_end_json).collect::<Vec<_>>(),
            "can": {"frames_sent": c.can.frames_sent, "frames_received": c.can.frames_received, "packets_sent": c.can.packets_sent, "packets_received": c.can.packets_received, "malformed": c.can.malformed, "foreign": c.can.foreign, "seq_gaps": c.can.seq_gaps, "send_errors": c.can.send_errors, "recv_errors": c.can.recv_errors, "dropped": c.can.dropped},
            "master": {"steps": c.master.steps, "syncs": c.master.syncs_sent, "rpdos": c.master.rpdos_sent, "tpdos": c.master.tpdos_received, "heartbeats": c.master.heartbeats_received, "emcys": c.master.emcys_received, "sdo_requests": c.master.sdo_requests, "malformed": c.master.malformed, "unexpected": c.master.unexpected, "foreign": c.master.foreign, "events_dropped": c.master.events_dropped, "fault_reactions": c.master.fault_reactions},
            "netft": {"datagrams": c.netft.datagrams, "received": c.netft.received, "lost": c.netft.lost, "duplicate": c.netft.duplicate, "out_of_order": c.netft.out_of_order, "resyncs": c.netft.resyncs, "warnings": c.netft.warnings, "faults": c.netft.faults, "malformed": c.netft.malformed, "foreign": c.netft.foreign, "socket_errors": c.netft.socket_errors, "send_errors": c.netft.send_errors, "starts_sent": c.netft.starts_sent},
        }));
    }
    let report = serde_json::json!({"mode": format!("{:?}", args.io).to_lowercase(), "plant_late": plant_late, "ticks_skipped": skipped, "periods_bridged": bridged, "periods_bridged_stopped": bridged_stopped, "periods_after_last_tick": after_last, "agents": agents});
    let path = args.out.join("io.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report).unwrap_or_default()).map_err(|e| format!("{}: {e}", path.display()))
}
