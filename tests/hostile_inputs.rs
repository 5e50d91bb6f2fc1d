//! No file, flag or machine limit makes `cohort` panic, hang or exhaust the machine: the
//! hostile corpus in `tests/hostile/` (its second line says what the error must name), special
//! files made here, and runs that do not fit the machine's shared memory, tasks or memory.

mod common;

use common::{bin, leftovers, scenario, tmp};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A command that gets this long for a refusal has hung.
const HANG: Duration = Duration::from_secs(20);

struct Ran {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    pid: u32,
}

/// Runs `cohort args…` to its end, killing it (and failing) if it hangs. Its output is read
/// as it comes, so a talkative child cannot block on a full pipe and look hung.
fn run(args: &[&str]) -> Ran {
    use std::io::Read;
    let mut child = Command::new(bin()).args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let pid = child.id();
    let drain = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut v = Vec::new();
            let _ = r.read_to_end(&mut v);
            String::from_utf8_lossy(&v).into_owned()
        })
    };
    let (out, err) = (drain(Box::new(child.stdout.take().unwrap())), drain(Box::new(child.stderr.take().unwrap())));
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > HANG {
            let _ = child.kill();
            panic!("cohort {args:?} hung for {HANG:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    Ran { code: status.code(), stdout: out.join().unwrap(), stderr: err.join().unwrap(), pid }
}

/// The corpus: each entry, what its error must contain, and whether it must point at a line.
fn corpus(scratch: &Path) -> Vec<(PathBuf, String, bool)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/hostile");
    let mut v: Vec<(PathBuf, String, bool)> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| {
            // Links and directories carry no comment: what they must say is fixed here.
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            match name.as_str() {
                "loop_a.toml" | "loop_b.toml" => (p, "Too many levels of symbolic links".to_string(), false),
                "link_to_dev_zero.toml" | "directory.toml" => (p, "not a regular file".to_string(), false),
                // What is read and parsed points at the line at fault (text that is not UTF-8
                // has no lines to point at).
                _ => {
                    let bytes = std::fs::read(&p).unwrap();
                    let text = String::from_utf8_lossy(&bytes);
                    let line = text.lines().nth(1).unwrap_or_default();
                    let expect = line.strip_prefix("# expect: ").unwrap_or_else(|| panic!("{name}: no `# expect:` line")).to_string();
                    let has_line = std::str::from_utf8(&bytes).is_ok();
                    assert!(!name.contains(&expect), "{name}: its `# expect:` text is part of its name; say what the error adds");
                    (p, expect, has_line)
                }
            }
        })
        .collect();
    // Special files no repository holds.
    let fifo = scratch.join("fifo.toml");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let huge = scratch.join("huge.toml");
    std::fs::write(&huge, format!("id = \"x\"\n#{}\n", "x".repeat(2 << 20))).unwrap();
    v.push((fifo, "not a regular file".into(), false));
    // A socket cannot even be opened: the path is checked first.
    let socket = scratch.join("socket.toml");
    drop(std::os::unix::net::UnixListener::bind(&socket).unwrap());
    v.push((socket, "not a regular file".into(), false));
    v.push((huge, "bytes: a scenario file has at most 1048576".into(), false));
    v.push((PathBuf::from("/dev/zero"), "not a regular file".into(), false));
    // A "regular" file of size 0 that cannot be read, and one far longer than its size says.
    v.push((PathBuf::from("/proc/self/mem"), "Input/output error".into(), false));
    v.push((PathBuf::from("/proc/kallsyms"), "more than 1048576 bytes: a scenario file has at most that".into(), false));
    v.push((scratch.join("absent.toml"), "No such file or directory".into(), false));
    v.sort();
    v
}

/// One line on stderr naming the file — as `FILE:LINE:` where the text has lines — and what
/// the corpus says; exit 2, nothing else.
fn assert_refused(what: &str, path: &Path, expect: &str, has_line: bool, r: &Ran) {
    let file = path.display().to_string();
    let lines: Vec<&str> = r.stderr.lines().collect();
    assert_eq!(r.code, Some(2), "{what} {file}: exit {:?}\n{}", r.code, r.stderr);
    assert_eq!(lines.len(), 1, "{what} {file}: one line, got\n{}", r.stderr);
    // What follows the file's name must say it: the name itself (which often says what is
    // wrong) does not count.
    let after = lines[0].split_once(&*file).map(|(_, rest)| rest).filter(|rest| rest.starts_with(':'));
    assert!(after.is_some_and(|a| a.contains(expect)), "{what} {file}: wanted `{file}:` then {expect:?} in\n{}", lines[0]);
    if has_line {
        let after = &after.unwrap_or_default()[1..];
        let digits = after.bytes().take_while(u8::is_ascii_digit).count();
        assert!(digits > 0 && after[digits..].starts_with(':'), "{what} {file}: no line number in\n{}", lines[0]);
    }
    assert!(!r.stderr.contains("panicked") && r.stdout.is_empty(), "{what} {file}: {}{}", r.stdout, r.stderr);
}

