//! The run's processes: starting and watching them, stopping them on a signal, and the
//! scheduler's view of them and of its ports.

mod children;
pub mod reaper;
pub mod signals;

pub use children::{why as describe_spawn_error, ChildProc, SpawnError};

use crate::ipc::{Inlet, IpcError, Outlet};
use crate::scheduler::ports::{Processes, TickPorts};
use cohort_msgs::{CommandMsg, PlantMsg, TickMsg};
use std::time::Duration;

/// How a process ended, in words: `killed by SIGKILL`, `exited with status 3`.
pub fn describe_exit(status: &std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exited with status {code}"),
        // A bus error in a child of ours is, in practice, a shared-memory page that tmpfs
        // could not back: say so, with what is left there.
        (None, Some(libc::SIGBUS)) => format!(
            "killed by SIGBUS: a shared-memory page could not be backed; {} has {} free",
            crate::cleanup::SHM,
            crate::resources::shm_free(std::path::Path::new(crate::cleanup::SHM))
                .map_or("unknown".into(), |l| crate::resources::bytes(l.free))
        ),
        (None, Some(sig)) => format!("killed by {}", signal_name(sig)),
        _ => format!("{status}"),
    }
}

/// The usual name of a signal number (`SIGKILL`), or its number.
pub fn signal_name(sig: i32) -> String {
    let name = match sig {
        libc::SIGHUP => "SIGHUP",
        libc::SIGINT => "SIGINT",
        libc::SIGQUIT => "SIGQUIT",
        libc::SIGILL => "SIGILL",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGKILL => "SIGKILL",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGTERM => "SIGTERM",
        _ => return format!("signal {sig}"),
    };
    name.to_string()
}

/// The plant/IO processes (`core`: the run cannot go on without them) and the agents.
pub struct RunProcesses<'a> {
    pub core: &'a mut [ChildProc],
    pub agents: &'a mut [ChildProc],
}

impl Processes for RunProcesses<'_> {
    fn agent_alive(&mut self, i: usize) -> bool {
        self.agents[i].alive()
    }
    fn signal_agent(&mut self, i: usize, signal: i32) {
        self.agents[i].signal(signal);
    }
    fn agent_exit(&mut self, i: usize) -> String {
        self.agents[i].exited.map_or("status unknown".into(), |s| describe_exit(&s))
    }
    fn core_exited(&mut self, tick: u64) -> Option<String> {
        let c = self.core.iter_mut().find_map(|c| (!c.alive()).then_some(c))?;
        let how = c.exited.map_or("ended".into(), |s| describe_exit(&s));
        Some(format!("{} process {how} at tick {tick}: {}", c.role, c.last_words()))
    }
    fn stop_requested(&self) -> bool {
        signals::stop_requested()
    }
}

/// The scheduler's iceoryx2 ports.
pub struct SchedulerPorts<'a> {
    ticks: &'a Outlet<TickMsg>,
    commands: &'a Inlet<CommandMsg>,
    /// The plant's state, when the run has a plant: lock-step waits for it too.
    plant: Option<&'a Inlet<PlantMsg>>,
    /// The newest tick the plant has published its state for.
    plant_seen: std::cell::Cell<Option<u64>>,
}

impl<'a> SchedulerPorts<'a> {
    pub fn new(ticks: &'a Outlet<TickMsg>, commands: &'a Inlet<CommandMsg>, plant: Option<&'a Inlet<PlantMsg>>) -> Self {
        SchedulerPorts { ticks, commands, plant, plant_seen: Default::default() }
    }
}

impl TickPorts for SchedulerPorts<'_> {
    type Error = IpcError;
    fn release(&self, tick: &TickMsg) -> Result<(), IpcError> {
        self.ticks.send_with(|t| *t = *tick)
    }
    fn drain_commands(&self, each: &mut dyn FnMut(&CommandMsg)) -> Result<(), IpcError> {
        self.commands.drain(each).map(|_| ())
    }
    fn wait_commands(&self, poll: Duration, limit: Duration) -> Result<(), IpcError> {
        self.commands.wait_polling_first(poll, Some(limit))
    }
    fn wait_plant(&self, poll: Duration, limit: Duration) -> Result<(), IpcError> {
        match self.plant {
            Some(p) => p.wait_polling_first(poll, Some(limit)),
            None => Ok(()),
        }
    }
    fn plant_reached(&self, tick: u64) -> Result<bool, IpcError> {
        let Some(p) = self.plant else { return Ok(true) };
        let mut seen = self.plant_seen.get();
        p.drain(|m| seen = Some(seen.map_or(m.tick, |s| s.max(m.tick))))?;
        self.plant_seen.set(seen);
        Ok(seen.is_some_and(|s| s >= tick))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::process::ExitStatusExt;

    #[test]
    fn exits_are_described_in_words() {
        assert_eq!(describe_exit(&std::process::ExitStatus::from_raw(9)), "killed by SIGKILL");
        // A bus error is named with its likely cause and what /dev/shm has left.
        let bus = describe_exit(&std::process::ExitStatus::from_raw(7));
        assert!(
            bus.starts_with("killed by SIGBUS: a shared-memory page could not be backed; /dev/shm has ") && bus.ends_with(" free"),
            "{bus}"
        );
        assert_eq!(describe_exit(&std::process::ExitStatus::from_raw(3 << 8)), "exited with status 3");
        assert_eq!(signal_name(64), "signal 64");
    }
}
