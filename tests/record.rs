//! The flight recorder end to end: the plant streams its record to disk during the run, so a
//! kill loses at most the last chunk and memory does not grow with the run's length. Real
//! processes, real files.

mod common;

use common::{bin, cohort, json, leftovers, role_pid, scenario, text, tmp, Serial};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

static SERIAL: Serial = Serial::new();

/// A real-time S5 launch of `secs` seconds recording into `run`, left running (quiet).
fn spawn_s5(run: &std::path::Path, secs: &str, extra: &[&str]) -> std::process::Child {
    Command::new(bin())
        .args(["launch", &scenario("s05_two_wmm_bar.toml"), "--duration", secs, "--record", run.to_str().unwrap()])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn killing_the_plant_keeps_the_record_up_to_its_last_second() {
    let _serial = SERIAL.lock();
    let dir = tmp("record", "kill");
    let run = dir.join("run");
    let mut child = spawn_s5(&run, "20", &[]);
    let t0 = Instant::now();
    let pid = loop {
        if let Some(p) = role_pid(&run, &["plant"]).filter(|_| run.join("plan.json").exists()) {
            break p;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "no plant process");
        std::thread::sleep(Duration::from_millis(20));
    };
    // Once rows are on disk (the run has started), a second more, then what is on disk; a
    // second later, the plant dies without a word.
    while std::fs::metadata(run.join("record.csv")).map_or(0, |m| m.len()) < 200_000 {
        assert!(t0.elapsed() < Duration::from_secs(60), "no rows on disk");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_secs(1));
    let snapshot = dir.join("before.mcap");
    std::fs::copy(run.join("record.mcap"), &snapshot).unwrap();
    std::thread::sleep(Duration::from_secs(1));
    // SAFETY: signalling the plant of the run this test started.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let _ = child.wait();
    let timing = json(&run.join("timing.json"));
    let released = timing["ticks"].as_u64().unwrap();
    assert!(released < 20_000, "{timing}");
    // What was on disk a second before the kill (chunks only ever add up).
    let before = {
        std::fs::rename(&snapshot, dir.join("record.mcap")).unwrap();
        let e = cohort(&["export", dir.to_str().unwrap(), "--csv", "--out", dir.join("before.csv").to_str().unwrap()]);
        assert!(e.status.success(), "{}", text(&e));
        std::fs::read_to_string(dir.join("before.csv")).unwrap().lines().count() as u64 - 1
    };
    let out = dir.join("x.csv");
    let e = cohort(&["export", run.to_str().unwrap(), "--csv", "--out", out.to_str().unwrap()]);
    assert!(e.status.success(), "{}", text(&e));
    assert!(text(&e).contains("not finished"), "the export says the record was cut: {}", text(&e));
    let rows = std::fs::read_to_string(&out).unwrap().lines().count() as u64 - 1;
    // Everything on disk a second before the kill is still there, and more (the writer flushes
    // a chunk every half second); nothing beyond what was released.
    assert!(before > 0 && rows > before && rows <= released, "{before} rows a second before the kill, {rows} after, {released} released");
    // What the kill lost: at most the last second (1000 ticks).
    assert!(released - rows <= 1000, "{rows} rows kept of {released} released");
    // And a verdict up to the plant's last checkpoint (one a second), marked not final.
    let c = json(&run.join("criteria.json"));
    assert_eq!(c["final"], false, "{c}");
    let judged = c["ticks"].as_u64().unwrap();
    assert!(judged > 0 && judged <= released && released - judged <= 2000, "criteria as of tick {judged}, {released} released");
    assert!(c["criteria"].as_array().is_some_and(|a| !a.is_empty()), "{c}");
    // The CSV beside it streamed too (flushed before each chunk), and holds at least as much
    // in complete lines.
    let csv = std::fs::read_to_string(run.join("record.csv")).unwrap();
    let csv_rows = csv.matches('\n').count() as u64 - 1;
    assert!(csv_rows >= rows, "{csv_rows} CSV rows");
    // `cohort repair` finishes it: the same rows, now with a summary (no warning on export).
    let r = cohort(&["repair", run.to_str().unwrap()]);
    assert!(r.status.success() && text(&r).contains("finished,"), "{}", text(&r));
    let again = dir.join("y.csv");
    let e = cohort(&["export", run.to_str().unwrap(), "--csv", "--out", again.to_str().unwrap()]);
    assert!(e.status.success() && !text(&e).contains("not finished"), "{}", text(&e));
    assert_eq!(std::fs::read(&again).unwrap(), std::fs::read(&out).unwrap(), "repair keeps every row it could read");
    let r = cohort(&["repair", run.to_str().unwrap()]);
    assert!(text(&r).contains("already finished"), "{}", text(&r));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_long_lockstep_run_streams_in_bounded_memory() {
    let _serial = SERIAL.lock();
    let dir = tmp("record", "long");
    let mut peak = Vec::new();
    for secs in [20u64, 200] {
        let run = dir.join(format!("s{secs}"));
        let o = cohort(&[
            "launch",
            &scenario("s05_two_wmm_bar.toml"),
            "--mode",
            "lockstep",
            "--duration",
            &secs.to_string(),
            "--record",
            run.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        let c = json(&run.join("criteria.json"));
        let r = &c["record"];
        assert_eq!(r["rows"].as_u64(), Some(secs * 1000), "every tick recorded: {r}");
        assert_eq!((r["dropped"].as_u64(), r["lost"].as_u64(), r["error"].is_null()), (Some(0), Some(0), true), "{r}");
        let csv_rows = std::fs::read_to_string(run.join("record.csv")).unwrap().lines().count() as u64 - 1;
        assert_eq!(csv_rows, secs * 1000);
        // One chunk per half second of the writer's life or per ~1 MiB of values (about 900
        // rows of S5), not one per pass.
        let wall = json(&run.join("timing.json"))["wall_s"].as_f64().unwrap();
        let most = wall / 0.5 + (secs * 1000) as f64 / 800.0 + 4.0;
        assert!((r["flushes"].as_f64().unwrap()) <= most, "{r} in {wall} s");
        peak.push(r["peak_rss_kib"].as_i64().unwrap());
    }
    eprintln!("plant peak RSS: {} KiB for 20 s, {} KiB for 200 s of S5", peak[0], peak[1]);
    // Within a few MiB (the bound is 2×; ten times the run holds well under that).
    assert!(peak[0] > 0 && peak[1] - peak[0] < 4096, "memory grew with the run: {peak:?} KiB");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A lock-step S5 of 10 s whose files may grow to 8 MiB only: past that, writes fail (EFBIG)
/// as on a full disk. `extra`: more launch flags.
fn launch_with_a_small_disk(dir: &std::path::Path, extra: &[&str]) -> std::process::Output {
    use std::os::unix::process::CommandExt;
    let run = dir.join("run");
    let mut cmd = Command::new(bin());
    cmd.args(["launch", &scenario("s05_two_wmm_bar.toml"), "--mode", "lockstep", "--duration", "10", "--record", run.to_str().unwrap()]);
    cmd.args(extra);
    // SAFETY: only async-signal-safe calls between fork and exec. Files of this run may grow to
    // 8 MiB: past that, writes fail (EFBIG) as on a full disk; the signal that would kill the
    // writer is ignored, as a daemon's would be.
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit { rlim_cur: 8 << 20, rlim_max: 8 << 20 };
            libc::setrlimit(libc::RLIMIT_FSIZE, &lim);
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            Ok(())
        });
    }
    cmd.output().unwrap()
}

#[test]
fn a_disk_that_fills_mid_run_is_named_once_and_control_goes_on() {
    let _serial = SERIAL.lock();
    let dir = tmp("record", "full");
    let run = dir.join("run");
    let o = launch_with_a_small_disk(&dir, &[]);
    let out = text(&o);
    assert_eq!(o.status.code(), Some(0), "control does not depend on recording: {out}");
    let r = json(&run.join("criteria.json"))["record"].clone();
    let e = r["error"].as_str().unwrap_or_else(|| panic!("no error reported: {r}"));
    assert!(e.contains(&run.display().to_string()) && e.contains("File too large"), "{e}");
    assert_eq!(out.matches("File too large").count(), 1, "reported once: {out}");
    assert_eq!(r["rows"].as_u64().unwrap() + r["lost"].as_u64().unwrap(), 10_000, "{r}");
    assert!(r["lost"].as_u64().unwrap() > 0, "{r}");
    // What was written reads back.
    let x = dir.join("x.csv");
    let ex = cohort(&["export", run.to_str().unwrap(), "--csv", "--out", x.to_str().unwrap()]);
    assert!(ex.status.success(), "{}", text(&ex));
    assert!(std::fs::read_to_string(&x).unwrap().lines().count() > 1000);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_disk_that_fills_stops_the_run_when_told_to() {
    let _serial = SERIAL.lock();
    let dir = tmp("record", "full-stop");
    let run = dir.join("run");
    let o = launch_with_a_small_disk(&dir, &["--on-record-failure", "stop"]);
    let out = text(&o);
    assert_ne!(o.status.code(), Some(0), "{out}");
    let c = json(&run.join("criteria.json"));
    let fault = c["fault"].as_str().unwrap_or_else(|| panic!("no fault: {c}"));
    assert!(fault.contains("record could not be written") && fault.contains("--on-record-failure stop"), "{fault}");
    assert!(c["ticks"].as_u64().unwrap() < 10_000, "stopped early: {c}");
    assert!(c["record"]["error"].as_str().is_some_and(|e| e.contains("File too large")), "{c}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The record as an independent implementation reads it: the Python `mcap` reader with its
/// ROS 2 decoder decodes every message of every channel, and each value equals the CSV's bit
/// for bit, for each plant kind (WMMs with a bar, eight around a disc, unicycles among
/// obstacles, the arm at a wall). Needs python3 with `mcap` and `mcap-ros2-support`
/// (`.ci/run` installs them and runs this).
#[test]
#[ignore = "needs python3 with mcap and mcap-ros2-support (pip install mcap mcap-ros2-support); .ci/run installs them and runs it"]
fn an_independent_reader_decodes_every_message_bit_for_bit() {
    let _serial = SERIAL.lock();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/decode_record.py");
    for case in ["s05_two_wmm_bar.toml", "s10_ring_8.toml", "s02_unicycle_obstacle.toml", "s09_force_control.toml"] {
        let run = tmp("record", &format!("python-{case}"));
        let o = cohort(&["launch", &scenario(case), "--mode", "lockstep", "--duration", "2", "--record", run.to_str().unwrap()]);
        // A short run may miss its criteria (exit 1); the record is whole either way.
        assert!(matches!(o.status.code(), Some(0 | 1)), "{case}: {}", text(&o));
        let d = Command::new("python3").arg(script).arg(&run).output().expect("python3");
        let out = text(&d);
        assert!(d.status.success(), "{case}: {out}");
        assert!(out.contains("bit for bit") && out.contains("agent0"), "{case}: {out}");
        if case.starts_with("s10") {
            assert!(out.contains("'agent7'") && out.contains("'payload'"), "{out}");
        }
        if case.starts_with("s02") {
            assert!(out.contains("'obstacle0'"), "{out}");
        }
        if case.starts_with("s09") {
            assert!(out.contains("'wall'"), "{out}");
        }
    }
}

/// The live view as an independent client sees it: Python's `websockets` connects to a
/// running launch's `--live` address with the Foxglove subprotocol, subscribes to every
/// channel, and decodes each message with `mcap-ros2-support`'s ROS 2 decoder from the
/// advertised schemas. Needs python3 with `websockets` and `mcap-ros2-support`.
#[test]
#[ignore = "needs python3 with websockets and mcap-ros2-support (pip install websockets mcap-ros2-support); .ci/run installs them and runs it"]
fn an_independent_client_decodes_the_live_view() {
    let _serial = SERIAL.lock();
    let run = tmp("record", "python-live");
    let mut child = spawn_s5(&run, "10", &["--live", "127.0.0.1:0"]);
    // The plant leaves the address it bound beside the record.
    let t0 = Instant::now();
    let url = loop {
        if let Ok(u) = std::fs::read_to_string(run.join("live.url")) {
            break u;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "no live.url");
        std::thread::sleep(Duration::from_millis(50));
    };
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/live_client.py");
    let d = Command::new("python3").args([script, &url, "3"]).output().expect("python3");
    let out = text(&d);
    let _ = child.wait();
    assert!(d.status.success(), "{out}");
    assert!(out.contains("'/agent0'") && out.contains("'/scene'") && out.contains("'/tf'"), "{out}");
}

/// A tiny tmpfs as the record's directory (mounted in a user and mount namespace of its own):
/// the disk fills a few seconds into a real-time run; the error is named once, with the path;
/// every tick still runs; what was flushed before stays readable. Needs `unshare -rm` (root,
/// or unprivileged user namespaces, which some distributions restrict); .ci/run runs it.
#[test]
#[ignore = "needs `unshare -rm` to mount a tmpfs (root or unprivileged user namespaces); .ci/run runs it"]
fn a_tiny_tmpfs_fills_mid_run_and_is_named_once_while_control_goes_on() {
    let _serial = SERIAL.lock();
    let dir = tmp("record", "tmpfs");
    let mnt = dir.join("mnt");
    std::fs::create_dir_all(&mnt).unwrap();
    let (m, b) = (mnt.to_str().unwrap(), bin());
    let sh = format!(
        "mount -t tmpfs -o size=6m tmpfs {m} && {b} launch {} --duration 6 --record {m}/run; echo launch-exit=$?; {b} export {m}/run --csv --out /dev/null",
        scenario("s05_two_wmm_bar.toml")
    );
    let o = Command::new("unshare").args(["-rm", "sh", "-c", &sh]).output().expect("unshare");
    let (out, err) = (String::from_utf8_lossy(&o.stdout).to_string(), String::from_utf8_lossy(&o.stderr).to_string());
    assert!(!err.contains("mount:") && !err.contains("unshare:"), "could not mount the tmpfs: {err}");
    assert!(out.contains("ran 6000 ticks"), "every tick runs: {out}");
    let named: Vec<&str> = err.lines().filter(|l| l.contains("record incomplete")).collect();
    assert_eq!(named.len(), 1, "named once: {err}");
    assert!(named[0].contains(&format!("{m}/run/record.")) && named[0].contains("No space left on device"), "{}", named[0]);
    // The supervisor cannot write its own files either: it says which, and exits 2.
    assert!(out.contains("launch-exit=2"), "{out}");
    let rows: u64 = out.lines().find_map(|l| l.split(" rows × ").next()?.parse().ok()).expect("export read the record");
    assert!(rows > 500, "{rows} rows readable after the disk filled");
}

/// SIGKILL of the supervisor itself: its children die with it (the kernel kills them), its
/// reaper removes the run's shared memory at once, and
/// what every process had flushed stays: the record up to its last chunk (repairable), the
/// criteria as of the plant's last checkpoint, the latency histograms as of the last copy.
#[test]
fn killing_the_supervisor_keeps_the_record_criteria_and_histograms_so_far() {
    let _serial = SERIAL.lock();
    let dir = tmp("record", "kill-supervisor");
    let run = dir.join("run");
    let mut child = spawn_s5(&run, "20", &[]);
    // Until the histograms and a checkpoint are on disk (written every 1-2 s).
    let t0 = Instant::now();
    while !(run.join("end_to_end.hgrm").exists() && run.join("criteria.json").exists()) {
        assert!(t0.elapsed() < Duration::from_secs(60), "no histograms or checkpoint on disk");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(1));
    child.kill().unwrap();
    let _ = child.wait();
    // The plant dies with its supervisor; give the kernel a moment to reap it.
    let t1 = Instant::now();
    // SAFETY: signal 0 only asks whether the process exists.
    while role_pid(&run, &["plant"]).is_some_and(|p| unsafe { libc::kill(p, 0) } == 0) {
        assert!(t1.elapsed() < Duration::from_secs(10), "the plant outlived its supervisor");
        std::thread::sleep(Duration::from_millis(50));
    }
    // Nothing is left behind, without waiting for a next launch: no agent, and the reaper has
    // removed the run's shared memory (and then gone itself).
    let supervisor = child.id();
    let alive = |pid: Option<i32>| pid.is_some_and(|p| unsafe { libc::kill(p, 0) } == 0);
    let reaper = || common::pid_with_args(&["reaper", "--supervisor", &supervisor.to_string()]);
    while !leftovers(supervisor).is_empty()
        || (0..2).any(|i| alive(role_pid(&run, &["agent", "--index", &i.to_string()])))
        || reaper().is_some()
    {
        assert!(t1.elapsed() < Duration::from_secs(10), "left behind: {:?}, reaper {:?}", leftovers(supervisor), reaper());
        std::thread::sleep(Duration::from_millis(50));
    }
    let c = json(&run.join("criteria.json"));
    assert_eq!(c["final"], false, "{c}");
    assert!(c["ticks"].as_u64().unwrap() >= 1000, "{c}");
    let hgrm = std::fs::read_to_string(run.join("end_to_end.hgrm")).unwrap();
    let footers = hgrm.lines().filter(|l| l.contains("#[Max")).count();
    assert!(footers == 1 && hgrm.lines().count() > 10, "a whole histogram file: {hgrm}");
    assert!(!run.join("timing.json").exists(), "the supervisor never got to its summary");
    // A dying process drops its command line before its files: the record's lock can outlast
    // it by a moment, and repair refuses until it is gone.
    let r = loop {
        let r = cohort(&["repair", run.to_str().unwrap()]);
        if !text(&r).contains("still writing") || t1.elapsed() > Duration::from_secs(10) {
            break r;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(r.status.success() && text(&r).contains("finished,"), "{}", text(&r));
    let e = cohort(&["export", run.to_str().unwrap(), "--csv", "--out", dir.join("x.csv").to_str().unwrap()]);
    let rows: u64 = text(&e).split(" rows").next().and_then(|n| n.trim().parse().ok()).unwrap_or(0);
    assert!(rows >= 1000, "{}", text(&e));
    std::fs::remove_dir_all(&dir).unwrap();
}
