//! Interoperability with independent implementations of the device protocols, so our IO code is
//! not only ever checked against the simulated devices it was written with:
//!
//! - S9's arm in hardware mode, real time: our IO process configures, runs and ends CiA 402
//!   drives whose CANopen stack is the Python `canopen` package (tests/python/canopen_drives.py,
//!   on cannelloni CAN-over-UDP) and reads a fake Net F/T written from ATI's interface
//!   description (tests/python/netft_sensor.py: RDT and READCALINFO);
//! - S5's two WMMs in hardware mode, real time, both robots' eight drives (nodes 1–8) on one
//!   bus served by one canopen_drives.py process: one master, one SYNC, one heartbeat for
//!   all; a `cohort device netft` per wrist;
//! - the published `pynetft` client (netft-cpp inside) reads our simulated Net F/T, `cohort
//!   device netft`: calibration from its web page, records, sequence numbers, bias.
//!
//! Needs python3 with canopen, python-can and pynetft (`.ci/run` installs them and runs these).

mod common;

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::net::{TcpListener, UdpSocket};
use std::path::Path;
use std::process::{Child, Command, Stdio};

use common::{bin, cohort, json, scenario, text, Serial};

static SERIAL: Serial = Serial::new();

fn python(script: &str) -> String {
    format!("{}/tests/python/{script}", env!("CARGO_MANIFEST_DIR"))
}

fn udp_port() -> String {
    UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().to_string()
}

fn tcp_port() -> String {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().to_string()
}

/// A Python device, started and waited for until it prints its `ready` line (importing its
/// packages takes a while); its stderr goes to `err`.
fn start_python(script: &str, args: &[&str], err: &Path) -> Child {
    let mut c = Command::new("python3")
        .arg(python(script))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::from(File::create(err).unwrap()))
        .spawn()
        .expect("python3");
    let mut line = String::new();
    let _ = BufReader::new(c.stdout.as_mut().unwrap()).read_line(&mut line);
    if !line.contains("ready") {
        let _ = c.kill();
        let _ = c.wait();
        panic!("{script} did not start: {line}{}", std::fs::read_to_string(err).unwrap_or_default());
    }
    c
}

/// SIGTERM, then the JSON report the Python device writes on its way out.
fn finish_python(c: Child, report: &Path, err: &Path) -> serde_json::Value {
    // SAFETY: signalling our own child.
    unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
    let o = c.wait_with_output().unwrap();
    assert!(report.exists(), "{}: no report ({}): {}", report.display(), o.status, std::fs::read_to_string(err).unwrap_or_default());
    json(report)
}

/// `cohort device …`, waited for until it says where it listens: its first line on stderr
/// (`simulated Net F/T: RDT on ADDR…`) comes once its sockets are bound. The rest of its
/// stderr is read by a thread, so a later warning never meets a closed pipe.
struct Device {
    child: Child,
    stderr: std::thread::JoinHandle<String>,
}

fn start_device(args: &[&str], ready: &str) -> Device {
    let mut child =
        Command::new(bin()).arg("device").args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("cohort device");
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    let _ = err.read_line(&mut line);
    if !line.contains(ready) {
        let _ = child.kill();
        let _ = child.wait();
        panic!("cohort device {args:?} did not start: {line}");
    }
    let stderr = std::thread::spawn(move || {
        let mut rest = line;
        let _ = std::io::Read::read_to_string(&mut err, &mut rest);
        rest
    });
    Device { child, stderr }
}

/// SIGTERM, then the JSON report the device prints on stdout on its way out.
fn finish_device(d: Device) -> serde_json::Value {
    // SAFETY: signalling our own child.
    unsafe { libc::kill(d.child.id() as i32, libc::SIGTERM) };
    let o = d.child.wait_with_output().unwrap();
    let err = d.stderr.join().unwrap_or_default();
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}{err}", String::from_utf8_lossy(&o.stdout)))
}