#[test]
fn every_hostile_scenario_is_refused_in_one_line_naming_the_file() {
    let scratch = tmp("hostile", "corpus");
    let entries = corpus(&scratch);
    assert!(entries.len() >= 50, "the corpus has {} entries", entries.len());
    for (k, (path, expect, has_line)) in entries.iter().enumerate() {
        let p = path.to_str().unwrap();
        assert_refused("check", path, expect, *has_line, &run(&["check", p]));
        assert_refused("simulate", path, expect, *has_line, &run(&["simulate", p, "--duration", "0.01"]));
        // A launch refuses before it makes its run directory or any shared memory.
        let record = scratch.join(format!("run-{k}"));
        let r = run(&["launch", p, "--mode", "lockstep", "--record", record.to_str().unwrap()]);
        assert_refused("launch", path, expect, *has_line, &r);
        assert!(!record.exists(), "launch {p}: made {}", record.display());
        assert!(leftovers(r.pid).is_empty(), "launch {p}: left {:?}", leftovers(r.pid));
    }
    std::fs::remove_dir_all(&scratch).unwrap();
}

/// `unshare -m` gives the command a mount namespace of its own, where `/dev/shm` can be a
/// small tmpfs without touching the machine's.
fn in_small_shm(size: &str, args: &[&str]) -> std::process::Output {
    let script = format!("mount -t tmpfs -o size={size} tmpfs /dev/shm && exec \"$0\" \"$@\"");
    Command::new("unshare").args(["-m", "sh", "-c", &script, bin()]).args(args).output().expect("unshare (util-linux)")
}

#[test]
#[ignore = "needs root and mount namespaces (unshare -m); CI runs it"]
fn a_run_that_does_not_fit_dev_shm_is_refused_up_front() {
    let dir = tmp("hostile", "small-shm");
    let record = dir.join("run");
    let out = in_small_shm("1M", &["launch", &scenario("s05_two_wmm_bar.toml"), "--record", record.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("shared memory: the run needs") && err.contains("in /dev/shm, which has 1.0 MiB free"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!record.exists(), "refused before its directory is made");
    // `check` refuses what `launch` would.
    let out = in_small_shm("1M", &["check", &scenario("s05_two_wmm_bar.toml")]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("this machine cannot launch it: shared memory"), "{err}");
    // With room, the same run starts, and says what it planned and used.
    let out = in_small_shm(
        "64M",
        &["launch", &scenario("s05_two_wmm_bar.toml"), "--mode", "lockstep", "--duration", "0.2", "--record", record.to_str().unwrap()],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("resources: 5 processes"), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A cgroup of `controller` (v1 hierarchy or v2) for this test, with `limit` in `file`.
struct Cgroup(PathBuf);

impl Cgroup {
    fn new(controller: &str, name: &str, files: &[(&str, &str)]) -> Cgroup {
        let v1 = Path::new("/sys/fs/cgroup").join(controller);
        let base = if v1.is_dir() { v1 } else { PathBuf::from("/sys/fs/cgroup") };
        let dir = base.join(format!("cohort-test-{name}-{}", std::process::id()));
        std::fs::create_dir(&dir).unwrap_or_else(|e| panic!("{}: {e} (needs root and cgroups)", dir.display()));
        for (f, v) in files {
            std::fs::write(dir.join(f), v).unwrap_or_else(|e| panic!("{}/{f}: {e}", dir.display()));
        }
        Cgroup(dir)
    }

    /// Runs `cohort args…` inside the cgroup.
    fn run(&self, args: &[&str]) -> std::process::Output {
        let procs = self.0.join("cgroup.procs");
        let script = format!("echo $$ > {} && exec \"$0\" \"$@\"", procs.display());
        Command::new("sh").args(["-c", &script, bin()]).args(args).output().unwrap()
    }
}

impl Drop for Cgroup {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir(&self.0);
    }
}

#[test]
#[ignore = "needs root and a writable pids and memory cgroup; CI runs it"]
fn too_few_pids_or_too_little_memory_is_refused_naming_the_limit() {
    let dir = tmp("hostile", "cgroups");
    let record = dir.join("run");
    let ring = scenario("s10_ring_8.toml");
    let args = ["launch", &ring, "--record", record.to_str().unwrap()];
    let pids = Cgroup::new("pids", "pids", &[("pids.max", "12")]);
    let out = pids.run(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("processes: the run needs 38 tasks") && err.contains(&format!("pids.max of {}", pids.0.display())), "{err}");
    let v1 = Path::new("/sys/fs/cgroup/memory").is_dir();
    let memory = Cgroup::new("memory", "memory", &[(if v1 { "memory.limit_in_bytes" } else { "memory.max" }, "100000000")]);
    let out = memory.run(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("memory: the run needs about 26") && err.contains("MiB; the memory cgroup"), "{err}");
    assert!(!record.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
