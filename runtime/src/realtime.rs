//! Real-time set-up of a process: lock memory, raise to `SCHED_FIFO`, pin to a core. Each step
//! is applied where permitted; where not (no root, no rtprio limit, one core), the reason is
//! returned once for the caller to report, and the run carries on at normal priority.

/// A real-time set-up step the operating system refused (the run carries on without it).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    #[error("mlockall: {0}")]
    LockMemory(String),
    #[error("SCHED_FIFO {priority}: {reason} (needs root or an rtprio limit: ulimit -r)")]
    Priority { priority: i32, reason: String },
    #[error("pinning to CPU {0} refused")]
    Pinning(usize),
    #[error("no CPU {cpu} (this machine has {cores})")]
    NoSuchCpu { cpu: usize, cores: usize },
    #[error("/dev/cpu_dma_latency: {0}")]
    WakeLatency(String),
}

/// What was asked of the operating system and what it granted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RealtimeReport {
    pub locked_memory: Result<(), Refusal>,
    pub priority: Option<Result<i32, Refusal>>,
    pub cpu: Option<Result<usize, Refusal>>,
}

impl Default for RealtimeRequest {
    fn default() -> Self {
        RealtimeRequest { lock_memory: true, priority: None, cpu: None }
    }
}

/// What a process would like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealtimeRequest {
    pub lock_memory: bool,
    /// `SCHED_FIFO` priority 1–99.
    pub priority: Option<i32>,
    pub cpu: Option<usize>,
}

fn errno() -> String {
    std::io::Error::last_os_error().to_string()
}

/// The CPUs this process may run on (its affinity mask), by id.
pub fn cpu_ids() -> Vec<usize> {
    core_affinity::get_core_ids().unwrap_or_default().into_iter().map(|c| c.id).collect()
}

/// Applies `req` to the calling thread (and, for memory, the whole process).
pub fn apply(req: &RealtimeRequest) -> RealtimeReport {
    let locked_memory = if req.lock_memory {
        // SAFETY: mlockall takes flags only; failure is reported, not fatal.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            Ok(())
        } else {
            Err(Refusal::LockMemory(errno()))
        }
    } else {
        Ok(())
    };
    let priority = req.priority.map(|prio| {
        let param = libc::sched_param { sched_priority: prio };
        // SAFETY: valid sched_param for the calling thread (pid 0).
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
            Ok(prio)
        } else {
            Err(Refusal::Priority { priority: prio, reason: errno() })
        }
    });
    let cpu = req.cpu.map(|cpu| {
        let cores = core_affinity::get_core_ids().unwrap_or_default();
        match cores.iter().find(|c| c.id == cpu) {
            Some(&c) if core_affinity::set_for_current(c) => Ok(cpu),
            Some(_) => Err(Refusal::Pinning(cpu)),
            None => Err(Refusal::NoSuchCpu { cpu, cores: cores.len() }),
        }
    });
    RealtimeReport { locked_memory, priority, cpu }
}

impl RealtimeReport {
    /// One line per refusal, for the single report a run gives.
    pub fn refusals(&self) -> Vec<Refusal> {
        let mut v = Vec::new();
        if let Err(e) = &self.locked_memory {
            v.push(e.clone());
        }
        if let Some(Err(e)) = &self.priority {
            v.push(e.clone());
        }
        if let Some(Err(e)) = &self.cpu {
            v.push(e.clone());
        }
        v
    }
}

/// The calling thread back to normal scheduling: for a process's work after its real-time
/// loop (finishing a record, reports), which must not hold a CPU at a real-time priority
/// while others still have deadlines (the IO process's orderly end). Other threads keep
/// theirs. Failure is harmless (the thread stays as it was) and returned.
pub fn leave_realtime() -> Result<(), i32> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: valid sched_param for the calling thread (pid 0).
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error().raw_os_error().unwrap_or(0))
    }
}

/// Asks the kernel to keep CPUs out of deep idle states while the returned file stays open
/// (PM QoS: `/dev/cpu_dma_latency` = 0 µs), as cyclictest does: waking an idle core from a
/// deep C-state costs tens of microseconds. `Err` says why it was not possible.
pub fn hold_low_wake_latency() -> Result<std::fs::File, Refusal> {
    use std::io::Write;
    let why = |e: std::io::Error| Refusal::WakeLatency(e.to_string());
    let mut f = std::fs::OpenOptions::new().write(true).open("/dev/cpu_dma_latency").map_err(why)?;
    f.write_all(&0i32.to_ne_bytes()).map_err(why)?;
    Ok(f)
}
