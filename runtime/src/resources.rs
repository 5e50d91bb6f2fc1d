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
    /// Bytes of resident memory, all processes together, their shared memory included.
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
            // Shared-memory pages are memory too (charged to the cgroup, not in MemAvailable).
            memory_bytes: 64 * MIB
                + if shape.plant { 64 * MIB } else { 0 }
                + if shape.io_process { 32 * MIB } else { 0 }
                + 16 * MIB * n
                + fit
                + fit / 4,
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

/// This process's cgroup directories for `controller` (v1: a hierarchy of its own; v2: the
/// unified one), its own first and then each parent up to the root: a limit set on a parent
/// (a systemd slice, a container's pod) binds as much as its own.
fn cgroup_chain(controller: &str) -> Vec<PathBuf> {
    let Ok(text) = std::fs::read_to_string("/proc/self/cgroup") else { return Vec::new() };
    cgroup_chain_in(Path::new("/sys/fs/cgroup"), &text, controller)
}

/// [`cgroup_chain`] for a cgroup mount at `root` and the text of `/proc/self/cgroup`.
fn cgroup_chain_in(root: &Path, proc_cgroup: &str, controller: &str) -> Vec<PathBuf> {
    for line in proc_cgroup.lines() {
        let mut parts = line.splitn(3, ':');
        let (Some(_), Some(list), Some(path)) = (parts.next(), parts.next(), parts.next()) else { continue };
        let base = if list.split(',').any(|c| c == controller) {
            root.join(controller)
        } else if list.is_empty() && root.join("cgroup.controllers").exists() {
            root.to_path_buf()
        } else {
            continue;
        };
        // Inside a cgroup namespace the path is relative to a root mounted as `base`; one
        // that climbs out of it (`/../..`) names nothing we can read: the root is used.
        let inside = Path::new(path.trim_start_matches('/'));
        let climbs = inside.components().any(|c| !matches!(c, std::path::Component::Normal(_)));
        let mut dir = base.join(inside);
        if climbs || !dir.is_dir() {
            dir = base.clone();
        }
        let mut chain = vec![dir.clone()];
        while dir != base && dir.pop() {
            chain.push(dir.clone());
        }
        return chain;
    }
    Vec::new()
}

/// A `key value` line of a cgroup's `memory.stat`.
fn stat_field(dir: &Path, key: &str) -> Option<u64> {
    let text = std::fs::read_to_string(dir.join("memory.stat")).ok()?;
    text.lines().find_map(|l| l.strip_prefix(key)?.strip_prefix(' ')?.trim().parse().ok())
}

fn tasks_free() -> Option<Limit> {
    let cgroups = cgroup_chain("pids").into_iter().map(|dir| pids_limit(&dir));
    // /proc/loadavg's fourth field is running/total tasks.
    let kernel = (|| {
        let max = read_u64(Path::new("/proc/sys/kernel/threads-max"))?;
        let load = std::fs::read_to_string("/proc/loadavg").ok()?;
        let total: u64 = load.split_whitespace().nth(3)?.split('/').nth(1)?.parse().ok()?;
        Some(Limit { free: max.saturating_sub(total), source: "kernel.threads-max".into() })
    })();
    tightest(cgroups.chain([kernel, nproc_free()]))
}

/// What a pids cgroup leaves: `pids.max − pids.current` (none where the max is `max`).
fn pids_limit(dir: &Path) -> Option<Limit> {
    let max = read_u64(&dir.join("pids.max"))?; // "max" (no limit) does not parse
    let current = read_u64(&dir.join("pids.current"))?;
    Some(Limit { free: max.saturating_sub(current), source: format!("pids.max of {}", dir.display()) })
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
    let cgroups = cgroup_chain("memory").into_iter().map(|dir| memory_limit(&dir));
    tightest(cgroups.chain([meminfo]))
}

/// What a memory cgroup (v1 or v2) leaves: its limit less its usage, where usage does not
/// count the inactive file pages (page cache it would drop before it kills anything, as
/// container runtimes count it); none where the limit is `max`.
fn memory_limit(dir: &Path) -> Option<Limit> {
    let (max, current, cache) = if dir.join("memory.limit_in_bytes").exists() {
        let cache = stat_field(dir, "total_inactive_file").or_else(|| stat_field(dir, "inactive_file"));
        (read_u64(&dir.join("memory.limit_in_bytes"))?, read_u64(&dir.join("memory.usage_in_bytes"))?, cache)
    } else {
        (read_u64(&dir.join("memory.max"))?, read_u64(&dir.join("memory.current"))?, stat_field(dir, "inactive_file"))
    };
    let used = current.saturating_sub(cache.unwrap_or(0));
    Some(Limit { free: max.saturating_sub(used), source: format!("the memory cgroup {}", dir.display()) })
}

