//! What a run needs of the machine (tasks, shared memory, memory) and what the machine has,
//! compared before anything starts: a run that cannot fit is refused with one line per
//! resource, instead of dying of SIGBUS or a failed spawn half-way through start-up.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The processes of a run, as the supervisor will start them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunShape {
    pub agents: usize,
    /// A plant process (every mode but hardware-only IO).
    pub plant: bool,
    /// An IO process serving devices.
    pub io_process: bool,
    /// A live WebSocket view (a server thread in the plant, one more per client).
    pub live: bool,
}

/// What a run will use, at most (the figures printed with the run plan and kept in
/// timing.json, beside what was used).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Needs {
    /// Processes: the supervisor, its reaper, the plant, the IO process, the agents.
    pub processes: u64,
    /// Tasks (processes and their threads): what `pids.max` and `RLIMIT_NPROC` count.
    pub tasks: u64,
    /// Bytes of shared memory in `/dev/shm` (iceoryx2's segments and their management).
    pub shm_bytes: u64,
    /// Bytes of resident memory, all processes together.
    pub memory_bytes: u64,
}

const MIB: u64 = 1 << 20;

impl Needs {
    /// The needs of `shape`. Shared memory follows a fit to what iceoryx2 0.10 allocates for
    /// this runtime's services (measured in whole pages for 2 to 64 agents, within 1.3 %:
    /// 3.7 MB + 80 kB·n + 13 kB·n², the plant's state reaching every agent), with a quarter
    /// more as margin; every launch reports what it really used beside it. Tasks and memory
    /// are the threads and resident sizes seen per role, rounded up.
    pub fn of(shape: &RunShape) -> Needs {
        let n = shape.agents as u64;
        let children = n + u64::from(shape.plant) + u64::from(shape.io_process);
        let fit = 3_710_000 + 81_000 * n + 13_100 * n * n + if shape.io_process { 180_000 } else { 0 };
        // Supervisor: main, progress and one stderr forwarder per child; the plant: loop,
        // record writer, checkpoint, simulated devices, live server and its clients.
        let supervisor_tasks = 4 + children;
        let plant_tasks = if shape.plant { 8 + if shape.live { 8 } else { 0 } } else { 0 };
        let io_tasks = if shape.io_process { 4 } else { 0 };
        Needs {
            processes: 2 + children,
            tasks: supervisor_tasks + 1 + plant_tasks + io_tasks + 2 * n,
            shm_bytes: fit + fit / 4,
            memory_bytes: 64 * MIB + if shape.plant { 64 * MIB } else { 0 } + if shape.io_process { 32 * MIB } else { 0 } + 16 * MIB * n,
        }
    }

    /// One line for the run plan: what the run will take.
    pub fn describe(&self) -> String {
        format!(
            "{} processes, at most {} tasks, {} of shared memory, about {} of memory",
            self.processes,
            self.tasks,
            bytes(self.shm_bytes),
            bytes(self.memory_bytes)
        )
    }
}

/// What the machine has left, each with where it was read (for the error).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Machine {
    /// Free bytes in the shared-memory file system.
    pub shm_free: Option<Limit>,
    /// Tasks that may still be created, by the tightest of the limits that apply.
    pub tasks_free: Option<Limit>,
    /// Bytes of memory available, by the tightest of the limits that apply.
    pub memory_free: Option<Limit>,
}

/// A quantity left and the limit it comes from (`/dev/shm`, `pids.max of /sys/fs/cgroup/…`).
#[derive(Debug, Clone, PartialEq)]
pub struct Limit {
    pub free: u64,
    pub source: String,
}

/// A resource the run needs more of than the machine has.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Shortage {
    #[error("shared memory: the run needs {} in {}, which has {} free (end what holds it, or remount it larger: mount -o remount,size=… /dev/shm)", bytes(*.need), .by, bytes(*.free))]
    SharedMemory { need: u64, free: u64, by: String },
    #[error("processes: the run needs {need} tasks (its processes and their threads); {by} leaves room for {free}")]
    Tasks { need: u64, free: u64, by: String },
    #[error("memory: the run needs about {}; {} has {} available", bytes(*.need), .by, bytes(*.free))]
    Memory { need: u64, free: u64, by: String },
}

