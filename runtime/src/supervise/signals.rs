//! Ctrl-C and SIGTERM stop a run in order: the handler only raises a flag that the tick loop
//! reads; the loop then stops the children, flushes the record and removes shared memory.

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

pub fn install() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe {
            let mut act: libc::sigaction = std::mem::zeroed();
            act.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut act.sa_mask);
            libc::sigaction(sig, &act, std::ptr::null_mut());
        }
    }
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// A bus error in a process of ours is, in practice, a shared-memory page tmpfs could not back
/// (`/dev/shm` filled by someone else after the run's check): say so in one line, then die of
/// it as before (the reaper removes the run's files).
pub fn name_bus_errors(who: &'static str) {
    WHO.store(who.as_ptr() as *mut u8, Ordering::SeqCst);
    WHO_LEN.store(who.len(), Ordering::SeqCst);
    // SAFETY: the handler calls only write, signal and raise, which are async-signal-safe.
    unsafe {
        let mut act: libc::sigaction = std::mem::zeroed();
        act.sa_sigaction = on_bus_error as *const () as usize;
        libc::sigemptyset(&mut act.sa_mask);
        libc::sigaction(libc::SIGBUS, &act, std::ptr::null_mut());
    }
}

static WHO: std::sync::atomic::AtomicPtr<u8> = std::sync::atomic::AtomicPtr::new(std::ptr::null_mut());
static WHO_LEN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
const BUS_ERROR: &[u8] = b": killed by SIGBUS: a shared-memory page could not be backed (is /dev/shm full?)\n";

extern "C" fn on_bus_error(_: libc::c_int) {
    let (who, len) = (WHO.load(Ordering::SeqCst), WHO_LEN.load(Ordering::SeqCst));
    // SAFETY: `who` is a &'static str's bytes; write, signal and raise are async-signal-safe.
    unsafe {
        if !who.is_null() {
            libc::write(2, who as *const libc::c_void, len);
        }
        libc::write(2, BUS_ERROR.as_ptr() as *const libc::c_void, BUS_ERROR.len());
        libc::signal(libc::SIGBUS, libc::SIG_DFL);
        libc::raise(libc::SIGBUS);
    }
}

#[cfg(test)]
mod tests {
    /// In a child (this test binary run again, for this test only): the handler names the bus
    /// error in one line on stderr, and the process still dies of SIGBUS.
    #[test]
    fn a_bus_error_is_named_in_one_line_and_still_kills() {
        const CHILD: &str = "COHORT_TEST_RAISE_SIGBUS";
        if std::env::var_os(CHILD).is_some() {
            super::name_bus_errors("test-child");
            // SAFETY: raising a signal in this process, which is meant to die of it.
            unsafe { libc::raise(libc::SIGBUS) };
            unreachable!("SIGBUS did not end the process");
        }
        use std::os::unix::process::ExitStatusExt;
        let exe = std::env::current_exe().unwrap();
        let name = "supervise::signals::tests::a_bus_error_is_named_in_one_line_and_still_kills";
        let out =
            std::process::Command::new(exe).args([name, "--exact", "--nocapture", "--test-threads", "1"]).env(CHILD, "1").output().unwrap();
        assert_eq!(out.status.signal(), Some(libc::SIGBUS), "{out:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        let named: Vec<&str> = stderr.lines().filter(|l| l.contains("SIGBUS")).collect();
        assert_eq!(named, ["test-child: killed by SIGBUS: a shared-memory page could not be backed (is /dev/shm full?)"], "{stderr}");
    }
}
