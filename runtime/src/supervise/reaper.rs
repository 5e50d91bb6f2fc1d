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

/// A handle on a process that cannot be fooled by a recycled pid, where the kernel has pidfds
/// (Linux 5.3 on, and not blocked by a seccomp filter).
struct PidFd(libc::c_int);

impl PidFd {
    /// `Ok(None)`: the process has already gone.
    fn open(pid: u32) -> Result<Option<PidFd>, std::io::Error> {
        // SAFETY: pidfd_open takes a pid and flags; the descriptor is owned by the result.
        let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, pid as libc::pid_t, 0) } as libc::c_int;
        if fd >= 0 {
            return Ok(Some(PidFd(fd)));
        }
        let e = std::io::Error::last_os_error();
        if e.raw_os_error() == Some(libc::ESRCH) {
            Ok(None)
        } else {
            Err(e)
        }
    }

    /// Sleeps in the kernel until the process ends.
    fn wait(&self) -> Result<(), std::io::Error> {
        let mut p = libc::pollfd { fd: self.0, events: libc::POLLIN, revents: 0 };
        loop {
            // SAFETY: one pollfd we own; -1 waits without a timeout.
            let r = unsafe { libc::poll(&mut p, 1, -1) };
            if r > 0 {
                return Ok(());
            }
            let e = std::io::Error::last_os_error();
            if r < 0 && e.kind() != std::io::ErrorKind::Interrupted {
                return Err(e);
            }
        }
    }
}

impl Drop for PidFd {
    fn drop(&mut self) {
        // SAFETY: closing the descriptor this handle owns.
        unsafe { libc::close(self.0) };
    }
}

/// How often the reaper looks at its parent where there is no pidfd.
const PARENT_POLL: Duration = Duration::from_millis(100);

/// Blocks until `supervisor`, the parent of this process, has ended (at once if it already
/// has). With a pidfd the reaper sleeps in the kernel; without one it sees its parent change
/// (a child is handed to another process when its parent dies).
pub fn wait_for_parent(supervisor: u32) -> Result<(), std::io::Error> {
    // SAFETY: getppid cannot fail.
    let parent = || unsafe { libc::getppid() } as u32;
    // Opened first, then checked: a pid recycled before the open cannot be the one watched,
    // since our parent is still the supervisor after it.
    let fd = PidFd::open(supervisor);
    if parent() != supervisor {
        return Ok(());
    }
    match fd {
        Ok(Some(fd)) => fd.wait(),
        Ok(None) => Ok(()),
        Err(_) => {
            while parent() == supervisor {
                std::thread::sleep(PARENT_POLL);
            }
            Ok(())
        }
    }
}

/// The reaper's life: wait for `supervisor`, give its children a moment to go, remove the
/// files of `prefix`. Returns how many it removed.
pub fn reap(supervisor: u32, prefix: &str) -> Result<usize, std::io::Error> {
    wait_for_parent(supervisor)?;
    std::thread::sleep(CHILDREN_GONE_WAIT);
    Ok(crate::cleanup::remove_prefix(prefix))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_end_of_a_process_is_seen_and_a_gone_one_is_not_waited_for() {
        let mut child = Command::new("sleep").arg("30").spawn().unwrap();
        let fd = PidFd::open(child.id()).unwrap().expect("a live child");
        // The waiter must sleep while the child lives, and wake when it ends (killed here, so
        // no timing of a loaded machine matters).
        let waiter = std::thread::spawn(move || fd.wait().unwrap());
        std::thread::sleep(Duration::from_millis(200));
        assert!(!waiter.is_finished(), "returned while the child lived");
        child.kill().unwrap();
        child.wait().unwrap();
        waiter.join().unwrap();
        // A pid above pid_max is no process; nor is our parent a process we did not name.
        assert!(PidFd::open(4_194_999).unwrap().is_none());
        let t = std::time::Instant::now();
        wait_for_parent(4_194_999).unwrap();
        assert!(t.elapsed() < Duration::from_secs(1), "waited {:?} for no process", t.elapsed());
    }
}