/// S9's arm (wall, hybrid impedance controller) with its devices attached, hardware mode. The
/// drives start at zero counts: the offsets put the model's joints where S9's arm starts (at
/// q = 0 the stretched-out arm is singular and its controller commands nothing). The sensor's
/// silence timeout is 20 ms instead of 5 ms: the fake sensor paces its records with Python's
/// sleep; drives and master keep their defaults (30 ms).
const SCENARIO: &str = r#"
id = "interop"
title = "S9's arm through independent devices: canopen drives, a Python Net F/T"
duration = 2.0
period = 0.001

[io]
mode = "hardware"

[plant]
kind = "arm"
substeps = 4
wall = { x_w = 0.6, k_e = 5000.0, b_e = 50.0 }

[[agents]]
name = "arm"
limits = [50.0, 50.0]
[agents.robot]
shoulder = [0.0, 0.0]
q = [1.1162026186146694, -1.4301694697300469]
[agents.controller]
kind = "hybrid_impedance"
f_d = 10.0
base = [0.0, 0.0]
reference = { start = 0.35 }

[agents.io]
answer_timeout = 0.0005
startup_timeout = 5.0

[agents.io.drives]
transport = "cannelloni"
local = "@MASTER@"
remote = "@DRIVES@"
nodes = [1, 2]
counts_per_rev = 1048576
sign = [1.0, 1.0]
gear = [1.0, 1.0]
offset = [1.1162026186146694, -1.4301694697300469]
heartbeat_ms = 10
heartbeat_timeout = 0.03
pdo_timeout = 0.03
torque_limit = 3000

[agents.io.netft]
address = "@RDT@"
calibration = "tcp"
calinfo = "@CALINFO@"
timeout = 0.02
mount_angle = 0.0

[criteria]
"#;

/// The sensed wrench: 5 N along the sensor's x axis.
const WRENCH: &str = "--wrench=-5,0,0,0,0,0";

/// Column `name` of a CSV, as numbers.
fn column(csv: &str, name: &str) -> Vec<f64> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
    lines.map(|l| l.split(',').nth(i).unwrap().parse().unwrap()).collect()
}