/// Bytes of shared memory the run with `prefix` holds now (its files in `/dev/shm`), to set
/// beside what was planned: the larger of a file's size and its allocated blocks, so the
/// figure never understates it.
pub fn shm_used(prefix: &str) -> u64 {
    use std::os::unix::fs::MetadataExt;
    shm_files(prefix).map(|m| m.len().max(m.blocks() * 512)).sum()
}

/// Bytes that removing the files of `prefix` would give back to `/dev/shm`: only their
/// allocated blocks (a sparse segment frees less than its size), so credit is never
/// overstated.
pub fn shm_reclaimable(prefix: &str) -> u64 {
    use std::os::unix::fs::MetadataExt;
    shm_files(prefix).map(|m| m.blocks() * 512).sum()
}

fn shm_files(prefix: &str) -> impl Iterator<Item = std::fs::Metadata> + '_ {
    std::fs::read_dir(crate::cleanup::SHM)
        .into_iter()
        .flatten()
        .flatten()
        .filter(move |e| e.file_name().to_string_lossy().starts_with(prefix))
        .filter_map(|e| e.metadata().ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fake_tree(files: &[(&str, &str)]) -> PathBuf {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let root = std::env::temp_dir().join(format!("cohort-cgroup-{}-{}", std::process::id(), N.fetch_add(1, Ordering::SeqCst)));
        for (path, text) in files {
            let p = root.join(path);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, text).unwrap();
        }
        root
    }

    /// The tightest limit along the chain, as `tasks_free` and `memory_free` take it.
    fn tightest_of(root: &Path, proc: &str, controller: &str, of: fn(&Path) -> Option<Limit>) -> Option<Limit> {
        tightest(cgroup_chain_in(root, proc, controller).iter().map(|d| of(d)))
    }

    #[test]
    fn a_limit_on_a_parent_cgroup_binds_v1_and_v2() {
        // v1: pids limited on the parent, the leaf unlimited.
        let v1 = fake_tree(&[
            ("pids/slice/pids.max", "100\n"),
            ("pids/slice/pids.current", "90\n"),
            ("pids/slice/run/pids.max", "max\n"),
            ("pids/slice/run/pids.current", "3\n"),
        ]);
        let proc = "12:pids:/slice/run\n11:memory:/slice/run\n";
        let chain = cgroup_chain_in(&v1, proc, "pids");
        assert_eq!(chain, [v1.join("pids/slice/run"), v1.join("pids/slice"), v1.join("pids")]);
        let l = tightest_of(&v1, proc, "pids", pids_limit).unwrap();
        assert_eq!(l.free, 10);
        assert!(l.source.ends_with("pids/slice"), "{}", l.source);
        // v2 (unified, `0::`): memory.max on the parent, `max` on the leaf; inactive file
        // pages are room.
        let v2 = fake_tree(&[
            ("cgroup.controllers", "memory pids\n"),
            ("pod/memory.max", "1000000\n"),
            ("pod/memory.current", "900000\n"),
            ("pod/memory.stat", "anon 1\ninactive_file 300000\nactive_file 5\n"),
            ("pod/app/memory.max", "max\n"),
            ("pod/app/memory.current", "800000\n"),
        ]);
        let l = tightest_of(&v2, "0::/pod/app\n", "memory", memory_limit).unwrap();
        assert_eq!(l.free, 1_000_000 - (900_000 - 300_000));
        // A hybrid machine (`0::` but no unified controllers) has no v2 memory limit to read.
        let hybrid = fake_tree(&[("pod/memory.max", "10\n"), ("pod/memory.current", "1\n")]);
        assert!(cgroup_chain_in(&hybrid, "0::/pod\n", "memory").is_empty());
        for t in [v1, v2, hybrid] {
            std::fs::remove_dir_all(t).unwrap();
        }
    }

    #[test]
    fn v1_memory_counts_total_inactive_file_and_namespaced_paths_stay_inside() {
        let v1 = fake_tree(&[
            ("memory/memory.limit_in_bytes", "2000\n"),
            ("memory/memory.usage_in_bytes", "1500\n"),
            ("memory/memory.stat", "inactive_file 100\ntotal_inactive_file 700\n"),
        ]);
        // A cgroup namespace's root (`/`), and a path that climbs out of it, both read the
        // mounted root and nothing above it.
        for path in ["/", "/../../elsewhere"] {
            let chain = cgroup_chain_in(&v1, &format!("4:memory:{path}\n"), "memory");
            assert_eq!(chain, [v1.join("memory")], "{path}");
        }
        assert_eq!(memory_limit(&v1.join("memory")).unwrap().free, 2000 - (1500 - 700));
        std::fs::remove_dir_all(v1).unwrap();
    }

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
