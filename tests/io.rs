//! The IO process end to end, with real processes, real loopback sockets and the real device
//! protocols: S12 (S9 through a simulated Net F/T over UDP and simulated CiA 402 drives over
//! cannelloni CAN-over-UDP, hardware in the loop), S9 through the same path, device faults
//! stopping the robot, hardware mode against `cohort device` processes, and bad `[agents.io]`
//! keys named by file, line and field.

mod common;

use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};

use common::{bin, cohort, json, leftovers, scenario, text, Serial};

static SERIAL: Serial = Serial::new();

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock()
}

fn tmp(name: &str) -> std::path::PathBuf {
    common::tmp("io", name)
}

/// Column `name` of a record CSV, as numbers.
fn column(csv: &str, name: &str) -> Vec<f64> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
    lines.map(|l| l.split(',').nth(i).unwrap().parse().unwrap()).collect()
}

fn launch(file: &str, run: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["launch", file, "--mode", "lockstep", "--record", run.to_str().unwrap()];
    args.extend_from_slice(extra);
    cohort(&args)
}

/// A lock-step run through the simulated devices, retried while the machine stalled its
/// simulated Net F/T ([`common::retry_sensor_stalls`]).
fn launch_devices(file: &str, run: &Path, extra: &[&str]) -> Output {
    common::retry_sensor_stalls(run, || launch(file, run, extra))
}

