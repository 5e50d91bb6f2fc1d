//! The loop's deadline and fault logic, driven without processes: fake agents answer on a
//! fake clock through fake ports.

use super::ports::{Clock, Processes, Schedule, TickPorts};
use super::*;
use crate::clock::WaitStrategy;
use crate::tick::Readmit;
use std::cell::{Cell, RefCell};
use std::rc::Rc;

const PERIOD_NS: u64 = 1_000_000;

/// How a fake agent behaves at tick `k`: answer after this delay (ns), or say nothing.
type Behaviour = Box<dyn Fn(u64) -> Option<u64>>;

struct World {
    now: Rc<Cell<u64>>,
    agents: Vec<Behaviour>,
    alive: RefCell<Vec<bool>>,
    /// Agent `i` dies when tick `k` is released: `(k, i)`.
    deaths: Vec<(u64, usize)>,
    inbox: RefCell<Vec<CommandMsg>>,
    released: RefCell<Vec<TickMsg>>,
    signals: RefCell<Vec<(u64, usize, i32)>>,
    core_dies_at: Option<u64>,
    stop_at: Option<u64>,
    /// `(tick, ns)`: the clock jumps by `ns` right after `tick` is released.
    stall: Option<(u64, u64)>,
    /// The plant publishes its state of a tick this long after the tick's release.
    plant_lag: u64,
    /// `(tick, ns)`: the plant takes this much longer for one tick (it was stopped).
    plant_stall: Option<(u64, u64)>,
    /// The halt code agent `i`'s answer to tick `k` carries (0: none).
    halts: Box<dyn Fn(usize, u64) -> u32>,
}

impl World {
    fn new(agents: Vec<Behaviour>) -> Self {
        let n = agents.len();
        World {
            now: Rc::new(Cell::new(1_000_000_000)),
            agents,
            alive: RefCell::new(vec![true; n]),
            deaths: Vec::new(),
            inbox: RefCell::new(Vec::new()),
            released: RefCell::new(Vec::new()),
            signals: RefCell::new(Vec::new()),
            core_dies_at: None,
            stop_at: None,
            stall: None,
            plant_lag: 0,
            plant_stall: None,
            halts: Box::new(|_, _| 0),
        }
    }

    fn last_tick(&self) -> u64 {
        self.released.borrow().last().map_or(0, |t| t.tick)
    }

    fn lag(&self, tick: u64) -> u64 {
        self.plant_lag + self.plant_stall.filter(|s| s.0 == tick).map_or(0, |s| s.1)
    }

    fn masks(&self, k: u64) -> (u64, u64) {
        let t = self.released.borrow()[k as usize];
        (t.apply_mask, t.safe_mask)
    }
}

struct Procs<'a>(&'a World);

impl Processes for Procs<'_> {
    fn agent_alive(&mut self, i: usize) -> bool {
        self.0.alive.borrow()[i]
    }
    fn signal_agent(&mut self, i: usize, signal: i32) {
        self.0.signals.borrow_mut().push((self.0.released.borrow().len() as u64, i, signal));
        if signal == libc::SIGKILL {
            self.0.alive.borrow_mut()[i] = false;
        }
    }
    fn agent_exit(&mut self, _: usize) -> String {
        "killed".into()
    }
    fn core_exited(&mut self, tick: u64) -> Option<String> {
        self.0.core_dies_at.filter(|&d| tick >= d).map(|_| "plant exited".into())
    }
    fn stop_requested(&self) -> bool {
        self.0.stop_at.is_some_and(|s| self.0.released.borrow().len() as u64 >= s)
    }
}