/// One real-time hardware-mode run against the Python devices: what must hold whatever the
/// machine does is asserted; what a stalled VM can disturb (a device fault from a late frame,
/// the drives losing the master's heartbeat) is returned as `Err` for the caller to retry.
fn run_once(dir: &Path, attempt: u32) -> Result<(), String> {
    let (master, drives, rdt, calinfo) = (udp_port(), udp_port(), udp_port(), tcp_port());
    let (drives_report, sensor_report) = (dir.join(format!("drives{attempt}.json")), dir.join(format!("sensor{attempt}.json")));
    let (drives_err, sensor_err) = (dir.join(format!("drives{attempt}.err")), dir.join(format!("sensor{attempt}.err")));
    let drive_proc = start_python(
        "canopen_drives.py",
        &["--bind", &drives, "--peer", &master, "--nodes", "1,2", "--report", drives_report.to_str().unwrap()],
        &drives_err,
    );
    let sensor_proc = start_python(
        "netft_sensor.py",
        &["--bind", &rdt, "--calinfo", &calinfo, "--rate", "1000", WRENCH, "--report", sensor_report.to_str().unwrap()],
        &sensor_err,
    );
    let file = dir.join(format!("interop{attempt}.toml"));
    let scenario = SCENARIO.replace("@MASTER@", &master).replace("@DRIVES@", &drives).replace("@RDT@", &rdt).replace("@CALINFO@", &calinfo);
    std::fs::write(&file, scenario).unwrap();
    let run = dir.join(format!("run{attempt}"));
    let o = cohort(&["launch", file.to_str().unwrap(), "--mode", "realtime", "--io", "hardware", "--record", run.to_str().unwrap()]);
    let out = text(&o);
    let drv = finish_python(drive_proc, &drives_report, &drives_err);
    let sensor = finish_python(sensor_proc, &sensor_report, &sensor_err);

    // The drives came up: configured over SDO by our master, started, enabled.
    assert!(!out.contains("failed during start-up") && !out.contains("panicked"), "{out}");
    assert!(matches!(o.status.code(), Some(0 | 1)), "{out}");
    let io = json(&run.join("io.json"));
    let agent = &io["agents"][0];
    let events: Vec<&str> = agent["events"].as_array().unwrap().iter().filter_map(|e| e.as_str()).collect();
    for node in [1, 2] {
        for what in ["configured; NMT start sent", "operational (first TPDO)", "operation enabled"] {
            let want = format!("node {node}: {what}");
            assert!(events.iter().any(|e| e.ends_with(&want)), "no `{want}` in {io}");
        }
    }
    // The orderly end, as our master saw it and as the canopen drives themselves were left.
    let ends = agent["drives_at_end"].as_array().unwrap();
    assert_eq!(ends.len(), 2, "{io}");
    for d in ends {
        assert_eq!((d["power"].as_str(), d["nmt"].as_str()), (Some("switch on disabled"), Some("pre-operational")), "{io}");
        assert!(d["watches_master"] == true && d["consumer_off"] == true, "{io}");
    }
    assert!(drv["errors"].as_array().unwrap().is_empty() && drv["malformed"] == 0, "{drv}");
    for d in drv["drives"].as_array().unwrap() {
        assert_eq!((d["power"].as_str(), d["nmt"].as_str()), (Some("switch on disabled"), Some("pre-operational")), "{drv}");
        assert!(d["consumer_ever_set"] == true && d["consumer_cleared"] == true, "0x1016:01 not cleared at the end: {drv}");
        // The mapping the master wrote by SDO is the one the canopen stack's PDO maps use.
        let map = |p: &str| d["pdos"][p]["map"].clone();
        assert_eq!(map("rpdo1"), serde_json::json!(["0x6040:00/16", "0x6071:00/16"]), "{drv}");
        assert_eq!(map("tpdo1"), serde_json::json!(["0x6041:00/16", "0x6064:00/32", "0x6077:00/16"]), "{drv}");
        assert_eq!(map("tpdo2"), serde_json::json!(["0x606C:00/32", "0x6061:00/8"]), "{drv}");
        assert_eq!(
            (d["mode_display"].as_i64(), d["abort_option"].as_i64(), d["heartbeat_producer_ms"].as_i64()),
            (Some(10), Some(3), Some(10)),
            "{drv}"
        );
        assert!(d["sdo_refused"] == 0 && d["rpdos_short"] == 0, "{drv}");
        // SYNC and RPDOs every period of the 2 s run; TPDO1 and TPDO2 answered each SYNC.
        let (syncs, rpdos, tpdos) = (d["syncs"].as_u64().unwrap(), d["rpdos_applied"].as_u64().unwrap(), d["tpdos_sent"].as_u64().unwrap());
        assert!(syncs >= 2000 && rpdos >= 1990 && tpdos >= 2 * 1990, "{drv}");
        assert!(d["position_rad"].as_f64().unwrap().abs() > 1e-3, "the controller's torques moved no motor: {drv}");
    }
    // Our master and the canopen stack understood each other's every frame.
    for c in [&agent["can"]["malformed"], &agent["master"]["malformed"], &agent["master"]["unexpected"], &agent["netft"]["malformed"]] {
        assert_eq!(c, 0, "{io}");
    }
    // The fake sensor was calibrated over READCALINFO, streamed to us and was stopped; every
    // force reading is its 5 N, turned into the world frame.
    assert!(sensor["calinfo_requests"].as_u64() >= Some(1) && sensor["starts"].as_u64() >= Some(1), "{sensor}");
    assert!(sensor["stops"].as_u64() >= Some(1) && sensor["bad_requests"] == 0, "{sensor}");
    assert_eq!(agent["netft"]["lost"], 0, "{io}");
    let rows = std::fs::read_to_string(run.join("io_agent0.csv")).unwrap();
    for (fx, fy) in column(&rows, "fx").into_iter().zip(column(&rows, "fy")) {
        assert!(((fx * fx + fy * fy).sqrt() - 5.0).abs() < 1e-5, "force ({fx}, {fy}) is not the sensor's 5 N");
    }
    assert!(column(&rows, "tau1").iter().any(|t| t.abs() > 1.0), "the controller commanded no torque");

    // What a stall of this VM can break: a device fault in the run, or the drives' watch on the
    // master's heartbeat (3 periods, 30 ms) running out.
    let emcy_8130: u64 = drv["drives"].as_array().unwrap().iter().map(|d| d["emcy_8130"].as_u64().unwrap()).sum();
    let losses: u64 = drv["drives"].as_array().unwrap().iter().map(|d| d["heartbeat_losses"].as_u64().unwrap()).sum();
    let faults = agent["faults"].as_array().unwrap();
    if o.status.success() && faults.is_empty() && emcy_8130 == 0 && losses == 0 {
        println!("attempt {attempt}: clean; late answers {}, drives {drv}", agent["late_answers"]);
        return Ok(());
    }
    let gaps: Vec<_> = drv["drives"].as_array().unwrap().iter().map(|d| d["master_heartbeat_gap_max_ms"].clone()).collect();
    Err(format!(
        "attempt {attempt}: exit {:?}, faults {faults:?}, EMCY 0x8130 {emcy_8130}, heartbeat losses {losses} (longest master heartbeat gap {gaps:?} ms)",
        o.status.code()
    ))
}

