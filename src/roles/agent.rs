//! An agent process: on each sensor message it brings its neighbours' publications up to the
//! previous tick, steps its controller behind the command guard and publishes the command
//! with its publication and timing.

use cohort_agents::interface::{Halt, Observation, Publication};
use cohort_msgs::{kind_code, unpack_sensing, CommandMsg, PublicationMsg, SensorMsg};
use cohort_runtime::clock::now_ns;
use cohort_runtime::ipc::{names, Inlet, Outlet, RunIpc};
use cohort_runtime::tick::{AgentSet, Intake};

pub fn run(args: &super::RoleArgs, index: usize) -> Result<(), String> {
    let scenario = &args.scenario;
    let n = scenario.spec.agents.len();
    // Only this agent's controller is built.
    let mut agent = scenario.build_agent(index).map_err(|e| e.to_string())?;
    let me = index;
    let period = scenario.spec.period;
    let ipc = RunIpc::new(&args.prefix, n)?;
    let node = ipc.node(&format!("agent-{me}"))?;
    let sensor: Inlet<SensorMsg> = ipc.inlet(&node, &names::sensor(me))?;
    let neighbours: Inlet<CommandMsg> = ipc.inlet(&node, names::COMMAND)?;
    let out: Outlet<CommandMsg> = ipc.outlet(&node, names::COMMAND)?;
    let ready = ipc.notifier(&node, names::READY)?;
    // Per neighbour, the two newest publications: at tick k the view is the newest before k,
    // whatever a faster neighbour has already published for k.
    let mut latest: Vec<Option<Publication>> = vec![None; n];
    let mut previous: Vec<Option<Publication>> = vec![None; n];
    let mut seen: Vec<Option<Publication>> = vec![None; n];
    let report = cohort_runtime::realtime::apply(&args.realtime);
    for r in report.refusals() {
        log::warn!("agent {me}: {r}; carrying on");
    }
    ready.notify().map_err(|e| format!("ready: {e:?}"))?;
    // Counted, never logged from the loop; reported once at the end.
    let mut malformed = 0u64;
    let mut device_faults = 0u64;
    let mut window = crate::alloc_count::Window::default();
    let poll = args.poll;
    let role = format!("agent{me}");
    let everyone = AgentSet::first(n);
    loop {
        if args.spin {
            std::hint::spin_loop();
        } else {
            sensor.wait_polling_first(poll, None)?;
        }
        let mut newest: Option<SensorMsg> = None;
        sensor.drain(|m| newest = Some(*m))?;
        let Some(msg) = newest else { continue };
        if msg.stop != 0 {
            window.write(&args.out, &role);
            if malformed > 0 {
                log::warn!("agent {me}: {malformed} malformed sensor messages rejected");
            }
            if device_faults > 0 {
                log::warn!("agent {me}: {device_faults} readings with device faults answered with a halt");
            }
            return Ok(());
        }
        let k = msg.tick;
        window.tick(k, 1);
        // Wait (briefly) for every neighbour publication of tick k−1 the scheduler has
        // declared in: a sample reaches its subscribers one after another.
        let mut intake = Intake::new(k, AgentSet::from_bits(msg.fresh_mask).minus(AgentSet::only(me)), AgentSet::EMPTY);
        let newer_than_previous_tick = |p: &Option<Publication>| p.is_some_and(|p| p.tick + 1 >= k);
        for j in (0..n).filter(|&j| newer_than_previous_tick(&latest[j])) {
            intake.arrived(j);
        }
        let mut state = (&mut intake, &mut latest, &mut previous);
        neighbours.drain_until(
            &mut state,
            args.seen_sample_wait(),
            |(intake, latest, previous), c| {
                let j = c.agent as usize;
                if j < n && j != me && latest[j].is_none_or(|p| p.tick < c.tick) {
                    previous[j] = latest[j];
                    latest[j] = Some(super::publication::from_msg(&c.publication));
                    if newer_than_previous_tick(&latest[j]) {
                        intake.arrived(j);
                    }
                }
            },
            |(intake, _, _)| intake.complete(everyone),
        )?;
        for j in 0..n {
            seen[j] = match latest[j] {
                Some(p) if p.tick < k => Some(p),
                _ => previous[j].filter(|p| p.tick < k),
            };
        }
        let Some(own) = unpack_sensing(msg.kind, &msg.sensed) else {
            malformed += 1;
            continue;
        };
        if msg.faults != 0 {
            // The devices behind this reading failed (the IO process is stopping the drives):
            // no command from a reading that cannot be trusted; the scheduler faults the agent.
            device_faults += 1;
            out.send_with(|m| {
                m.tick = k;
                m.sensor_stamp_ns = msg.stamp_ns;
                m.agent = me as u32;
                m.halt = Halt::DevicesFaulted.code();
                m.halt_latches = 1;
                m.publication = PublicationMsg { tick: k, ..PublicationMsg::default() };
                m.stamp_ns = now_ns();
            })?;
            continue;
        }
        let t0 = now_ns();
        let outcome = agent.tick(&Observation {
            tick: k,
            time: k as f64 * period,
            own: &own,
            neighbours: &seen,
            out: msg.out_mask,
            faulted: msg.faulted_mask,
        });
        let compute = now_ns() - t0;
        let lost = agent.controller().lost_neighbours();
        out.send_with(|m| {
            m.tick = k;
            m.sensor_stamp_ns = msg.stamp_ns;
            m.compute_ns = compute;
            m.agent = me as u32;
            match (outcome.command, outcome.halt) {
                (Some(c), _) => {
                    m.kind = kind_code(c.kind);
                    m.values = c.values;
                }
                (None, Some(h)) => {
                    m.halt = h.code();
                    m.halt_latches = u32::from(h.latches());
                }
                (None, None) => m.refused = 1,
            }
            m.saturated = u32::from(outcome.saturated);
            m.lost_mask = lost;
            m.publication = super::publication::to_msg(&outcome.publication);
            m.stamp_ns = now_ns();
        })?;
    }
}
