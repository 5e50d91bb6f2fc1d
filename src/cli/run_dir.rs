//! Where a run's files go, the same for `launch` and `simulate`: by default a new directory
//! `runs/<id>/<start time>/` with `runs/<id>/latest` pointing at it, so no run overwrites an
//! earlier one; a directory given by hand that holds an earlier run is refused unless
//! `--force`. Tools given `runs/<id>` read its latest run.

use std::path::{Path, PathBuf};

/// Files and folders a run writes: `--force` removes these, and only these.
const RUN_FILES: [&str; 11] = [
    "record.mcap",
    "record.csv",
    "criteria.json",
    "timing.json",
    "plan.json",
    "scenario.toml",
    "live.url",
    "io.json",
    "devices_sim.json",
    "record.mcap.repairing",
    "figures",
];

/// Whether `dir` holds a run (its record).
fn holds_run(dir: &Path) -> bool {
    dir.join("record.mcap").exists() || dir.join("criteria.json").exists()
}

/// The directory this run writes to, created; `flag` names the option for messages.
pub fn prepare(explicit: Option<&Path>, id: &str, force: bool, flag: &str) -> Result<PathBuf, String> {
    match explicit {
        Some(dir) => {
            if holds_run(dir) {
                if !force {
                    return Err(format!(
                        "{flag} {}: holds an earlier run (record.mcap); give a new directory, leave {flag} out for runs/{}/<start time>, or add --force to replace it",
                        dir.display(),
                        id.to_lowercase()
                    ));
                }
                clear(dir)?;
            }
            no_links_out(dir, force, flag)?;
            std::fs::create_dir_all(dir).map_err(|e| format!("{flag} {}: {e}", dir.display()))?;
            Ok(dir.to_path_buf())
        }
        // The id names a folder: the scenario's load allows only letters, digits, `-` and `_`.
        None => fresh(&Path::new("runs").join(id.to_lowercase())),
    }
}

/// Writes `dir/file` whole: a temporary file beside it, renamed over it, so a reader (or a
/// kill mid-write) sees the previous copy or the new one, never half of one.
pub fn write_whole(dir: &Path, file: &str, bytes: impl AsRef<[u8]>) -> Result<(), String> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let (path, tmp) = (dir.join(file), dir.join(format!("{file}.tmp")));
    // The temporary file is this process's own: an old one (a kill mid-write) goes first, and
    // a link in its place is removed, never written through.
    let _ = std::fs::remove_file(&tmp);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(&tmp)
        .and_then(|mut f| f.write_all(bytes.as_ref()))
        .and_then(|()| std::fs::rename(&tmp, &path))
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// A new `base/<UTC start time>` (with `-2`, `-3`… for runs in the same second) and
/// `base/latest` pointing at it.
fn fresh(base: &Path) -> Result<PathBuf, String> {
    std::fs::create_dir_all(base).map_err(|e| format!("{}: {e}", base.display()))?;
    let stamp = utc_stamp(std::time::SystemTime::now());
    let mut k = 1;
    let dir = loop {
        let name = if k == 1 { stamp.clone() } else { format!("{stamp}-{k}") };
        let dir = base.join(&name);
        match std::fs::create_dir(&dir) {
            Ok(()) => break (dir, name),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && k < 1000 => k += 1,
            Err(e) => return Err(format!("{}: {e}", dir.display())),
        }
    };
    let latest = base.join("latest");
    let tmp = base.join(format!(".latest-{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(&dir.1, &tmp)
        .and_then(|()| std::fs::rename(&tmp, &latest))
        .map_err(|e| format!("{}: {e}", latest.display()))?;
    Ok(dir.0)
}

/// A name a run writes in its directory.
fn is_run_file(name: &str) -> bool {
    RUN_FILES.contains(&name)
        || name.ends_with(".hgrm")
        || name.ends_with(".hgrm.tmp")
        || name == "criteria.json.tmp"
        || name == "live.url.tmp"
        || (name.starts_with("alloc_") && name.ends_with(".json"))
        || (name.starts_with("io_agent") && name.ends_with(".csv"))
}

/// A run writes only inside its directory: a symbolic link by the name of one of its files
/// would lead the write elsewhere. Refused, or (with `--force`) the link itself removed.
fn no_links_out(dir: &Path, force: bool, flag: &str) -> Result<(), String> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(()) };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if !(is_run_file(&name) && e.file_type().is_ok_and(|t| t.is_symlink())) {
            continue;
        }
        let p = e.path();
        if !force {
            return Err(format!(
                "{flag} {}: {name} is a symbolic link, and a run writes only inside its directory; remove it, or add --force to",
                dir.display()
            ));
        }
        std::fs::remove_file(&p).map_err(|e| format!("{}: {e}", p.display()))?;
    }
    Ok(())
}