/// Our IO process against independent devices, in real time: start-up by SDO, the PDO
/// mapping honoured by the canopen stack, the force path through READCALINFO and RDT, and the
/// orderly end (both sides agree: switch on disabled, pre-operational, consumer off). Tried
/// up to three times while only the machine's stalls disturb it; any other failure fails at
/// once.
#[test]
#[ignore = "needs python3 with canopen and python-can (pip install canopen python-can); .ci/run installs them and runs it"]
fn our_master_runs_and_ends_drives_built_on_the_python_canopen_stack() {
    let _serial = SERIAL.lock();
    let dir = common::tmp("interop", "canopen");
    let mut last = String::new();
    for attempt in 1..=3 {
        match run_once(&dir, attempt) {
            Ok(()) => return,
            Err(e) => {
                eprintln!("{e}; the machine stalled a device or the master, trying again");
                last = e;
            }
        }
    }
    panic!("three real-time runs were disturbed; the last: {last}");
}

/// Where S5's two WMMs start: the arm joint angles at which their drives' encoders read zero
/// (a drive starts at zero counts), as in tests/io_wmm.rs.
const WMM_OFFSETS: [&str; 2] =
    ["[0.0, 0.0, 0.15814383185108533, -1.8052197501685765]", "[0.0, 0.0, -0.07897005001384713, 1.7393844106510001]"];

/// The mapping our master writes by SDO (docs/protocols.md), as the canopen stack reads it back.
fn assert_cst_mapping(d: &serde_json::Value, report: &serde_json::Value) {
    let map = |p: &str| d["pdos"][p]["map"].clone();
    assert_eq!(map("rpdo1"), serde_json::json!(["0x6040:00/16", "0x6071:00/16"]), "{report}");
    assert_eq!(map("tpdo1"), serde_json::json!(["0x6041:00/16", "0x6064:00/32", "0x6077:00/16"]), "{report}");
    assert_eq!(map("tpdo2"), serde_json::json!(["0x606C:00/32", "0x6061:00/8"]), "{report}");
    let pdos: Vec<&String> = d["pdos"].as_object().unwrap().keys().collect();
    assert_eq!(pdos, ["rpdo1", "tpdo1", "tpdo2"], "only the CST PDOs stay enabled: {report}");
}

