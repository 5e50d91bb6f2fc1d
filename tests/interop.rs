//! Interoperability with independent implementations of the device protocols, so our IO code is
//! not only ever checked against the simulated devices it was written with:
//!
//! - S9's arm in hardware mode, real time: our IO process configures, runs and ends CiA 402
//!   drives whose CANopen stack is the Python `canopen` package (tests/python/canopen_drives.py,
//!   on cannelloni CAN-over-UDP) and reads a fake Net F/T written from ATI's interface
//!   description (tests/python/netft_sensor.py: RDT and READCALINFO);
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

use common::{bin, cohort, json, text, Serial};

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

/// `cohort device netft` as an independent client reads it: `pynetft` discovers the
/// calibration from /netftapi2.xml, streams RDT and checks every record against the wrench and
/// the counts per unit the simulator was given; then a bias request zeroes the load.
#[test]
#[ignore = "needs python3 with pynetft (pip install pynetft); .ci/run installs it and runs it"]
fn an_independent_netft_client_reads_our_simulated_sensor() {
    let _serial = SERIAL.lock();
    let (rdt, http) = (udp_port(), tcp_port());
    let wrench = "--wrench=-5,1.5,2,0.25,-0.5,0.125";
    let sim = Command::new(bin())
        .args(["device", "netft", "--bind", &rdt, "--http", &http, "--rate", "1000", wrench])
        .args(["--counts-per-force", "1000000", "--counts-per-torque", "500000"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    let port = |a: &str| a.rsplit(':').next().unwrap().to_string();
    let c = Command::new("python3")
        .arg(python("netft_client.py"))
        .args(["127.0.0.1", &port(&rdt), &port(&http), wrench, "--counts-per-force", "1000000", "--counts-per-torque", "500000"])
        .output()
        .expect("python3");
    // SAFETY: signalling our own child.
    unsafe { libc::kill(sim.id() as i32, libc::SIGTERM) };
    let s = sim.wait_with_output().unwrap();
    let report: serde_json::Value = serde_json::from_slice(&s.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&s)));
    let out = text(&c);
    assert!(c.status.success() && out.contains("netft client: pynetft"), "{out}");
    assert!(out.contains("lost 0, malformed 0"), "{out}");
    assert!(report["http_requests"].as_u64() >= Some(1) && report["starts"].as_u64() >= Some(1), "{report}");
    assert!(report["biases"] == 1 && report["stops"].as_u64() >= Some(1) && report["bad_requests"] == 0, "{report}");
}
