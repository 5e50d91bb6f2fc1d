//! The IO process: for the robots it serves it takes the plant's place towards the agents.
//! Each tick it sends the held torque commands to the drives (SYNC + RPDOs), waits for their
//! answers and the newest force record, and publishes the same sensor message the plant
//! would. In hardware-in-the-loop runs it first waits for the plant to have put the tick's
//! state into the simulated devices. Device faults quick-stop the robot's drives at once
//! and travel to its agent as flags.

mod pose;
mod report;

use super::devices::{robot_codec, station_config};
use cohort_io::cia402::MasterEvent;
use cohort_io::robot::RobotCodec;
use cohort_io::station::{Station, StationSample, MAX_JOINTS};
use cohort_msgs::{pack_sensing, CommandMsg, PlantMsg, SensorMsg, TickMsg};
use cohort_plant::hosted::MAX_SENSING_LEN;
use cohort_runtime::clock::now_ns;
use cohort_runtime::ipc::{names, Inlet, Outlet, RunIpc};
use cohort_runtime::tick::{AgentSet, Applied, Intake};
use cohort_scenario::IoMode;
use pose::BasePose;
use std::time::{Duration, Instant};

/// Lock-step waits for devices and the plant are bounded by this, not by the period.
use cohort_runtime::timeouts::LOCKSTEP_DEVICE_WAIT;

/// One served robot.
struct Served {
    agent: usize,
    /// Its bus (an index into the stations) and its place on it.
    bus: usize,
    slot: usize,
    /// The robot kind's codec: readings → sensing (a WMM's odometry), command → torques.
    codec: RobotCodec,
    /// A WMM's external base-pose input, if it has one.
    pose: Option<BasePose>,
    out: Outlet<SensorMsg>,
    held: Option<[f64; MAX_JOINTS]>,
    /// The drives may be enabled: `false` while the agent is held in its safe state.
    enabled: bool,
    fresh: Option<CommandMsg>,
    first_fault: Option<(u64, u32)>,
    /// Ticks its agent was in control but the drives were not enabled (coming back from a
    /// stop, or stopped by a device fault): zero torque, whatever the command.
    not_enabled_in: u64,
    faults_seen: u32,
    /// Ticks the runtime held the robot safe (quick stop), and commands that could not be
    /// applied (refused by the agent's guard, or of another kind): zero torque held.
    ticks_held_safe: u64,
    commands_unusable: u64,
    /// Per tick: the sensing published, the sample it came from, the torques sent
    /// (preallocated; written at the end).
    record: Vec<Row>,
    /// The master's events (EMCY, faults, state changes) with their tick, the first few.
    events: Vec<(u64, MasterEvent)>,
    events_dropped: u64,
}

