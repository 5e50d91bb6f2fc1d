//! The plant process: on each tick it takes the commands of the previous tick, publishes every
//! agent's sensing, advances the physics one period and records the run. The same observers
//! as the in-process loop judge and record it, from the same view, so both agree bit for bit.

use super::plan::LIVE_URL_FILE;
use super::plant_hil::Hil;
use cohort_msgs::{pack_sensing, CommandMsg, PlantMsg, SensorMsg, TickMsg};
use cohort_plant::hosted::{Command, PlantModel, Sensing};
use cohort_record::{RecordStream, StreamOptions, StreamReport};
use cohort_runtime::clock::now_ns;
use cohort_runtime::ipc::{names, Inlet, Outlet, RunIpc};
use cohort_runtime::tick::{AgentSet, Applied, Intake};
use cohort_scenario::closed_loop::{Observer, TickView};
use cohort_scenario::criteria::Metrics;
use cohort_scenario::recorder::{Both, Recorder};
use cohort_scenario::IoMode;
use std::path::Path;

pub fn run(args: &super::RoleArgs) -> Result<(), String> {
    let scenario = &args.scenario;
    let (mut plant, mut sensors) = scenario.build_plant().map_err(|e| e.to_string())?;
    let n = plant.agents();
    let ipc = RunIpc::new(&args.prefix, n)?;
    let node = ipc.node("plant")?;
    let ticks: Inlet<TickMsg> = ipc.inlet(&node, names::TICK)?;
    let commands: Inlet<CommandMsg> = ipc.inlet(&node, names::COMMAND)?;
    let mut hil = match args.io {
        IoMode::Hil => {
            let plan = args.devices.as_ref().ok_or("a hardware-in-the-loop run without a device plan")?;
            let readings = |i: usize| ipc.inlet::<SensorMsg>(&node, &names::sensor(i)).map_err(String::from);
            Some(Hil::start(scenario, plan, &scenario.io_plan(IoMode::Hil), readings, &plant, args.lockstep)?)
        }
        _ => None,
    };
    let served = |i: usize| hil.as_ref().is_some_and(|h| h.serves(i));
    // The IO process publishes the readings of the robots it serves.
    let sensor_out: Vec<Option<Outlet<SensorMsg>>> =
        (0..n).map(|i| (!served(i)).then(|| ipc.outlet(&node, &names::sensor(i))).transpose()).collect::<Result<_, _>>()?;
    let plant_out: Outlet<PlantMsg> = ipc.outlet(&node, names::PLANT)?;
    let ready = ipc.notifier(&node, names::READY)?;

    let mut metrics = Metrics::new(scenario);
    // The flight recorder streams from here on (files created now: an unwritable record
    // directory fails the start, naming the file).
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let mut layout = cohort_scenario::recorder::layout(scenario);
    layout.live = args.live.as_ref().map(|l| cohort_record::LiveSpec { addr: l.addr.clone(), rate_hz: l.rate_hz });
    // Lock-step has no deadline: it waits for the disk rather than lose a row.
    let opts = StreamOptions {
        ring_rows: ring_rows(layout.columns.len(), scenario.spec.period),
        lossless: args.lockstep,
        ..StreamOptions::default()
    };
    let stream = RecordStream::start(&args.out, layout, opts).map_err(|e| e.to_string())?;
    if let Some(url) = stream.live_url() {
        // The supervisor prints it once every process is up.
        crate::cli::run_dir::write_whole(&args.out, LIVE_URL_FILE, url)?;
    }
    let mut recorder = Recorder::with_sink(scenario, 1, stream);
    let mut checkpoint = super::checkpoint::Checkpoint::start(args.out.clone(), scenario)?;
    let mut held: Vec<Option<Command>> = vec![None; n];
    let mut fresh: Vec<Option<CommandMsg>> = vec![None; n];
    let mut safe = vec![false; n];
    let mut membership = vec![0u8; n];
    let mut lost = vec![0u64; n];
    let mut seen: Vec<Option<cohort_agents::interface::Publication>> = vec![None; n];
    let mut is_fresh = vec![false; n];
    // Flags of the command each agent's actuators hold (a held command keeps its own).
    let mut refused = vec![false; n];
    let mut saturated = vec![false; n];
    let mut sensing: Vec<Sensing> =
        (0..n).map(|i| plant.sense(i, &mut cohort_plant::sensors::Sensors::new(Default::default(), i))).collect();
    let report = cohort_runtime::realtime::apply(&args.realtime);
    for r in report.refusals() {
        log::warn!("plant: {r}; carrying on");
    }
    ready.notify().map_err(|e| format!("ready: {e:?}"))?;
    let mut fault: Option<String> = None;
    let mut ticks_done = 0u64;
    // Ticks that never reached the plant (it was stopped for longer than the tick queue).
    let mut ticks_lost = 0u64;
    let everyone = AgentSet::first(n);
    let mut window = crate::alloc_count::Window::default();
    let poll = args.poll;
    'run: loop {
        if args.spin {
            std::hint::spin_loop();
        } else {
            ticks.wait_polling_first(poll, None)?;
        }
        // Every tick in order, however many queued up while the plant was busy.
        while let Some(t) = ticks.next()? {
            let t = &t;
            if t.stop != 0 {
                break 'run;
            }
            let k = t.tick;
            ticks_lost += k.saturating_sub(ticks_done);
            window.tick(k, sensor_out.iter().flatten().count() as u64 + 1);
            // Commands of tick k−1 become the held ones; a missing one holds the previous.
            // Wait (briefly) for every command the scheduler has declared in, so that all
            // processes apply the same set.
            let mut intake = Intake::new(k, AgentSet::from_bits(t.apply_mask), AgentSet::from_bits(t.safe_mask));
            fresh.iter_mut().for_each(|f| *f = None);
            let mut state = (&mut intake, &mut fresh);
            commands.drain_until(
                &mut state,
                args.seen_sample_wait(),
                |(intake, fresh), c| {
                    let i = c.agent as usize;
                    if i < n && intake.offer(i, c.tick) {
                        fresh[i] = Some(*c);
                    }
                },
                |(intake, _)| intake.complete(everyone),
            )?;
            let (out_set, faulted_set) = (AgentSet::from_bits(t.out_mask), AgentSet::from_bits(t.faulted_mask));
            for i in 0..n {
                membership[i] = if faulted_set.contains(i) { 2 } else { u8::from(out_set.contains(i)) };
                is_fresh[i] = false;
                match intake.apply(i, fresh[i]) {
                    Applied::Fresh(c) => {
                        is_fresh[i] = true;
                        // Re-admitted after being out for lateness: in control again.
                        safe[i] = false;
                        held[i] = c.command();
                        // Refused by the guard, or of a kind the plant cannot apply: safe state.
                        refused[i] = held[i].is_none();
                        saturated[i] = c.saturated != 0;
                        lost[i] = c.lost_mask;
                        seen[i] = Some(super::publication::from_msg(&c.publication));
                    }
                    Applied::Held => {}
                    Applied::Safe => {
                        held[i] = None;
                        safe[i] = true;
                        refused[i] = false;
                        saturated[i] = false;
                    }
                }
            }
            for i in 0..n {
                let Some(out) = &sensor_out[i] else { continue };
                sensing[i] = plant.sense(i, &mut sensors[i]);
                let (kind, sensed) = pack_sensing(&sensing[i]);
                out.send_with(|m| {
                    m.tick = k;
                    m.stamp_ns = now_ns();
                    m.agent = i as u32;
                    m.kind = kind;
                    m.sensed = sensed;
                    m.fresh_mask = t.apply_mask;
                    m.out_mask = t.out_mask;
                    m.faulted_mask = t.faulted_mask;
                })?;
            }
            if let Some(h) = &mut hil {
                h.measure(k);
            }
            plant_out.send_with(|m| {
                m.tick = k;
                m.time = plant.time();
                if let PlantModel::Collective { plant, .. } = &plant {
                    if let Some(p) = plant.state().payload {
                        m.has_payload = 1;
                        m.payload[..3].copy_from_slice(p.pose.as_slice());
                        m.payload[3..].copy_from_slice(p.velocity.as_slice());
                    }
                }
                if let PlantModel::Arm { arm, .. } = &plant {
                    m.contact.copy_from_slice(arm.contact_force().as_slice());
                }
            })?;
            if let Some(h) = &mut hil {
                h.collect(k, &plant, &mut sensing, &mut held)?;
            }
            let view = TickView {
                tick: k,
                time: k as f64 * scenario.spec.period,
                plant: &plant,
                sensing: &sensing,
                applied: &held,
                safe: &safe,
                out: &membership,
                lost: &lost,
                lost_as_of: k.saturating_sub(1),
                seen: &seen,
                fresh: &is_fresh,
                refused: &refused,
                saturated: &saturated,
            };
            Both(&mut metrics, &mut recorder).on_tick(&view);
            checkpoint.offer(k, &metrics);
            if args.stop_on_record_failure && recorder.sink.failed() {
                fault = Some(format!("the record could not be written (tick {k}); --on-record-failure stop ends the run"));
                break 'run;
            }
            if let Err(e) = plant.step(&held) {
                fault = Some(format!("plant fault at tick {k}: {e}"));
                break 'run;
            }
            if let Some(h) = &mut hil {
                h.feed(&plant);
            }
            ticks_done = k + 1;
        }
    }
    // What follows (the devices' end, the record's last chunks) is not real time: the IO
    // process's orderly end of the drives is, and must not wait for this process's CPU.
    let _ = cohort_runtime::realtime::leave_realtime();
    window.write(&args.out, "plant");
    for o in sensor_out.iter().flatten() {
        let _ = o.send_with(|m| m.stop = 1);
    }
    if let Some(h) = hil {
        let late = h.late;
        let devices = h.finish();
        let report = serde_json::json!({"late_readings": late, "robots": devices});
        let _ = std::fs::write(args.out.join("devices_sim.json"), serde_json::to_string_pretty(&report).unwrap_or_default());
    }
    checkpoint.stop();
    let record = recorder.into_sink().finish();
    let verdict = verdict(&metrics, Some(&record), (ticks_done, ticks_lost), fault.as_deref());
    if let Err(e) = write_verdict(&args.out, &verdict) {
        // A full disk takes criteria.json too: say here what became of the record.
        if let Some(line) = record.incomplete() {
            eprintln!("{line}");
        }
        return Err(e);
    }
    match fault {
        Some(f) => Err(f),
        None => Ok(()),
    }
}