impl TickPorts for World {
    type Error = String;
    fn release(&self, t: &TickMsg) -> Result<(), String> {
        self.released.borrow_mut().push(*t);
        if let Some((_, ns)) = self.stall.filter(|s| s.0 == t.tick) {
            self.now.set(self.now.get() + ns);
        }
        for &(k, i) in &self.deaths {
            if k == t.tick {
                self.alive.borrow_mut()[i] = false;
            }
        }
        for (i, answer) in self.agents.iter().enumerate() {
            if !self.alive.borrow()[i] {
                continue;
            }
            if let Some(delay) = answer(t.tick) {
                // An agent answers after its sensing, which the plant sends once it has the tick.
                let stamp = t.release_ns + self.lag(t.tick) + delay;
                self.inbox.borrow_mut().push(CommandMsg {
                    tick: t.tick,
                    sensor_stamp_ns: t.release_ns,
                    stamp_ns: stamp,
                    compute_ns: delay / 2,
                    agent: i as u32,
                    kind: 0,
                    values: [0.0; 4],
                    refused: 0,
                    saturated: 0,
                    halt: (self.halts)(i, t.tick),
                    // Code 3 is a pause; every other code is for good.
                    halt_latches: u32::from(!matches!((self.halts)(i, t.tick), 0 | 3)),
                    lost_mask: 0,
                    publication: Default::default(),
                });
            }
        }
        Ok(())
    }
    fn drain_commands(&self, each: &mut dyn FnMut(&CommandMsg)) -> Result<(), String> {
        let now = self.now.get();
        // Only what has been "published" by now is in the port.
        let (ready, later): (Vec<_>, Vec<_>) = self.inbox.borrow_mut().drain(..).partition(|c| c.stamp_ns <= now);
        *self.inbox.borrow_mut() = later;
        ready.iter().for_each(each);
        Ok(())
    }
    fn plant_reached(&self, tick: u64) -> Result<bool, String> {
        let released = self.released.borrow();
        Ok(released.get(tick as usize).is_some_and(|t| self.now.get() >= t.release_ns + self.lag(t.tick)))
    }
    fn wait_plant(&self, _: Duration, limit: Duration) -> Result<(), String> {
        let due = self.released.borrow().last().map_or(0, |t| t.release_ns + self.lag(t.tick));
        let until = self.now.get() + limit.as_nanos() as u64;
        self.now.set(due.min(until).max(self.now.get()));
        Ok(())
    }
    fn wait_commands(&self, _: Duration, limit: Duration) -> Result<(), String> {
        let next = self.inbox.borrow().iter().map(|c| c.stamp_ns).min();
        let until = self.now.get() + limit.as_nanos() as u64;
        self.now.set(next.map_or(until, |n| n.min(until)).max(self.now.get()));
        Ok(())
    }
}

struct FakeClock(Rc<Cell<u64>>);

struct FakeSchedule {
    now: Rc<Cell<u64>>,
    start: u64,
}

impl Clock for FakeClock {
    fn now_ns(&self) -> u64 {
        self.0.set(self.0.get() + 1);
        self.0.get()
    }
    fn sleep(&self, d: Duration) {
        self.0.set(self.0.get() + d.as_nanos() as u64);
    }
    fn schedule(&self, _: Duration, lead: Duration, _: WaitStrategy) -> Box<dyn Schedule> {
        Box::new(FakeSchedule { now: self.0.clone(), start: self.0.get() + lead.as_nanos() as u64 })
    }
}

impl Schedule for FakeSchedule {
    fn wait(&mut self, k: u64) -> u64 {
        let r = self.release(k);
        self.now.set(self.now.get().max(r));
        self.now.get() - r
    }
    fn release(&self, k: u64) -> u64 {
        self.start + k * PERIOD_NS
    }
    fn shift_after_overrun(&mut self, late: u64) -> bool {
        if late > PERIOD_NS {
            self.start += late;
            return true;
        }
        false
    }
}

fn config(mode: Mode, agents: usize, ticks: u64) -> LoopConfig {
    LoopConfig {
        mode,
        agents,
        ticks,
        period: Duration::from_nanos(PERIOD_NS),
        wait: WaitStrategy::Blocking,
        hold: HoldPolicy { hold_ticks: 2, readmit: Readmit::AfterInTime(5) },
        injections: Vec::new(),
        poll: Duration::ZERO,
    }
}

fn go(cfg: &LoopConfig, w: &World) -> LoopResult {
    let clock = FakeClock(w.now.clone());
    run(cfg, w, &mut Procs(w), &clock, &Progress::default()).unwrap()
}

fn prompt() -> Behaviour {
    Box::new(|_| Some(100_000))
}

#[test]
fn lockstep_applies_every_answer_from_tick_one() {
    let w = World::new(vec![prompt(), prompt(), prompt()]);
    let r = go(&config(Mode::Lockstep, 3, 10), &w);
    assert_eq!(r.ticks_done, 10);
    assert_eq!(w.masks(0), (0, 0));
    for k in 1..10 {
        assert_eq!(w.masks(k), (0b111, 0), "tick {k}");
    }
    assert!(r.faults.iter().all(Option::is_none));
    assert_eq!(r.end_to_end.count(), 10);
    assert_eq!(r.compute[2].count(), 10);
}