/// Every resource `needs` exceeds on `machine` (empty: the run fits). A limit that could not
/// be read is not held against the run.
pub fn shortages(needs: &Needs, machine: &Machine) -> Vec<Shortage> {
    let mut out = Vec::new();
    if let Some(l) = machine.shm_free.as_ref().filter(|l| l.free < needs.shm_bytes) {
        out.push(Shortage::SharedMemory { need: needs.shm_bytes, free: l.free, by: l.source.clone() });
    }
    if let Some(l) = machine.tasks_free.as_ref().filter(|l| l.free < needs.tasks) {
        out.push(Shortage::Tasks { need: needs.tasks, free: l.free, by: l.source.clone() });
    }
    if let Some(l) = machine.memory_free.as_ref().filter(|l| l.free < needs.memory_bytes) {
        out.push(Shortage::Memory { need: needs.memory_bytes, free: l.free, by: l.source.clone() });
    }
    out
}

/// Bytes in the largest binary unit that keeps a whole number in front: `3.9 MiB`.
pub fn bytes(b: u64) -> String {
    match b {
        b if b >= 1 << 30 => format!("{:.1} GiB", b as f64 / (1u64 << 30) as f64),
        b if b >= MIB => format!("{:.1} MiB", b as f64 / MIB as f64),
        b if b >= 1 << 10 => format!("{:.1} KiB", b as f64 / 1024.0),
        b => format!("{b} B"),
    }
}

impl Machine {
    /// Reads this machine's limits: `/dev/shm`'s free space; tasks by the pids cgroup, the
    /// kernel's `threads-max` and, for a user other than root, `RLIMIT_NPROC`; memory by
    /// `MemAvailable` and the memory cgroup.
    pub fn probe() -> Machine {
        Machine { shm_free: shm_free(Path::new(crate::cleanup::SHM)), tasks_free: tasks_free(), memory_free: memory_free() }
    }
}

/// Free bytes on the file system holding `dir`, for an unprivileged writer.
pub fn shm_free(dir: &Path) -> Option<Limit> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs writes into the zeroed struct we own; the path is NUL-terminated.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
        return None;
    }
    Some(Limit { free: s.f_bavail as u64 * s.f_frsize as u64, source: dir.display().to_string() })
}

fn tightest(limits: impl IntoIterator<Item = Option<Limit>>) -> Option<Limit> {
    limits.into_iter().flatten().min_by_key(|l| l.free)
}

fn read_u64(path: &Path) -> Option<u64> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

/// The directory of this process's cgroup for `controller` (v1: a hierarchy of its own; v2:
/// the unified one), where it can be found.
fn cgroup_dir(controller: &str) -> Option<PathBuf> {
    let text = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    for line in text.lines() {
        let mut parts = line.splitn(3, ':');
        let (_, list, path) = (parts.next()?, parts.next()?, parts.next()?);
        let rel = path.trim_start_matches('/');
        let base = if list.split(',').any(|c| c == controller) {
            PathBuf::from("/sys/fs/cgroup").join(controller)
        } else if list.is_empty() {
            PathBuf::from("/sys/fs/cgroup")
        } else {
            continue;
        };
        let limit_file = if controller == "pids" {
            "pids.max"
        } else if list.is_empty() {
            "memory.max"
        } else {
            "memory.limit_in_bytes"
        };
        // Inside a cgroup namespace the path is relative to a root that is mounted as `base`.
        for dir in [base.join(rel), base.clone()] {
            if dir.join(limit_file).exists() {
                return Some(dir);
            }
        }
    }
    None
}

fn tasks_free() -> Option<Limit> {
    let cgroup = cgroup_dir("pids").and_then(|dir| {
        let max = read_u64(&dir.join("pids.max"))?; // "max" (no limit) does not parse
        let current = read_u64(&dir.join("pids.current"))?;
        Some(Limit { free: max.saturating_sub(current), source: format!("pids.max of {}", dir.display()) })
    });
    // /proc/loadavg's fourth field is running/total tasks.
    let kernel = (|| {
        let max = read_u64(Path::new("/proc/sys/kernel/threads-max"))?;
        let load = std::fs::read_to_string("/proc/loadavg").ok()?;
        let total: u64 = load.split_whitespace().nth(3)?.split('/').nth(1)?.parse().ok()?;
        Some(Limit { free: max.saturating_sub(total), source: "kernel.threads-max".into() })
    })();
    tightest([cgroup, kernel, nproc_free()])
}

/// `RLIMIT_NPROC` counts the tasks of the real user; root is not held to it.
fn nproc_free() -> Option<Limit> {
    // SAFETY: getuid and getrlimit only read process state into the struct we own.
    let uid = unsafe { libc::getuid() };
    let mut r: libc::rlimit = unsafe { std::mem::zeroed() };
    if uid == 0 || unsafe { libc::getrlimit(libc::RLIMIT_NPROC, &mut r) } != 0 || r.rlim_cur == libc::RLIM_INFINITY {
        return None;
    }
    let mut used = 0u64;
    for e in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(status) = std::fs::read_to_string(e.path().join("status")) else { continue };
        let field =
            |name: &str| status.lines().find_map(|l| l.strip_prefix(name)).and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok());
        if field("Uid:") == Some(uid as u64) {
            used += field("Threads:").unwrap_or(1);
        }
    }
    Some(Limit { free: (r.rlim_cur as u64).saturating_sub(used), source: format!("ulimit -u ({})", r.rlim_cur) })
}