#[test]
fn s12_passes_through_the_devices_and_is_reproducible() {
    let _serial = serial();
    let dir = tmp("s12");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let o = launch_devices(&scenario("s12_force_control_hil.toml"), &a, &[]);
    let out = text(&o);
    assert!(o.status.success() && out.contains("PASS"), "{out}");
    assert!(out.contains("devices through the IO process (hil)") && out.contains("4 processes"), "{out}");
    // Every period went through the protocols: no late answer, no lost or malformed datagram.
    let io = json(&a.join("io.json"));
    let agent = &io["agents"][0];
    assert_eq!(agent["periods"], 6000, "{io}");
    assert_eq!(agent["late_answers"], 0, "{io}");
    assert_eq!(agent["force_missing"], 0, "{io}");
    for c in [&agent["can"]["malformed"], &agent["netft"]["lost"], &agent["netft"]["malformed"], &agent["master"]["malformed"]] {
        assert_eq!(c, 0, "{io}");
    }
    assert!(agent["faults"].as_array().unwrap().is_empty(), "{io}");
    let sim = json(&a.join("devices_sim.json"));
    for d in sim["robots"][0]["drives"].as_array().unwrap() {
        assert!(d["syncs"].as_u64().unwrap() >= 6000 && d["tpdos_sent"].as_u64().unwrap() >= 12000, "{sim}");
        // No drive ever lost the master or faulted, from power-up to the end.
        assert_eq!(d["emcys_sent"], 0, "{sim}");
    }
    assert_orderly_end(&io, &sim);
    // The IO process's loop allocates nothing of its own: one allocation per loaned sample.
    let alloc = json(&a.join("alloc_io.json"));
    assert_eq!(alloc["allocations"], alloc["sends"], "{alloc}");
    // Torques really went through the drives: quantised to 1 ‰ of the 20 N·m rated torque.
    let csv = std::fs::read_to_string(a.join("record.csv")).unwrap();
    let tau = column(&csv, "agent0.command[0]");
    assert!(tau.iter().skip(100).all(|t| ((t / 0.02) - (t / 0.02).round()).abs() < 1e-6), "torques not in 0.02 N·m steps");
    assert!(tau.iter().any(|t| t.abs() > 1.0));
    // Lock-step through the devices is reproducible bit for bit.
    let o = launch_devices(&scenario("s12_force_control_hil.toml"), &b, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(std::fs::read(a.join("record.csv")).unwrap(), std::fs::read(b.join("record.csv")).unwrap(), "two S12 runs differ");
}

#[test]
fn s9_passes_through_the_same_path() {
    let _serial = serial();
    let dir = tmp("s9");
    let (hil, plain) = (dir.join("hil"), dir.join("plain"));
    let o = launch_devices(&scenario("s09_force_control.toml"), &hil, &["--io", "hil"]);
    let out = text(&o);
    assert!(o.status.success() && out.contains("PASS") && out.contains("(hil)"), "{out}");
    // (One second of the plain run is enough to compare readings; its criteria need six.)
    let o = launch(&scenario("s09_force_control.toml"), &plain, &["--duration", "1"]);
    assert!(plain.join("record.csv").exists(), "{}", text(&o));
    // The devices are in the loop: the sensed joint angles are the encoders' (2^20 counts per
    // revolution), not the plant's exact ones.
    let q = column(&std::fs::read_to_string(hil.join("record.csv")).unwrap(), "agent0.sensed[0]");
    let step = std::f64::consts::TAU / (1u64 << 20) as f64;
    assert!(q.iter().all(|v| ((v / step) - (v / step).round()).abs() < 1e-3), "sensed angles are not encoder counts");
    let exact = column(&std::fs::read_to_string(plain.join("record.csv")).unwrap(), "agent0.sensed[0]");
    assert!(exact.iter().any(|v| ((v / step) - (v / step).round()).abs() > 1e-2));
}

/// S12 with extra `[agents.io.*]` keys, written next to the run.
fn s12_with(dir: &Path, drives_extra: &str, netft_extra: &str) -> String {
    let text = std::fs::read_to_string(scenario("s12_force_control_hil.toml")).unwrap();
    let text = text.replace("rated_torque = 20.0", &format!("rated_torque = 20.0\n{drives_extra}"));
    let text = text.replace("mount_angle = 0.0", &format!("mount_angle = 0.0\n{netft_extra}"));
    let path = dir.join("scenario.toml");
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// First tick from which the applied torque stays zero to the end of the record.
fn zero_torque_from(csv: &str) -> Option<usize> {
    let (a, b) = (column(csv, "agent0.command[0]"), column(csv, "agent0.command[1]"));
    let last_nonzero = (0..a.len()).rev().find(|&k| a[k] != 0.0 || b[k] != 0.0)?;
    (last_nonzero + 1 < a.len()).then_some(last_nonzero + 1)
}

#[test]
fn a_drive_fault_quick_stops_the_robot_and_the_run_ends_cleanly() {
    let _serial = serial();
    let dir = tmp("drive-fault");
    let file = s12_with(&dir, "fault_at = 3.0\nfault_drive = 1", "");
    let run = dir.join("run");
    let o = launch(&file, &run, &["--duration", "4"]);
    let out = text(&o);
    // The robot lost its drives: S9's criteria fail, the run itself completes.
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(out.contains("device faults: drive fault"), "{out}");
    assert!(!out.contains("process exited"), "{out}");
    let io = json(&run.join("io.json"));
    let at = io["agents"][0]["first_fault_tick"].as_u64().unwrap();
    assert!((3000..=3003).contains(&at), "fault seen at tick {at}");
    // Both drives were stopped: zero torque from within a few periods of the fault on.
    let csv = std::fs::read_to_string(run.join("record.csv")).unwrap();
    let from = zero_torque_from(&csv).expect("torque went to zero");
    assert!((3000..=3005).contains(&from), "zero torque from tick {from}");
    // The injection acts at the same SYNC in every run: lock-step stays reproducible.
    let again = dir.join("again");
    let o = launch(&file, &again, &["--duration", "4"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert_eq!(csv, std::fs::read_to_string(again.join("record.csv")).unwrap(), "two runs with the same drive fault differ");
}

/// Ticks at which the IO process's record shows all of `flags`.
fn ticks_with(run: &Path, flags: u32) -> Vec<u64> {
    let csv = std::fs::read_to_string(run.join("io_agent0.csv")).unwrap();
    csv.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let faults: u32 = f[11].parse().unwrap();
            (faults & flags == flags).then(|| f[0].parse().unwrap())
        })
        .collect()
}

#[test]
fn a_force_sensor_fault_stops_the_drives() {
    let _serial = serial();
    let dir = tmp("netft-fault");
    // Status bit 17: transducer saturation, a fault.
    let file = s12_with(&dir, "", "status = 0x80020000\nstatus_at = 2.0");
    let run = dir.join("run");
    let o = launch(&file, &run, &["--duration", "3"]);
    let out = text(&o);
    assert!(out.contains("force sensor fault"), "{out}");
    let io = json(&run.join("io.json"));
    let at = io["agents"][0]["first_fault_tick"].as_u64().unwrap();
    assert!((2000..=2002).contains(&at), "fault seen at tick {at}");
    let from = zero_torque_from(&std::fs::read_to_string(run.join("record.csv")).unwrap()).expect("torque went to zero");
    assert!((2000..=2005).contains(&from), "zero torque from tick {from}");
    // Not only the agent's silence: the drives themselves were quick-stopped (flag 16, not
    // in operation enabled, seen within a few periods), and stay so to the end.
    let stopped = ticks_with(&run, 8 | 16);
    assert!(stopped.first().is_some_and(|&k| (2000..=2005).contains(&k)), "drives stopped at {:?}", stopped.first());
    assert_eq!(stopped.len() as u64, 3000 - stopped[0], "the stop was not latched");
}

fn free_port() -> SocketAddr {
    UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap()
}

fn device(args: &[&str]) -> Child {
    Command::new(bin()).arg("device").args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
}

/// SIGTERM, then the JSON report the device prints on its way out.
fn finish(c: Child) -> serde_json::Value {
    // SAFETY: signalling our own child.
    unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
    let o = c.wait_with_output().unwrap();
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o)))
}

