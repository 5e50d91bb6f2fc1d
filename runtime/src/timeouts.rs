//! Every time limit of the runtime, in one place, with the reason for its value.

use std::time::Duration;

/// Real time starts after this many ticks run in lock-step: the first ticks of every process
/// are slow (cold caches, first page faults, first samples), and a control loop would be
/// started in a safe state anyway.
pub const WARMUP_TICKS: u64 = 100;
/// Real time: misses are counted from the warm-up on, but fault nobody for this many more ticks.
pub const FAULT_GRACE_TICKS: u64 = 100;
/// Lock-step: an agent that answers nothing for this long is faulted (stopped or hung).
pub const LOCKSTEP_SILENCE: Duration = Duration::from_secs(2);
/// Lock-step: how long a role waits for a sample the scheduler has already seen. As long as
/// the scheduler waits for an agent, so that a stall can never change what a tick applies.
pub const LOCKSTEP_SEEN_SAMPLE_WAIT: Duration = LOCKSTEP_SILENCE;
/// Real time: how long a role waits for a sample the scheduler has already seen before going
/// on without it (delivery to subscribers is one after another).
pub const REALTIME_SEEN_SAMPLE_WAIT: Duration = Duration::from_millis(5);
/// How often the scheduler looks after its children (a `wait4` per child per look).
pub const CHILD_LOOK_INTERVAL: Duration = Duration::from_millis(10);
/// Lock-step: the longest the scheduler sleeps on an event before looking after its children.
pub const LOCKSTEP_WAKE_LIMIT: Duration = Duration::from_millis(50);
/// Real time: the first paced tick is released this long after the warm-up, so the first
/// wait is a whole one. (A wake-up later than one period shifts the schedule by its lateness
/// instead of bursting to catch up: `Pacer::shift_after_overrun`.)
pub const SCHEDULE_LEAD: Duration = Duration::from_millis(5);
/// How often the launch's progress line is refreshed on a terminal.
pub const PROGRESS_INTERVAL: Duration = Duration::from_millis(500);
/// Lock-step: a process killed by the scenario is reaped for at most this long before the
/// next tick is released, so it cannot answer it.
pub const KILL_REAP_WAIT: Duration = Duration::from_secs(1);
/// How long the plant or IO process may go without writing anything after the run stops
/// before it is killed (while its record grows, it is waited for).
pub const CORE_FINISH_WAIT: Duration = Duration::from_secs(10);
/// The longest the plant or IO process is waited for after the run stops, progress or not.
pub const CORE_FINISH_LIMIT: Duration = Duration::from_secs(600);
/// How long an agent may take to exit after the run stops.
pub const AGENT_FINISH_WAIT: Duration = Duration::from_secs(2);
/// How long a role may take to start and say it is ready (plus the devices' start-up time).
pub const READY_WAIT: Duration = Duration::from_secs(20);
/// How long one wait on an event lasts at most before a loop looks at its deadline again
/// (waits for device readings and for the plant's state).
pub const WAIT_SLICE: Duration = Duration::from_millis(10);
/// Lock-step: how long the plant and the IO process wait for a device's answer; as long as the
/// scheduler waits for an agent. Device supervision timeouts are at least this long too.
pub const LOCKSTEP_DEVICE_WAIT: Duration = LOCKSTEP_SILENCE;
/// How long reading a Net F/T's calibration (HTTP or TCP) may take at start-up.
pub const CALIBRATION_WAIT: Duration = Duration::from_secs(2);
/// The supervisor's look at its children while they start: each wait on the ready event.
pub const READY_SLICE: Duration = Duration::from_millis(20);
/// Time for a child's stderr forwarder to catch its last words before they are reported.
pub const LAST_WORDS_WAIT: Duration = Duration::from_millis(50);
/// How often a child that was asked to finish is looked at.
pub const FINISH_POLL: Duration = Duration::from_millis(5);
/// Lock-step: how often a killed process is looked at while it is reaped.
pub const REAP_POLL: Duration = Duration::from_micros(200);