fn memory_free() -> Option<Limit> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
        let kb: u64 = m.lines().find_map(|l| l.strip_prefix("MemAvailable:"))?.split_whitespace().next()?.parse().ok()?;
        Some(Limit { free: kb * 1024, source: "MemAvailable of /proc/meminfo".into() })
    });
    let cgroup = cgroup_dir("memory").and_then(|dir| {
        let (max, current) = if dir.join("memory.max").exists() {
            (read_u64(&dir.join("memory.max"))?, read_u64(&dir.join("memory.current"))?)
        } else {
            (read_u64(&dir.join("memory.limit_in_bytes"))?, read_u64(&dir.join("memory.usage_in_bytes"))?)
        };
        Some(Limit { free: max.saturating_sub(current), source: format!("the memory cgroup {}", dir.display()) })
    });
    tightest([meminfo, cgroup])
}

/// Bytes of shared memory the run with `prefix` holds now (its files in `/dev/shm`), to set
/// beside what was planned.
pub fn shm_used(prefix: &str) -> u64 {
    let Ok(rd) = std::fs::read_dir(crate::cleanup::SHM) else { return 0 };
    rd.flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
        .filter_map(|e| e.metadata().ok())
        .map(|m| {
            use std::os::unix::fs::MetadataExt;
            m.len().max(m.blocks() * 512)
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limit(free: u64, source: &str) -> Option<Limit> {
        Some(Limit { free, source: source.into() })
    }

    #[test]
    fn needs_grow_with_the_agents() {
        let shape = |agents| RunShape { agents, plant: true, io_process: false, live: false };
        let (two, eight, max) = (Needs::of(&shape(2)), Needs::of(&shape(8)), Needs::of(&shape(64)));
        assert_eq!(two.processes, 5, "supervisor, reaper, plant and two agents");
        assert!(two.shm_bytes < eight.shm_bytes && eight.shm_bytes < max.shm_bytes);
        // What launches used (lock-step rings, whole pages), under the plan and within its margin.
        for (plan, used) in [(two, 3_964_928), (eight, 5_128_192), (max, 62_095_360)] {
            assert!((used..used * 3 / 2).contains(&plan.shm_bytes), "{} for {used}", plan.shm_bytes);
        }
        assert!(max.tasks > 64 * 2 && max.memory_bytes > 64 * 16 * MIB);
    }

    #[test]
    fn each_short_resource_is_named_with_need_and_free() {
        let needs = Needs { processes: 5, tasks: 20, shm_bytes: 4 * MIB, memory_bytes: 200 * MIB };
        let roomy = Machine { shm_free: limit(1 << 30, "/dev/shm"), tasks_free: limit(1000, "pids"), memory_free: limit(1 << 34, "mem") };
        assert!(shortages(&needs, &roomy).is_empty());
        // A limit that could not be read holds nothing against the run.
        assert!(shortages(&needs, &Machine::default()).is_empty());
        let tight = Machine {
            shm_free: limit(MIB, "/dev/shm"),
            tasks_free: limit(12, "pids.max of /sys/fs/cgroup/pids/x"),
            memory_free: limit(100 * MIB, "MemAvailable of /proc/meminfo"),
        };
        let lines: Vec<String> = shortages(&needs, &tight).iter().map(|s| s.to_string()).collect();
        assert_eq!(lines.len(), 3, "{lines:?}");
        assert!(lines[0].starts_with("shared memory: the run needs 4.0 MiB in /dev/shm, which has 1.0 MiB free"), "{}", lines[0]);
        assert!(lines[1].contains("20 tasks") && lines[1].contains("pids.max of /sys/fs/cgroup/pids/x leaves room for 12"), "{}", lines[1]);
        assert!(lines[2].contains("200.0 MiB") && lines[2].contains("100.0 MiB available"), "{}", lines[2]);
    }

    #[test]
    fn this_machine_can_be_probed() {
        let m = Machine::probe();
        let shm = m.shm_free.expect("/dev/shm is a file system here");
        assert!(shm.free > 0 && shm.source == "/dev/shm");
        assert!(m.memory_free.expect("/proc/meminfo").free > 0);
        assert!(m.tasks_free.expect("kernel.threads-max").free > 0);
    }
}
