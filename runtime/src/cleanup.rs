//! Leaves nothing behind: a run's iceoryx2 files carry its prefix `cohort_<pid>_<nonce>_`, so
//! they can be removed after a clean exit, and those of a run whose supervisor died (SIGKILL
//! of the whole tree) can be recognised by the dead pid and removed by the next launch.

use std::path::Path;

/// Where iceoryx2 0.10 puts files: shared memory and its runtime directory.
pub const SHM: &str = "/dev/shm";
pub const IOX_DIR: &str = "/tmp/iceoryx2";

/// A fresh prefix for this supervisor process.
pub fn new_prefix() -> String {
    let pid = std::process::id();
    let nonce = crate::clock::now_ns() % 1_000_000_007;
    format!("cohort_{pid}_{nonce}_")
}

/// The supervisor pid a prefix names, if it is one of ours.
pub fn prefix_pid(name: &str) -> Option<u32> {
    let rest = name.strip_prefix("cohort_")?;
    rest.split('_').next()?.parse().ok()
}

fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Removes every file whose name starts with `prefix` (and empty per-node directories that
/// held them). Returns how many files went.
pub fn remove_prefix(prefix: &str) -> usize {
    let mut n = 0;
    if let Ok(rd) = std::fs::read_dir(SHM) {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) && std::fs::remove_file(e.path()).is_ok() {
                n += 1;
            }
        }
    }
    n + walk(Path::new(IOX_DIR), prefix, 0)
}

fn walk(dir: &Path, prefix: &str, depth: usize) -> usize {
    let mut n = 0;
    let Ok(rd) = std::fs::read_dir(dir) else { return 0 };
    for e in rd.flatten() {
        let p = e.path();
        let ours = e.file_name().to_string_lossy().starts_with(prefix);
        match e.file_type() {
            Ok(t) if t.is_dir() => {
                let removed = walk(&p, prefix, depth + 1);
                n += removed;
                // Per-node directories carry no prefix; drop one only if it held our files.
                if depth >= 1 && removed > 0 {
                    let _ = std::fs::remove_dir(&p);
                }
            }
            Ok(_) if ours && std::fs::remove_file(&p).is_ok() => n += 1,
            _ => {}
        }
    }
    n
}

/// Files and prefixes of ours still on disk (for tests and `cohort launch`'s clean-up check).
pub fn files_with_prefix(prefix: &str) -> Vec<String> {
    let mut v = Vec::new();
    if let Ok(rd) = std::fs::read_dir(SHM) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name.starts_with(prefix) {
                v.push(format!("{SHM}/{name}"));
            }
        }
    }
    fn collect(dir: &Path, prefix: &str, v: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(dir) else { return };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                collect(&p, prefix, v);
            } else if e.file_name().to_string_lossy().starts_with(prefix) {
                v.push(p.display().to_string());
            }
        }
    }
    collect(Path::new(IOX_DIR), prefix, &mut v);
    v
}

/// The prefixes of runs whose supervisor is gone (and whose reaper did not finish).
pub fn stale_prefixes() -> Vec<String> {
    let mut stale = std::collections::BTreeSet::new();
    if let Ok(rd) = std::fs::read_dir(SHM) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if let Some(pid) = prefix_pid(&name) {
                if !alive(pid) {
                    let mut parts = name.splitn(4, '_');
                    if let (Some(a), Some(b), Some(c)) = (parts.next(), parts.next(), parts.next()) {
                        stale.insert(format!("{a}_{b}_{c}_"));
                    }
                }
            }
        }
    }
    stale.into_iter().collect()
}

/// Removes the files of runs whose supervisor is gone; returns the prefixes cleaned.
pub fn remove_stale() -> Vec<String> {
    let stale = stale_prefixes();
    for p in &stale {
        remove_prefix(p);
    }
    stale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_name_their_supervisor() {
        let p = new_prefix();
        assert_eq!(prefix_pid(&p), Some(std::process::id()));
        assert_eq!(prefix_pid("cohort_12_34_node.global_mgmt"), Some(12));
        assert_eq!(prefix_pid("iox2_12_"), None);
    }

    #[test]
    fn stale_files_of_dead_supervisors_are_removed_and_live_ones_kept() {
        // pid 1 is always alive; a pid above pid_max is never.
        let dead = "cohort_4194999_1_";
        let live = format!("cohort_{}_77_", std::process::id());
        std::fs::write(format!("{SHM}/{dead}x.test"), b"x").unwrap();
        std::fs::write(format!("{SHM}/{live}x.test"), b"x").unwrap();
        let cleaned = remove_stale();
        assert!(cleaned.contains(&dead.to_string()), "{cleaned:?}");
        assert!(!Path::new(&format!("{SHM}/{dead}x.test")).exists());
        assert!(Path::new(&format!("{SHM}/{live}x.test")).exists());
        assert_eq!(remove_prefix(&live), 1);
        assert!(files_with_prefix(&live).is_empty());
    }
}