#[test]
fn lockstep_faults_a_dead_process_and_holds_it_safe_from_the_next_tick() {
    let mut w = World::new(vec![prompt(), prompt()]);
    w.deaths.push((5, 1));
    let r = go(&config(Mode::Lockstep, 2, 10), &w);
    assert_eq!(r.ticks_done, 10);
    assert_eq!(fault(&r, 1), Some((5, "process exited (killed)".into())));
    assert_eq!(w.masks(5), (0b11, 0), "its answer to tick 4 still applies");
    for k in 6..10 {
        assert_eq!(w.masks(k), (0b01, 0b10), "tick {k}");
    }
}

#[test]
fn lockstep_faults_a_silent_agent_after_the_silence_limit() {
    let w = World::new(vec![Box::new(|k| (k < 3).then_some(10))]);
    let t0 = w.now.get();
    let r = go(&config(Mode::Lockstep, 1, 6), &w);
    assert_eq!(r.ticks_done, 6, "the run goes on");
    assert_eq!(fault(&r, 0), Some((3, "no command for 2 s (stopped?)".into())));
    assert!(w.now.get() - t0 >= LOCKSTEP_SILENCE.as_nanos() as u64);
    assert_eq!(w.masks(4).1, 1);
}

#[test]
fn an_injected_kill_lands_before_its_tick_is_released() {
    let w = World::new(vec![prompt(), prompt()]);
    let mut cfg = config(Mode::Lockstep, 2, 8);
    cfg.injections = vec![(4, 0, libc::SIGKILL)];
    let r = go(&cfg, &w);
    assert_eq!(*w.signals.borrow(), vec![(4, 0, libc::SIGKILL)], "sent when 4 ticks had been released");
    assert_eq!(fault(&r, 0).map(|f| f.0), Some(4));
    assert_eq!(w.masks(4).0, 0b11, "its answer to tick 3 was in");
    assert_eq!(w.masks(5), (0b10, 0b01));
}

#[test]
fn the_run_ends_when_the_plant_dies() {
    // Answers take 2 ms: the children are looked after every few ticks.
    let mut w = World::new(vec![Box::new(|_| Some(2_000_000))]);
    w.core_dies_at = Some(20);
    let r = go(&config(Mode::Lockstep, 1, 100), &w);
    assert_eq!(r.plant_died.as_deref(), Some("plant exited"));
    let ticks_per_look = CHILD_LOOK_INTERVAL.as_nanos() as u64 / 2_000_000 + 1;
    assert!(r.ticks_done <= 20 + ticks_per_look, "stopped within a look of the death: {}", r.ticks_done);
    assert!(w.last_tick() <= 20 + ticks_per_look);
}

#[test]
fn a_stop_request_interrupts_between_ticks() {
    let mut w = World::new(vec![prompt()]);
    w.stop_at = Some(3);
    let r = go(&config(Mode::Lockstep, 1, 100), &w);
    assert!(r.interrupted);
    assert_eq!(r.ticks_done, 3);
}

/// Agent `i`'s fault as `(tick, why)`.
fn fault(r: &LoopResult, i: usize) -> Option<(u64, String)> {
    r.faults[i].as_ref().map(|f| (f.fault.tick, f.why.clone()))
}

#[test]
fn realtime_holds_late_answers_then_puts_the_agent_out_past_the_hold_budget() {
    // Agent 1 answers after 1.5 periods from tick 250 on: every answer misses its deadline.
    let late: Behaviour = Box::new(|k| Some(if k >= 250 { 1_500_000 } else { 100_000 }));
    let w = World::new(vec![prompt(), late]);
    let r = go(&config(Mode::Realtime, 2, 300), &w);
    assert_eq!(fault(&r, 1), None, "out for lateness is not a fault");
    assert_eq!(r.counts[1].benched, 1);
    assert_eq!(r.counts[1].readmitted, 0, "never in time again");
    // Misses 250 … 298 (the answer to 299 has no deadline in this run); each is also late.
    assert_eq!(r.counts[1].misses, 49);
    assert!(r.counts[1].late >= 48, "{:?}", r.counts[1]);
    // Over budget until it is out; then its misses no longer make every tick over budget.
    assert_eq!((r.over_budget, r.first_over), (3, Some(250)));
    assert!(r.faults[0].is_none());
    assert_eq!(r.counts[0].misses, 0);
    // Its late answers never applied: held at 251 and 252, out (safe) from 253 on.
    assert_eq!(w.masks(250), (0b11, 0));
    assert_eq!(w.masks(251), (0b01, 0));
    assert_eq!(w.masks(252), (0b01, 0));
    assert_eq!(w.masks(253), (0b01, 0b10));
    let t = w.released.borrow()[253];
    assert_eq!((t.out_mask, t.faulted_mask), (0b10, 0), "out, not faulted");
}

