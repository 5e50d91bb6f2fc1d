//! Sleep until a descriptor is readable or a deadline passes, with nanosecond resolution
//! (`ppoll`; `poll` and iceoryx2 timeouts round to milliseconds).

use std::os::fd::RawFd;
use std::time::Instant;

/// Blocks until one of `fds` is readable (`true`) or `deadline` passes (`false`). An
/// interrupted wait returns `false` too; the caller checks its own condition again.
pub fn wait_readable(fds: &[RawFd], deadline: Instant) -> bool {
    let now = Instant::now();
    if now >= deadline || fds.is_empty() {
        return false;
    }
    let left = deadline - now;
    let mut pfds = [libc::pollfd { fd: -1, events: libc::POLLIN, revents: 0 }; 4];
    let n = fds.len().min(pfds.len());
    for (p, &fd) in pfds.iter_mut().zip(fds) {
        p.fd = fd;
    }
    let ts = libc::timespec { tv_sec: left.as_secs() as libc::time_t, tv_nsec: left.subsec_nanos() as libc::c_long };
    // SAFETY: `n` valid pollfds in a live array, a valid timespec, no signal mask.
    let r = unsafe { libc::ppoll(pfds.as_mut_ptr(), n as libc::nfds_t, &ts, std::ptr::null()) };
    r > 0
}