#[test]
fn hardware_mode_drives_separate_device_processes() {
    let _serial = serial();
    let dir = tmp("hardware");
    let (master, drives, sensor) = (free_port(), free_port(), free_port());
    let (m, d, s) = (master.to_string(), drives.to_string(), sensor.to_string());
    let drive_proc = device(&["drives", "--bind", &d, "--peer", &m, "--nodes", "1,2"]);
    let sensor_proc = device(&["netft", "--bind", &s, "--rate", "1000", "--wrench=-5,0,0,0,0,0"]);
    let text12 = std::fs::read_to_string(scenario("s12_force_control_hil.toml"))
        .unwrap()
        .replace("mode = \"hil\"", "mode = \"hardware\"")
        .replace("transport = \"cannelloni\"", &format!("transport = \"cannelloni\"\nlocal = \"{m}\"\nremote = \"{d}\""))
        .replace("calibration = \"tcp\"", &format!("calibration = \"given\"\naddress = \"{s}\""))
        // Encoders read 0 at power-up: the offsets put the model's joints where the arm is.
        .replace("offset = [0.0, 0.0]", "offset = [1.1162026186146694, -1.4301694697300469]");
    let file = dir.join("hardware.toml");
    std::fs::write(&file, text12).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(200));
    let run = dir.join("run");
    let o = launch(file.to_str().unwrap(), &run, &["--duration", "1"]);
    let out = text(&o);
    let drives_report = finish(drive_proc);
    let sensor_report = finish(sensor_proc);
    assert!(o.status.success() && out.contains("COMPLETED") && out.contains("3 processes"), "{out}");
    assert!(out.contains("criteria: not judged"), "{out}");
    // The IO process's record: one row per tick, the drives answering every SYNC.
    let rows = std::fs::read_to_string(run.join("io_agent0.csv")).unwrap();
    assert_eq!(rows.lines().count(), 1001);
    let io = json(&run.join("io.json"));
    assert_eq!(io["agents"][0]["late_answers"], 0, "{io}");
    // The drives applied torques and their loads moved; nothing malformed either way.
    for dr in drives_report["drives"].as_array().unwrap() {
        assert!(dr["rpdos_applied"].as_u64().unwrap() >= 1000 && dr["malformed"] == 0, "{drives_report}");
    }
    assert!(drives_report["positions_rad"].as_array().unwrap().iter().any(|p| p.as_f64().unwrap().abs() > 1e-6), "{drives_report}");
    assert_eq!(drives_report["can_malformed"], 0);
    // The sensor streamed to the IO process and was told to stop at shutdown.
    assert!(sensor_report["starts"].as_u64().unwrap() >= 1 && sensor_report["stops"].as_u64().unwrap() >= 1, "{sensor_report}");
    assert!(sensor_report["owner"].is_string(), "{sensor_report}");
}

