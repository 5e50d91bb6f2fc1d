//! The run's shared memory outlives no ending of its supervisor: a small process, in a session
//! of its own (Ctrl-C, `timeout` and a killed process group pass it by), waits for the
//! supervisor to end and removes what it left. A clean supervisor cleans up itself and then
//! dismisses the reaper; after SIGKILL, a panic or an OOM kill, the reaper does it at once,
//! instead of waiting for the next launch (which still removes what a power cut left).

use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// How long the reaper lets the run's children die (the kernel kills them with the
/// supervisor through their parent-death signal) before it removes their files.
pub const CHILDREN_GONE_WAIT: Duration = Duration::from_millis(300);

/// The supervisor's handle on its reaper.
pub struct Reaper {
    child: Child,
}

impl Reaper {
    /// Starts `exe args…` (the reaper role) in a new session, told this process's pid.
    pub fn start(args: &[String]) -> Result<Reaper, std::io::Error> {
        use std::os::unix::process::CommandExt;
        let exe = std::env::current_exe()?;
        let mut cmd = Command::new(exe);
        cmd.args(args).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::inherit());
        // SAFETY: setsid is async-signal-safe and touches only the child.
        unsafe {
            cmd.pre_exec(|| if libc::setsid() < 0 { Err(std::io::Error::last_os_error()) } else { Ok(()) });
        }
        Ok(Reaper { child: cmd.spawn()? })
    }

    /// The supervisor has cleaned up: the reaper has nothing to do.
    pub fn dismiss(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Blocks until process `pid` has ended (at once if it already has). Uses a pidfd, so the
/// reaper sleeps in the kernel and a recycled pid cannot fool it.
pub fn wait_for_end(pid: u32) -> Result<(), std::io::Error> {
    // SAFETY: pidfd_open takes a pid and flags; the descriptor is closed below.
    let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, pid as libc::pid_t, 0) } as libc::c_int;
    if fd < 0 {
        let e = std::io::Error::last_os_error();
        return if e.raw_os_error() == Some(libc::ESRCH) { Ok(()) } else { Err(e) };
    }
    let mut p = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    let result = loop {
        // SAFETY: one pollfd we own; -1 waits without a timeout.
        let r = unsafe { libc::poll(&mut p, 1, -1) };
        if r > 0 {
            break Ok(());
        }
        let e = std::io::Error::last_os_error();
        if r < 0 && e.kind() != std::io::ErrorKind::Interrupted {
            break Err(e);
        }
    };
    // SAFETY: closing the descriptor opened above.
    unsafe { libc::close(fd) };
    result
}

/// The reaper's life: wait for `supervisor`, give its children a moment to go, remove the
/// files of `prefix`. Returns how many it removed.
pub fn reap(supervisor: u32, prefix: &str) -> Result<usize, std::io::Error> {
    // Started by the supervisor: if our parent is someone else, it has already gone.
    // SAFETY: getppid cannot fail.
    if unsafe { libc::getppid() } as u32 == supervisor {
        wait_for_end(supervisor)?;
    }
    std::thread::sleep(CHILDREN_GONE_WAIT);
    Ok(crate::cleanup::remove_prefix(prefix))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_end_of_a_process_is_seen_and_a_gone_one_is_not_waited_for() {
        let mut child = Command::new("sleep").arg("0.2").spawn().unwrap();
        let t = std::time::Instant::now();
        let pid = child.id();
        let waiter = std::thread::spawn(move || wait_for_end(pid));
        child.wait().unwrap();
        waiter.join().unwrap().unwrap();
        assert!(t.elapsed() >= Duration::from_millis(150), "{:?}", t.elapsed());
        // A pid above pid_max is no process.
        wait_for_end(4_194_999).unwrap();
    }
}