/// This process's peak resident memory, KiB (`getrusage`): it must not grow with the run.
fn peak_rss_kib() -> i64 {
    // SAFETY: getrusage fills the struct it is given; zeroed is a valid initial value.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: as above.
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } == 0 {
        u.ru_maxrss
    } else {
        -1
    }
}

/// Rows the flight recorder's ring holds: two seconds of the run, within 16 MiB.
fn ring_rows(width: usize, period: f64) -> usize {
    let two_seconds = (2.0 / period).clamp(256.0, 1e6) as usize;
    let fits = (16 << 20) / (8 * width.max(1));
    two_seconds.min(fits).max(64)
}

/// The criteria verdict, with what the record's writer did: final once the run is over
/// (`record` given), a checkpoint before. `ticks`: the ticks done, and those lost on the way
/// (never seen by the plant).
pub(super) fn verdict(metrics: &Metrics, record: Option<&StreamReport>, ticks: (u64, u64), fault: Option<&str>) -> serde_json::Value {
    let (ticks, ticks_lost) = ticks;
    let results: Vec<serde_json::Value> = metrics
        .results()
        .iter()
        .map(|r| serde_json::json!({"name": r.name, "measured": r.measured, "bound": r.bound, "upper": r.upper, "passed": r.passed, "unit": r.unit, "judged": r.not_judged.is_none(), "not_judged": r.not_judged}))
        .collect();
    let record = record.map(|record| {
        let live = record.live.map(|l| serde_json::json!({"clients_at_end": l.clients, "sent": l.sent, "dropped": l.dropped}));
        serde_json::json!({"rows": record.rows, "dropped": record.dropped, "lost": record.lost, "flushes": record.flushes, "waits": record.waits, "error": record.error, "peak_rss_kib": peak_rss_kib(), "live": live})
    });
    let is_final = record.is_some();
    serde_json::json!({"final": is_final, "ticks": ticks, "ticks_lost": ticks_lost, "fault": fault, "criteria": results, "agents": metrics.degradation(), "diverged": metrics.diverged(), "record": record})
}

/// Writes `criteria.json` whole: a kill mid-write leaves the previous checkpoint.
pub(super) fn write_verdict(out: &Path, verdict: &serde_json::Value) -> Result<(), String> {
    crate::cli::run_dir::write_whole(out, "criteria.json", serde_json::to_string_pretty(verdict).unwrap_or_default())
}