#[test]
fn realtime_readmits_an_agent_after_a_run_in_time() {
    // Late for ticks 250 … 259 (ten misses, past the budget of two), in time from 260 on.
    let late: Behaviour = Box::new(|k| Some(if (250..260).contains(&k) { 1_500_000 } else { 100_000 }));
    let w = World::new(vec![late]);
    let r = go(&config(Mode::Realtime, 1, 300), &w);
    assert_eq!((r.counts[0].benched, r.counts[0].readmitted), (1, 1));
    assert!(r.faults[0].is_none());
    // Out from the release of 253; answers to 260 … 264 in time re-admit it at the release of
    // 265 (in, still safe for that tick); 266 applies its answer to 265.
    assert_eq!(w.masks(253).1, 1);
    assert_eq!(w.masks(264), (0, 1));
    assert_eq!(w.masks(265), (0, 1));
    assert_eq!(w.released.borrow()[265].out_mask, 0);
    assert_eq!(w.masks(266), (1, 0));
}

#[test]
fn realtime_latched_policy_faults_past_the_hold_budget() {
    let late: Behaviour = Box::new(|k| Some(if k >= 250 { 1_500_000 } else { 100_000 }));
    let w = World::new(vec![prompt(), late]);
    let mut cfg = config(Mode::Realtime, 2, 300);
    cfg.hold.readmit = Readmit::Latched;
    let r = go(&cfg, &w);
    assert_eq!(fault(&r, 1), Some((252, "3 deadline misses in a row, past the hold budget (latched)".into())));
    assert_eq!(r.counts[1].misses, 3, "a faulted agent's misses are no longer counted");
    assert_eq!(w.masks(253), (0b01, 0b10));
}

#[test]
fn a_halted_controller_faults_its_agent_in_both_modes() {
    for mode in [Mode::Lockstep, Mode::Realtime] {
        let mut w = World::new(vec![prompt(), prompt()]);
        w.halts = Box::new(|i, k| u32::from(i == 1 && k >= 230));
        let r = go(&config(mode, 2, 260), &w);
        assert_eq!(fault(&r, 1), Some((230, "halted (reason 1)".into())), "{mode:?}");
        assert!(r.faults[0].is_none());
        assert_eq!(w.masks(231), (0b01, 0b10), "{mode:?}: its halting answer is not applied");
        let t = w.released.borrow()[231];
        assert_eq!((t.out_mask, t.faulted_mask), (0b10, 0b10), "{mode:?}");
    }
}

#[test]
fn a_pause_is_safe_for_one_tick_and_stays_in_in_both_modes() {
    for mode in [Mode::Lockstep, Mode::Realtime] {
        let mut w = World::new(vec![prompt(), prompt()]);
        // Agent 1 pauses (code 3) in its answers to 230 … 232.
        w.halts = Box::new(|i, k| if i == 1 && (230..233).contains(&k) { 3 } else { 0 });
        let r = go(&config(mode, 2, 260), &w);
        assert!(r.faults.iter().all(Option::is_none), "{mode:?}: a pause is no fault");
        assert_eq!(r.counts[1].paused, 3, "{mode:?}");
        assert_eq!(r.counts[1].misses, 0, "{mode:?}: a pause is an answer in time");
        for k in 231..234 {
            let t = w.released.borrow()[k];
            assert_eq!((t.apply_mask, t.safe_mask, t.out_mask), (0b01, 0b10, 0), "{mode:?} tick {k}");
        }
        assert_eq!(w.masks(234), (0b11, 0), "{mode:?}: commands apply again");
    }
}

#[test]
fn realtime_misses_in_the_grace_are_counted_but_fault_nobody() {
    // Late for ticks 110 … 150 (within the first 200), in time again afterwards.
    let late: Behaviour = Box::new(|k| Some(if (110..=150).contains(&k) { 1_500_000 } else { 100_000 }));
    let w = World::new(vec![late]);
    let r = go(&config(Mode::Realtime, 1, 400), &w);
    assert!(r.faults[0].is_none());
    assert_eq!(r.counts[0].misses, 41);
    assert_eq!(r.over_budget, 41);
    assert_eq!(w.masks(399).0, 1);
}