/// S5 in hardware mode, both robots on one cannelloni bus (the same `local` socket: one
/// master), a `cohort device netft` per wrist (READCALINFO over TCP). The period is 2 ms, not
/// S5's 1 ms: one Python process answering eight drives' SYNCs takes ~0.5 ms of CPU a period
/// (the canopen package packs every TPDO) and, on a two-core machine whose real-time processes
/// preempt it at launch, falls behind for good at 1 kHz (its socket then overflows: SYNC and
/// heartbeats are dropped). Eight CST drives are ~2300 bits of CAN frames a period; a real
/// 1 Mbit/s bus carries that at no less than ~3 ms anyway.
fn wmm_scenario(master: &str, drives: &str, sensors: &[(String, String); 2]) -> String {
    let io = |i: usize, nodes: &str| {
        let (rdt, calinfo) = &sensors[i];
        format!(
            "[agents.io]\nanswer_timeout = 0.001\nstartup_timeout = 5.0\n[agents.io.drives]\ntransport = \"cannelloni\"\n\
             local = \"{master}\"\nremote = \"{drives}\"\nnodes = {nodes}\ncounts_per_rev = 1048576\noffset = {}\n\
             heartbeat_ms = 10\nheartbeat_timeout = 0.03\npdo_timeout = 0.03\n[agents.io.netft]\naddress = \"{rdt}\"\n\
             calibration = \"tcp\"\ncalinfo = \"{calinfo}\"\ntimeout = 0.02\nmount_angle = 0.0\n",
            WMM_OFFSETS[i]
        )
    };
    let s5 = std::fs::read_to_string(scenario("s05_two_wmm_bar.toml")).unwrap();
    let text = s5
        .replacen("[plant]", "[io]\nmode = \"hardware\"\n\n[plant]", 1)
        .replacen("period = 0.001\n", "period = 0.002\n", 1)
        .replacen("internal_force = 1.0\n\n[[agents]]", &format!("internal_force = 1.0\n{}\n[[agents]]", io(0, "[1, 2, 3, 4]")), 1)
        .replacen("[criteria]", &format!("{}\n[criteria]", io(1, "[5, 6, 7, 8]")), 1);
    assert_eq!(text.matches("[agents.io.drives]").count(), 2, "S5 changed shape: {text}");
    assert!(text.contains("period = 0.002\n") && text.contains("mode = \"hardware\""), "{text}");
    text
}