#[test]
fn bad_device_keys_are_named_by_file_line_and_field() {
    let dir = tmp("bad");
    for (from, to, field) in [
        ("nodes = [1, 2]", "nodes = [1, 1]", "agents[0].io.drives.nodes[1]"),
        ("counts_per_rev = 1048576", "counts_per_rev = 0", "agents[0].io.drives.counts_per_rev"),
        ("heartbeat_ms = 10", "heartbeat_ms = 50", "agents[0].io.drives.heartbeat_ms"),
        ("mode = \"hil\"", "mode = \"hardware\"", "agents[0].io.drives.local"),
        ("timeout = 0.005", "timeout = -1.0", "agents[0].io.netft.timeout"),
        ("transport = \"cannelloni\"", "transport = \"carrier-pigeon\"", "transport"),
        ("gear = [1.0, 1.0]", "gear = [1.0, 5000.0]", "agents[0].io.drives.gear[1]"),
        ("pdo_timeout = 0.03", "pdo_timeout = 1e300", "agents[0].io.drives.pdo_timeout"),
        ("startup_timeout = 5.0", "startup_timeout = 1e30", "agents[0].io.startup_timeout"),
        ("timeout = 0.005", "timeout = 0.005\ncalinfo = \"sensor:49151\"", "agents[0].io.netft.calinfo"),
        ("timeout = 0.005", "timeout = 0.005\nhttp = \"192.168.1.1\"", "agents[0].io.netft.http"),
        ("rated_torque = 20.0", "rated_torque = -2.0", "agents[0].io.drives.rated_torque"),
    ] {
        let good = std::fs::read_to_string(scenario("s12_force_control_hil.toml")).unwrap();
        assert!(good.contains(from));
        let path = dir.join("bad.toml");
        std::fs::write(&path, good.replacen(from, to, 1)).unwrap();
        let o = cohort(&["check", path.to_str().unwrap()]);
        let out = text(&o);
        assert_eq!(o.status.code(), Some(2), "{to}: {out}");
        assert!(out.contains(&format!("{}:", path.display())) && out.contains(field), "{to}: {out}");
        let line =
            out.split(&format!("{}:", path.display())).nth(1).and_then(|r| r.split(':').next()).and_then(|l| l.parse::<usize>().ok());
        assert!(line.is_some(), "{to}: no line in {out}");
    }
}