/// One tick of `io_agent<i>.csv`: the sensing published, the sample it came from, the
/// torques sent, and whether an external pose was taken.
struct Row {
    tick: u64,
    sensed: [f64; MAX_SENSING_LEN],
    sample: StationSample,
    torques: [f64; MAX_JOINTS],
    pose_fresh: bool,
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
    // The model, only for each robot's geometry and starting pose (a WMM's odometry).
    let (model, _) = scenario.build_plant().map_err(|e| e.to_string())?;
    // Everything that can stall — shared memory, memory locking, the real-time priority,
    // sockets, preallocation — happens before any drive leaves pre-operational: from the
    // first NMT start on, SYNC and the master heartbeat must never pause.
    let spec_of = |agent: usize| specs.get(agent).cloned().flatten().ok_or_else(|| format!("agent {agent} has no devices"));
    // One station per bus, with its robots in slot order.
    let mut stations = Vec::with_capacity(plan.buses.len());
    for bus in &plan.buses {
        let robots: Vec<(cohort_scenario::AgentIoSpec, &super::devices::Endpoints)> = bus
            .iter()
            .map(|&a| Ok((spec_of(a)?, plan.endpoints(a).ok_or_else(|| format!("agent {a} has no endpoints"))?)))
            .collect::<Result<_, String>>()?;
        let refs: Vec<_> = robots.iter().map(|(s, e)| (s, *e)).collect();
        let cfg = station_config(&refs, args.lockstep, plan.hardware)?;
        let names: Vec<String> = bus.iter().map(|a| format!("agent {a}")).collect();
        stations.push(Station::open(&cfg).map_err(|why| format!("{}: {why}", names.join(", ")))?);
    }
    let mut served = Vec::new();
    let mut startup = Duration::ZERO;
    for e in &plan.agents {
        let spec = spec_of(e.agent)?;
        startup = startup.max(Duration::from_secs_f64(spec.startup_timeout));
        served.push(Served {
            agent: e.agent,
            bus: e.bus,
            slot: e.slot,
            codec: robot_codec(&model, e.agent, &spec)?,
            pose: BasePose::open(&spec, e, plan.hardware)?,
            out: ipc.outlet(&node, &names::sensor(e.agent))?,
            held: None,
            enabled: true,
            fresh: None,
            first_fault: None,
            not_enabled_in: 0,
            faults_seen: 0,
            ticks_held_safe: 0,
            commands_unusable: 0,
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
    let end_all = |stations: &mut Vec<Station>| {
        let mut all: Vec<&mut Station> = stations.iter_mut().collect();
        cohort_io::station::end_together(&mut all, period);
    };
    let up = {
        let mut all: Vec<&mut Station> = stations.iter_mut().collect();
        cohort_io::station::bring_up_together(&mut all, period, startup)
    };
    if let Err((b, why)) = up {
        end_all(&mut stations);
        let names: Vec<String> = plan.buses.get(b).into_iter().flatten().map(|a| format!("agent {a}")).collect();
        return Err(format!("{}: {why}", names.join(", ")));
    }
    // Odometry's reference: the wheels as start-up left them.
    observe(&stations, &mut served);
    for st in stations.iter_mut() {
        if args.lockstep {
            st.set_answer_timeout(LOCKSTEP_DEVICE_WAIT);
            // Lock-step hardware in the loop: each tick brings exactly one answer per drive and
            // one force record; a missing one is a fault at once (no wall-clock timeout).
            st.set_strict(hil);
        }
    }
    if let Err(e) = ready.notify() {
        end_all(&mut stations);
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
    // Lock-step's clock for the pose input: tick k is at epoch + k periods.
    let epoch = Instant::now();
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
                for s in served.iter() {
                    stations[s.bus].command(s.slot, s.held, s.enabled);
                }
                for st in stations.iter_mut() {
                    st.send(now);
                }
                last_sent = now;
                last_tick_at = now;
                let answers_by = now + if args.lockstep { LOCKSTEP_DEVICE_WAIT } else { period };
                for st in stations.iter_mut() {
                    st.collect(answers_by);
                }
                for s in served.iter_mut() {
                    let sample = stations[s.bus].sample(s.slot);
                    if sample.faults != 0 && s.first_fault.is_none() {
                        s.first_fault = Some((k, sample.faults));
                    }
                    s.faults_seen |= sample.faults;
                    s.not_enabled_in += u64::from(s.enabled && !sample.enabled);
                    // The robot kind's one codec, as the plant's own readings would be sent; a
                    // pose measured from outside this period re-anchors a WMM's odometry.
                    // (Lock-step: the pose input's silence is timed in ticks, not wall time.)
                    let at = if args.lockstep {
                        epoch + Duration::from_nanos((period.as_nanos() as u64).saturating_mul(k))
                    } else {
                        Instant::now()
                    };
                    let external = s.pose.as_mut().and_then(|p| p.poll(at));
                    let (sensing, off) = s.codec.sensing_with(&sample, external);
                    if let (Some(p), Some(off)) = (&mut s.pose, off) {
                        p.note(off);
                    }
                    s.out.send_with(|m| {
                        m.tick = k;
                        m.stamp_ns = now_ns();
                        m.agent = s.agent as u32;
                        (m.kind, m.sensed) = pack_sensing(&sensing);
                        m.fresh_mask = t.apply_mask;
                        m.out_mask = t.out_mask;
                        m.faulted_mask = t.faulted_mask;
                        m.faults = sample.faults;
                    })?;
                    if s.record.len() < s.record.capacity() {
                        s.record.push(Row {
                            tick: k,
                            sensed: sensing.values().0,
                            sample,
                            torques: s.held.unwrap_or([0.0; MAX_JOINTS]),
                            pose_fresh: external.is_some(),
                        });
                    }
                }
                take_events(&mut stations, &mut served, k);
            }
            let now = Instant::now();
            if !got && !ticking {
                // Before the first tick: keep SYNC going, or the drives' PDO and heartbeat
                // supervision would run out while the agents start.
                for st in stations.iter_mut() {
                    st.keep_alive(now);
                }
                observe(&stations, &mut served);
                last_sent = now;
            } else if !got && !args.lockstep && now >= last_sent + bridge_after {
                // Real time, and no tick for a period and a half (the scheduler stalled, or the
                // run is ending): the bus goes on with the held torques, counted — for as long
                // as the drives would wait themselves, then with a quick stop.
                // After the run's last tick, the periods until the stop are the run ending:
                // the robots are quick-stopped at once, and it is not a stall.
                let ended = last_tick + 1 >= args.ticks;
                let stopped = ended || now.saturating_duration_since(last_tick_at) > bridge_hold;
                for s in served.iter() {
                    if stopped {
                        stations[s.bus].command(s.slot, None, false);
                    } else {
                        stations[s.bus].command(s.slot, s.held, s.enabled);
                    }
                }
                for st in stations.iter_mut() {
                    st.keep_alive_holding(now);
                }
                observe(&stations, &mut served);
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
    end_all(&mut stations);
    take_events(&mut stations, &mut served, last_tick);
    window.write(&args.out, "io");
    let written = report::write_report(args, &stations, &served, (plant_late, skipped, [bridged, bridged_stopped, after_last]));
    result.and(written)
}

/// The readings of a period not published (before the first tick, bridged): each robot's
/// codec follows them (a WMM's odometry its wheels).
fn observe(stations: &[Station], served: &mut [Served]) {
    for s in served.iter_mut() {
        s.codec.observe(&stations[s.bus].sample(s.slot));
    }
}

/// The master events of every bus, each to the robot whose drive it is about, at tick `k`.
fn take_events(stations: &mut [Station], served: &mut [Served], k: u64) {
    for (b, st) in stations.iter_mut().enumerate() {
        while let Some((slot, e)) = st.pop_event() {
            let Some(s) = served.iter_mut().find(|s| s.bus == b && s.slot == slot) else { continue };
            if s.events.len() < s.events.capacity() {
                s.events.push((k, e));
            } else {
                s.events_dropped += 1;
            }
        }
    }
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
                s.held = c.command().and_then(|c| s.codec.joint_torques(&c));
                s.commands_unusable += u64::from(s.held.is_none());
            }
            Applied::Held => {}
            Applied::Safe => {
                s.enabled = false;
                s.held = None;
            }
        }
        s.ticks_held_safe += u64::from(!s.enabled);
    }
    Ok(())
}