/// One real-time run of S5's two WMMs against eight canopen drives on one bus; as `run_once`:
/// what a stalled machine cannot break is asserted, what it can is returned as `Err`.
fn run_wmm_once(dir: &Path, attempt: u32) -> Result<(), String> {
    let (master, drives) = (udp_port(), udp_port());
    let sensors = [(udp_port(), tcp_port()), (udp_port(), tcp_port())];
    let (drives_report, drives_err) = (dir.join(format!("drives{attempt}.json")), dir.join(format!("drives{attempt}.err")));
    let drive_proc = start_python(
        "canopen_drives.py",
        &["--bind", &drives, "--peer", &master, "--nodes", "1,2,3,4,5,6,7,8", "--report", drives_report.to_str().unwrap()],
        &drives_err,
    );
    // The sensed wrench: 1 N along each sensor's x axis, in counts of 1e-6 N.
    let netft = |(rdt, calinfo): &(String, String)| {
        start_device(&["netft", "--bind", rdt, "--calinfo", calinfo, "--rate", "1000", "--wrench=-1,0,0,0,0,0"], &format!("RDT on {rdt}"))
    };
    let sensor_procs = [netft(&sensors[0]), netft(&sensors[1])];
    let file = dir.join(format!("wmm{attempt}.toml"));
    std::fs::write(&file, wmm_scenario(&master, &drives, &sensors)).unwrap();
    let run = dir.join(format!("wmm-run{attempt}"));
    let (file, record) = (file.to_str().unwrap(), run.to_str().unwrap());
    let o = cohort(&["launch", file, "--io", "hardware", "--mode", "realtime", "--duration", "2", "--record", record]);
    let out = text(&o);
    let drv = finish_python(drive_proc, &drives_report, &drives_err);
    let sensor_reports = sensor_procs.map(finish_device);

    assert!(!out.contains("panicked"), "{out}");
    // A drive the starved Python process answered too late at start-up (an SDO timeout) is
    // the machine's; any other start-up failure is ours.
    if o.status.code() == Some(2) && out.contains("(SDO timeout, every retry)") {
        return Err(format!("attempt {attempt}: start-up SDO timeout (python lag {} ms)", drv["lag_max_ms"]));
    }
    assert!(matches!(o.status.code(), Some(0 | 1)) && !out.contains("failed during start-up"), "{out}");
    // One bus, one master: both robots on bus 0, each sharing it with the other.
    assert!(out.contains("io agent 0: its drives share bus 0 with agent 1 (one master, one SYNC)"), "{out}");
    let io = json(&run.join("io.json"));
    let agents = io["agents"].as_array().unwrap();
    assert_eq!(agents.len(), 2, "{io}");
    for (i, a) in agents.iter().enumerate() {
        assert_eq!((a["robot"].as_str(), a["bus"].as_u64(), a["force_sensor"].as_bool()), (Some("wmm"), Some(0), Some(true)), "{a}");
        assert_eq!(a["shares_bus_with"], serde_json::json!([1 - i]), "{a}");
        let events: Vec<&str> = a["events"].as_array().unwrap().iter().filter_map(|e| e.as_str()).collect();
        for node in 4 * i + 1..=4 * i + 4 {
            for what in ["configured; NMT start sent", "operational (first TPDO)", "operation enabled"] {
                let want = format!("node {node}: {what}");
                assert!(events.iter().any(|e| e.ends_with(&want)), "no `{want}` in {a}");
            }
        }
        // The orderly end, as our master saw it.
        let ends = a["drives_at_end"].as_array().unwrap();
        let nodes: Vec<u64> = ends.iter().map(|d| d["node"].as_u64().unwrap()).collect();
        assert_eq!(nodes, (4 * i as u64 + 1..=4 * i as u64 + 4).collect::<Vec<_>>(), "{a}");
        for d in ends {
            assert_eq!((d["power"].as_str(), d["nmt"].as_str()), (Some("switch on disabled"), Some("pre-operational")), "{a}");
        }
        for c in [&a["can"]["malformed"], &a["master"]["malformed"], &a["netft"]["malformed"], &a["netft"]["lost"]] {
            assert_eq!(c, 0, "{a}");
        }
    }
    assert_eq!(agents[0]["master"]["syncs"], agents[1]["master"]["syncs"], "one master: {io}");
    // The canopen drives: every node left as the master left it, with the CST mapping.
    assert!(drv["errors"].as_array().unwrap().is_empty() && drv["malformed"] == 0 && drv["foreign"] == 0, "{drv}");
    let ds = drv["drives"].as_array().unwrap();
    assert_eq!(ds.iter().map(|d| d["node"].as_u64().unwrap()).collect::<Vec<_>>(), (1..=8).collect::<Vec<_>>(), "{drv}");
    for d in ds {
        assert_eq!((d["power"].as_str(), d["nmt"].as_str()), (Some("switch on disabled"), Some("pre-operational")), "{drv}");
        assert_cst_mapping(d, &drv);
        assert_eq!(
            (d["mode_display"].as_i64(), d["abort_option"].as_i64(), d["heartbeat_producer_ms"].as_i64()),
            (Some(10), Some(3), Some(10)),
            "{drv}"
        );
        assert!(d["consumer_ever_set"] == true && d["sdo_refused"] == 0 && d["rpdos_short"] == 0, "{drv}");
    }
    // Each wrist sensor calibrated over READCALINFO, streamed to us and was stopped; every
    // reading is its 1 N along the sensor's (= link 2's) x axis.
    for r in &sensor_reports {
        assert!(r["calinfo_requests"].as_u64() >= Some(1) && r["starts"].as_u64() >= Some(1), "{r}");
        assert!(r["stops"].as_u64() >= Some(1) && r["bad_requests"] == 0, "{r}");
    }
    let rows: Vec<String> = (0..2).map(|i| std::fs::read_to_string(run.join(format!("io_agent{i}.csv"))).unwrap()).collect();
    for csv in &rows {
        for (fx, fy) in column(csv, "fx_link2").into_iter().zip(column(csv, "fy_link2")) {
            assert!((fx + 1.0).abs() < 1e-5 && fy.abs() < 1e-5, "force ({fx}, {fy}) in link 2's frame is not the sensor's 1 N");
        }
    }

    // What a stall of this VM can break: the drives' watch on the master's heartbeat, a device
    // fault in the run, an SDO of the orderly end answered past its 0.5 s.
    let sum = |k: &str| ds.iter().map(|d| d[k].as_u64().unwrap()).sum::<u64>();
    let (emcy_8130, losses) = (sum("emcy_8130"), sum("heartbeat_losses"));
    let faults: Vec<_> = agents.iter().flat_map(|a| a["faults"].as_array().unwrap().clone()).collect();
    let consumers_off = agents.iter().flat_map(|a| a["drives_at_end"].as_array().unwrap()).all(|d| d["consumer_off"] == true)
        && ds.iter().all(|d| d["consumer_cleared"] == true);
    if !(o.status.success() && faults.is_empty() && emcy_8130 == 0 && losses == 0 && consumers_off) {
        let gaps: Vec<_> = ds.iter().map(|d| d["master_heartbeat_gap_max_ms"].clone()).collect();
        return Err(format!(
            "attempt {attempt}: exit {:?}, faults {faults:?}, EMCY 0x8130 {emcy_8130}, heartbeat losses {losses}, consumers off {consumers_off} \
             (longest master heartbeat gap {gaps:?} ms, python lag up to {} ms)",
            o.status.code(),
            drv["lag_max_ms"]
        ));
    }
    // A clean run: SYNC and an RPDO every period of the 1000 (2 s at 2 ms) for every node,
    // each answered by TPDO1 and TPDO2; the master's orderly end confirmed by all eight.
    for d in ds {
        let (syncs, rpdos, tpdos) = (d["syncs"].as_u64().unwrap(), d["rpdos_applied"].as_u64().unwrap(), d["tpdos_sent"].as_u64().unwrap());
        let node = &d["node"];
        assert!(syncs >= 1000 && rpdos >= 990 && tpdos >= 2 * 990, "node {node}: {syncs} SYNCs, {rpdos} RPDOs, {tpdos} TPDOs: {drv}");
    }
    // The wheels' torques reached their drives: commanded (nonzero in the readings) and turning
    // the canopen drives' motors (nodes 1, 2 and 5, 6).
    for csv in &rows {
        for wheel in ["tau_r", "tau_l"] {
            assert!(column(csv, wheel).iter().any(|t| t.abs() > 0.1), "no {wheel} commanded");
        }
    }
    for d in ds.iter().filter(|d| matches!(d["node"].as_u64(), Some(1 | 2 | 5 | 6))) {
        assert!(d["position_rad"].as_f64().unwrap().abs() > 1e-3, "wheel node {} did not turn: {drv}", d["node"]);
    }
    println!(
        "attempt {attempt}: clean; late answers {} / {}, TPDOs after the end {} (answers to the end's last SYNCs), python lag up to {} ms",
        agents[0]["late_answers"], agents[0]["periods"], agents[0]["master"]["tpdos_after_end"], drv["lag_max_ms"]
    );
    Ok(())
}