#[test]
fn real_time_through_the_devices_accounts_for_every_period_and_cleans_up() {
    let _serial = serial();
    let dir = tmp("realtime");
    let run = dir.join("run");
    let child = Command::new(bin())
        .args([
            "launch",
            &scenario("s12_force_control_hil.toml"),
            "--mode",
            "realtime",
            "--duration",
            "1",
            "--record",
            run.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let o = child.wait_with_output().unwrap();
    let out = text(&o);
    // This shared VM may stall and fault the agent (then the criteria fail): both are
    // outcomes of a run; a crash or a lost period is not.
    assert!(matches!(o.status.code(), Some(0) | Some(1)), "{out}");
    assert!(!out.contains("process exited") && !out.contains("panicked"), "{out}");
    let timing = json(&run.join("timing.json"));
    let io = json(&run.join("io.json"));
    assert!(timing["ticks"].as_u64().is_some_and(|t| t > 0), "{timing}");
    // Every tick the scheduler released went through the devices, or was skipped as stale
    // after a stall of the IO process (counted; real drives are never sent old torques).
    let (periods, skipped) = (io["agents"][0]["periods"].as_u64().unwrap(), io["ticks_skipped"].as_u64().unwrap());
    assert_eq!(Some(periods + skipped), timing["ticks"].as_u64(), "{io}");
    assert!(io["agents"][0]["late_answers"].as_u64().is_some() && io["plant_late"].as_u64().is_some());
    // However the machine stalled, the drives were brought to their orderly end, as the
    // drives themselves report it, and said nothing after it.
    assert_orderly_end(&io, &json(&run.join("devices_sim.json")));
    assert!(out.contains("drives at the end: node 1 switch on disabled / pre-operational"), "{out}");
    assert!(leftovers(pid).is_empty(), "shared memory left behind: {:?}", leftovers(pid));
}

/// The master's contract on the wire, in real time, as the simulated drives received it
/// (kernel arrival times on their socket): from the first NMT start to the NMT command of the
/// orderly end — start-up and end included — SYNC never paused for a heartbeat period (10
/// ms), and no master heartbeat was missed (gaps under two heartbeat periods; measured on
/// this VM: 10.7–11.1 ms, one period plus the control period it waits for); far inside the
/// drives' consumer time (3 × 10 ms), so no drive ever lost the master. A machine that
/// stalls the IO process longer makes a run fail the contract; the run is tried again, at
/// most three times.
#[test]
fn real_time_the_wire_contract_holds_from_the_first_nmt_start_to_the_end() {
    let _serial = serial();
    let dir = tmp("wire");
    let run = dir.join("run");
    let heartbeat_ms = 10.0;
    let mut last = String::new();
    for attempt in 1..=3 {
        let _ = std::fs::remove_dir_all(&run);
        let o = cohort(&[
            "launch",
            &scenario("s12_force_control_hil.toml"),
            "--mode",
            "realtime",
            "--duration",
            "2",
            "--record",
            run.to_str().unwrap(),
        ]);
        let out = text(&o);
        assert!(matches!(o.status.code(), Some(0) | Some(1)) && !out.contains("panicked"), "{out}");
        let sim = json(&run.join("devices_sim.json"));
        let wire = &sim["robots"][0]["wire"];
        let (sync_gap, hb_gap) = (wire["sync_gap_max_ms"].as_f64().unwrap(), wire["heartbeat_gap_max_ms"].as_f64().unwrap());
        println!("attempt {attempt}: {wire}");
        assert!(out.contains("io agent 0: on the wire (drives' kernel timestamps, start to end): longest gap without SYNC"), "{out}");
        assert_eq!(wire["ended"], true, "the orderly end reached the wire: {wire}");
        assert_eq!(wire["unstamped_frames"], 0, "every frame has a kernel timestamp: {wire}");
        let emcys: u64 = sim["robots"][0]["drives"].as_array().unwrap().iter().map(|d| d["emcys_sent"].as_u64().unwrap()).sum();
        if sync_gap < heartbeat_ms && hb_gap < 2.0 * heartbeat_ms {
            // Held on the wire: and so no drive raised anything, and both ended as they should.
            assert!(wire["syncs"].as_u64().unwrap() >= 2000 && wire["heartbeats"].as_u64().unwrap() >= 190, "{wire}");
            assert_eq!(emcys, 0, "{sim}");
            assert_orderly_end(&json(&run.join("io.json")), &sim);
            return;
        }
        last = format!("attempt {attempt}: SYNC gap {sync_gap:.1} ms, heartbeat gap {hb_gap:.1} ms (EMCYs {emcys}): {wire}");
        eprintln!("{last}; the machine stalled the IO process, trying again");
    }
    panic!("three runs broke the drives' heartbeat contract on the wire; {last}");
}

/// Every drive ended switch on disabled and NMT pre-operational, as the IO process saw it
/// (`io.json`) and as the simulated drives themselves were left (`devices_sim.json`), and no
/// drive sent an EMCY in the 100 ms watched after the end.
fn assert_orderly_end(io: &serde_json::Value, sim: &serde_json::Value) {
    for d in io["agents"][0]["drives_at_end"].as_array().unwrap() {
        assert_eq!((d["power"].as_str(), d["nmt"].as_str()), (Some("switch on disabled"), Some("pre-operational")), "{io}");
    }
    let ends = sim["robots"][0]["drives_at_end"].as_array().unwrap();
    assert_eq!(ends.len(), 2, "{sim}");
    for d in ends {
        assert_eq!(
            (d["power"].as_str(), d["nmt"].as_str(), d["emcys_after_end"].as_u64()),
            (Some("switch on disabled"), Some("pre-operational"), Some(0)),
            "{sim}"
        );
    }
}

/// Pid of the IO process of the run writing to `run`.
fn io_pid(run: &Path) -> Option<i32> {
    // The IO process is `cohort role io --plan RUN/plan.json`.
    let want = run.join("plan.json").display().to_string();
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: i32 = e.file_name().to_string_lossy().parse().ok()?;
        let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
        let args: Vec<String> = cmd.split(|&b| b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
        (args.iter().any(|a| a == "io") && args.iter().any(|a| a == "role") && args.contains(&want)).then_some(pid)
    })
}

#[test]
fn drives_stop_themselves_when_the_io_process_dies() {
    let _serial = serial();
    let dir = tmp("watchdog");
    let (master, drives) = (free_port(), free_port());
    let (m, d) = (master.to_string(), drives.to_string());
    let drive_proc = device(&["drives", "--bind", &d, "--peer", &m, "--nodes", "1,2"]);
    // Hardware mode without a force sensor: the drives alone, commanded by the arm's law.
    let text12 = std::fs::read_to_string(scenario("s12_force_control_hil.toml"))
        .unwrap()
        .replace("mode = \"hil\"", "mode = \"hardware\"")
        .replace("transport = \"cannelloni\"", &format!("transport = \"cannelloni\"\nlocal = \"{m}\"\nremote = \"{d}\""))
        .replace("offset = [0.0, 0.0]", "offset = [1.1162026186146694, -1.4301694697300469]");
    let text12 = text12[..text12.find("[agents.io.netft]").unwrap()].to_string() + "\n[criteria]\n";
    let file = dir.join("hardware.toml");
    std::fs::write(&file, text12).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(200));
    let run = dir.join("run");
    let launch = Command::new(bin())
        .args([
            "launch",
            file.to_str().unwrap(),
            "--mode",
            "realtime",
            "--duration",
            "30",
            "--hold-limit",
            "10",
            "--record",
            run.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the IO process runs (its devices are up once the run has begun), then kill it.
    let t0 = std::time::Instant::now();
    let pid = loop {
        if let Some(p) = io_pid(&run).filter(|_| run.join("plan.json").exists()) {
            break p;
        }
        assert!(t0.elapsed().as_secs() < 20, "no IO process");
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    std::thread::sleep(std::time::Duration::from_millis(800));
    // SAFETY: signalling a process of this test's run.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let o = launch.wait_with_output().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(200));
    let report = finish(drive_proc);
    // The supervisor saw the IO process die and ended the run.
    assert!(text(&o).contains("io process killed by SIGKILL"), "{}", text(&o));
    // No quick stop came from the master (it was killed): the drives stopped themselves, one
    // heartbeat EMCY each, power off the motors, zero torque.
    assert_eq!(report["enabled"], serde_json::json!([false, false]), "{report}");
    assert_eq!(report["torque_nm"], serde_json::json!([0.0, 0.0]), "{report}");
    for dr in report["drives"].as_array().unwrap() {
        assert!(dr["emcys_sent"].as_u64().unwrap() >= 1 && dr["rpdos_applied"].as_u64().unwrap() > 100, "{report}");
    }
}