#[test]
fn realtime_warmup_runs_in_lockstep_and_is_never_a_miss() {
    // Slow answers (3 periods) during the 100 warm-up ticks are waited for.
    let slow: Behaviour = Box::new(|k| Some(if k < WARMUP_TICKS { 3_000_000 } else { 100_000 }));
    let w = World::new(vec![slow]);
    let r = go(&config(Mode::Realtime, 1, 150), &w);
    assert_eq!(r.counts[0].misses, 0);
    assert_eq!(r.wake.count(), 50, "only paced ticks are timed as wake-ups");
}

#[test]
fn a_stalled_scheduler_shifts_the_schedule() {
    let mut w = World::new(vec![prompt()]);
    // The machine stalls for 30 ms once, right after tick 150 is released.
    w.stall = Some((150, 30 * PERIOD_NS));
    let r = go(&config(Mode::Realtime, 1, 200), &w);
    assert_eq!(r.overruns, 1);
    assert!(r.shifted_ns >= 29 * PERIOD_NS);
    assert_eq!(r.counts[0].misses, 0, "the answer was stamped before the late release");
    assert!(r.faults[0].is_none(), "one stall of the scheduler is not the agent's fault");
}

#[test]
fn more_agents_than_the_tick_can_name_are_refused() {
    let w = World::new((0..65).map(|_| prompt()).collect());
    let clock = FakeClock(w.now.clone());
    let e = run(&config(Mode::Lockstep, 65, 1), &w, &mut Procs(&w), &clock, &Progress::default()).unwrap_err();
    assert!(matches!(e, LoopError::TooManyAgents(_)));
    assert!(w.released.borrow().is_empty());
}

#[test]
fn lockstep_with_every_agent_faulted_is_paced_by_the_plant() {
    // Both agents die at tick 3; the plant takes 3 ms per tick. No tick may be released before
    // the plant has taken the one before (a tick buffer would otherwise overflow and drop ticks).
    let mut w = World::new(vec![prompt(), prompt()]);
    w.deaths = vec![(3, 0), (3, 1)];
    w.plant_lag = 3_000_000;
    let r = go(&config(Mode::Lockstep, 2, 50), &w);
    assert_eq!(r.ticks_done, 50);
    assert!((0..2).all(|i| fault(&r, i).is_some_and(|f| f.0 == 3)));
    let released = w.released.borrow();
    for k in 1..released.len() {
        assert!(
            released[k].release_ns >= released[k - 1].release_ns + w.plant_lag,
            "tick {k} released before the plant took tick {}",
            k - 1
        );
    }
}

#[test]
fn lockstep_faults_a_frozen_agent_though_the_others_answer() {
    // Agent 1 freezes at tick 3 (alive, silent); agent 0 keeps answering. Before, the others'
    // answers restarted the silence clock, and the run waited for ever.
    let w = World::new(vec![prompt(), Box::new(|k| (k < 3).then_some(10))]);
    let r = go(&config(Mode::Lockstep, 2, 8), &w);
    assert_eq!(r.ticks_done, 8);
    assert_eq!(fault(&r, 1), Some((3, "no command for 2 s (stopped?)".into())));
    assert!(r.faults[0].is_none());
    assert_eq!(w.masks(5), (0b01, 0b10));
}

#[test]
fn a_stalled_plant_is_counted_and_the_agents_are_not_blamed() {
    // The plant takes 3 s for tick 4: the agents cannot answer before their sensing is out.
    let mut w = World::new(vec![prompt(), prompt()]);
    w.plant_stall = Some((4, 3_000_000_000));
    let r = go(&config(Mode::Lockstep, 2, 8), &w);
    assert_eq!(r.ticks_done, 8);
    assert!(r.faults.iter().all(Option::is_none), "{:?}", r.faults);
    assert_eq!(r.plant_stalls, 1);
}

#[test]
fn the_hold_policy_waits_for_the_warmup_and_the_grace() {
    let edge = WARMUP_TICKS + crate::timeouts::FAULT_GRACE_TICKS;
    let hold = HoldPolicy { hold_ticks: 3, readmit: Readmit::Latched };
    for (k, policy) in [(0, None), (WARMUP_TICKS, None), (edge, None), (edge + 1, Some(hold)), (u64::MAX, Some(hold))] {
        assert_eq!(hold_policy(k, hold), policy, "tick {k}");
    }
}