/// Both of S5's robots on one bus, their eight drives the canopen stack's: our one master
/// configures, runs and ends them all (one SYNC, one heartbeat), the wheels' torques turn
/// them, and both sides agree on the end. Tried up to three times while only the machine's
/// stalls disturb it.
#[test]
#[ignore = "needs python3 with canopen and python-can (pip install canopen python-can); .ci/run installs them and runs it"]
fn our_master_runs_two_wmms_on_one_bus_of_eight_canopen_drives() {
    let _serial = SERIAL.lock();
    let dir = common::tmp("interop", "wmm");
    let mut last = String::new();
    for attempt in 1..=3 {
        match run_wmm_once(&dir, attempt) {
            Ok(()) => return,
            Err(e) => {
                eprintln!("{e}; the machine stalled a device or the master, trying again");
                last = e;
            }
        }
    }
    panic!("three real-time runs were disturbed; the last: {last}");
}

/// `cohort device netft` as an independent client reads it: `pynetft` discovers the
/// calibration from /netftapi2.xml, streams RDT and checks every record against the wrench and
/// the counts per unit the simulator was given; then a bias request zeroes the load. A client
/// starved past its receive timeout sends start again, and the sensor restarts its sequence
/// numbers at 1, which the client then counts as duplicates and out of order: such a run (the
/// simulator saw more than one start, or the client's only complaints are those counters) is
/// the machine's, and is tried again, at most three times; any other failure fails at once.
#[test]
#[ignore = "needs python3 with pynetft (pip install pynetft); .ci/run installs it and runs it"]
fn an_independent_netft_client_reads_our_simulated_sensor() {
    let _serial = SERIAL.lock();
    let mut last = String::new();
    for attempt in 1..=3 {
        let (rdt, http) = (udp_port(), tcp_port());
        let wrench = "--wrench=-5,1.5,2,0.25,-0.5,0.125";
        let counts = ["--counts-per-force", "1000000", "--counts-per-torque", "500000"];
        let mut args = vec!["netft", "--bind", &rdt, "--http", &http, "--rate", "1000", wrench];
        args.extend(counts);
        let sim = start_device(&args, &format!("simulated Net F/T: RDT on {rdt}"));
        let port = |a: &str| a.rsplit(':').next().unwrap().to_string();
        let c = Command::new("python3")
            .arg(python("netft_client.py"))
            .args(["127.0.0.1", &port(&rdt), &port(&http), wrench])
            .args(counts)
            .output()
            .expect("python3");
        let report = finish_device(sim);
        let out = text(&c);
        // The stream restarted (more than one start, or the client's only complaints are its
        // sequence counters: records numbered from 1 again).
        let complaints: Vec<&str> = out.lines().filter(|l| l.starts_with("netft client: ")).collect();
        let only_sequence =
            !complaints.is_empty() && complaints.iter().all(|l| l.contains("duplicate_count") || l.contains("out_of_order_count"));
        let restarted = report["starts"].as_u64().unwrap_or(0) > 1 || only_sequence;
        if !c.status.success() && restarted {
            last = format!("attempt {attempt}: the client started the stream {} times: {out}", report["starts"]);
            eprintln!("{last}; trying again");
            continue;
        }
        assert!(c.status.success() && out.contains("netft client: pynetft"), "{out}{report}");
        assert!(out.contains("lost 0, malformed 0"), "{out}");
        assert!(report["http_requests"].as_u64() >= Some(1) && report["starts"].as_u64() >= Some(1), "{report}");
        assert!(report["biases"] == 1 && report["stops"].as_u64() >= Some(1) && report["bad_requests"] == 0, "{report}");
        return;
    }
    panic!("three runs had the client restart its stream; the last: {last}");
}