fn clear(dir: &Path) -> Result<(), String> {
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for e in entries.flatten() {
        if !is_run_file(&e.file_name().to_string_lossy()) {
            continue;
        }
        let p = e.path();
        let r = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        r.map_err(|e| format!("{}: {e}", p.display()))?;
    }
    Ok(())
}

/// The run a tool is pointed at: `RUN` itself, or — when `RUN` is a scenario's folder of runs
/// (it has `latest`) — its latest run with a record (a launch that failed before its plant
/// started leaves none, and is passed over).
pub fn resolve(run: &Path) -> PathBuf {
    let latest = run.join("latest");
    if std::fs::symlink_metadata(&latest).is_err() {
        return run.to_path_buf();
    }
    if latest.join("record.mcap").exists() {
        return latest;
    }
    let mut runs: Vec<PathBuf> = std::fs::read_dir(run)
        .map(|d| d.flatten().map(|e| e.path()).filter(|p| p.is_dir() && p.join("record.mcap").exists() && !p.ends_with("latest")).collect())
        .unwrap_or_default();
    // Named by their UTC start time: the greatest is the newest.
    runs.sort();
    runs.pop().unwrap_or(latest)
}

/// `20261218T170405Z`: sorts by time, no characters a shell or Windows minds.
fn utc_stamp(t: std::time::SystemTime) -> String {
    let s = t.duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let (days, rem) = (s / 86_400, s % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!("{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

/// Days since 1970-01-01 to (year, month, day), proleptic Gregorian (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_are_utc_calendar_times() {
        let at = |s: u64| utc_stamp(std::time::UNIX_EPOCH + std::time::Duration::from_secs(s));
        assert_eq!(at(0), "19700101T000000Z");
        // 2026-12-18 17:04:05 UTC, and a leap day.
        assert_eq!(at(1_797_613_445), "20261218T170405Z");
        assert_eq!(at(951_782_400), "20000229T000000Z");
    }

    #[test]
    fn an_earlier_run_is_kept_unless_forced_and_latest_follows() {
        let root = std::env::temp_dir().join(format!("cohort-rundir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let dir = root.join("mine");
        let d = prepare(Some(&dir), "S5", false, "--record").unwrap();
        std::fs::write(d.join("record.mcap"), b"x").unwrap();
        std::fs::write(d.join("notes.txt"), b"mine").unwrap();
        let e = prepare(Some(&dir), "S5", false, "--record").unwrap_err();
        assert!(e.contains("--record") && e.contains("earlier run") && e.contains("--force"), "{e}");
        prepare(Some(&dir), "S5", true, "--record").unwrap();
        assert!(!dir.join("record.mcap").exists() && dir.join("notes.txt").exists(), "--force removes only a run's files");

        // A link by a run file's name would lead the record out of the directory.
        let outside = root.join("outside.csv");
        std::fs::write(&outside, b"precious").unwrap();
        std::os::unix::fs::symlink(&outside, dir.join("record.csv")).unwrap();
        let e = prepare(Some(&dir), "S5", false, "--record").unwrap_err();
        assert!(e.contains("record.csv is a symbolic link"), "{e}");
        prepare(Some(&dir), "S5", true, "--record").unwrap();
        assert!(!dir.join("record.csv").exists() && std::fs::read(&outside).unwrap() == b"precious", "the link went, not its target");

        let base = root.join("runs");
        let a = fresh(&base).unwrap();
        std::fs::write(a.join("record.mcap"), b"a").unwrap();
        let b = fresh(&base).unwrap();
        assert_ne!(a, b, "two runs in one second get two directories");
        std::fs::write(b.join("record.mcap"), b"b").unwrap();
        assert_eq!(std::fs::read(resolve(&base).join("record.mcap")).unwrap(), b"b");
        assert_eq!(std::fs::read(a.join("record.mcap")).unwrap(), b"a", "the earlier run is untouched");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
