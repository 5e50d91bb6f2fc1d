//! Whole WMMs through their devices, end to end: each robot's four CiA 402 drives (wheel R,
//! wheel L, joint 1, joint 2) over cannelloni and its wrist Net F/T over UDP, simulated by the
//! plant (hardware in the loop); its base pose from wheel odometry, optionally re-anchored on
//! a pose input (simulated motion capture). S5 (2 robots, 8 drives) and S10 with 4 robots
//! (16 drives, 4 sensors) pass their criteria in lock-step; in real time the master's
//! contract holds on the wire for every drive.

mod common;

use std::path::Path;
use std::process::Output;

use common::{cohort, json, scenario, text, Serial};

static SERIAL: Serial = Serial::new();

fn tmp(name: &str) -> std::path::PathBuf {
    common::tmp("io-wmm", name)
}

fn launch(file: &str, run: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["launch", file, "--io", "hil", "--record", run.to_str().unwrap()];
    args.extend_from_slice(extra);
    cohort(&args)
}

/// A lock-step run through the devices, retried while the machine stalled a simulated Net
/// F/T ([`common::retry_sensor_stalls`]).
fn launch_lockstep(file: &str, run: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["--mode", "lockstep"];
    args.extend_from_slice(extra);
    common::retry_sensor_stalls(run, || launch(file, run, &args))
}

/// Every robot's drives: `drives` of them, each left switch on disabled / pre-operational as
/// the IO process saw it and as the simulated drives were left, with no EMCY after the end.
fn assert_orderly_end(run: &Path, robots: usize, drives: usize) {
    let (io, sim) = (json(&run.join("io.json")), json(&run.join("devices_sim.json")));
    assert_eq!(io["agents"].as_array().map(Vec::len), Some(robots), "{io}");
    for a in io["agents"].as_array().unwrap() {
        assert_eq!(a["robot"], "wmm", "{a}");
        let ends = a["drives_at_end"].as_array().unwrap();
        assert_eq!(ends.len(), drives, "{a}");
        for d in ends {
            assert_eq!((d["power"].as_str(), d["nmt"].as_str()), (Some("switch on disabled"), Some("pre-operational")), "{a}");
        }
        assert_eq!(a["master"]["fault_reactions"], 0, "no fault, no fault reaction: {a}");
    }
    for r in sim["robots"].as_array().unwrap() {
        let ends = r["drives_at_end"].as_array().unwrap();
        assert_eq!(ends.len(), drives, "{r}");
        for d in ends {
            assert_eq!(
                (d["power"].as_str(), d["nmt"].as_str(), d["emcys_after_end"].as_u64()),
                (Some("switch on disabled"), Some("pre-operational"), Some(0)),
                "{r}"
            );
        }
    }
}

/// The base pose the robots' computers had (odometry from the wheel encoders) against the
/// model's true pose, largest over the run, m.
fn base_pose_error(run: &Path) -> f64 {
    let sim = json(&run.join("devices_sim.json"));
    sim["robots"].as_array().unwrap().iter().map(|r| r["base_pose"]["error_max_m"].as_f64().unwrap()).fold(0.0, f64::max)
}

#[test]
fn s5_passes_through_eight_drives_and_two_sensors_in_lockstep() {
    let _serial = SERIAL.lock();
    let run = tmp("s5").join("run");
    let o = launch_lockstep(&scenario("s05_two_wmm_bar.toml"), &run, &[]);
    let out = text(&o);
    assert!(o.status.success() && out.contains("PASS"), "{out}");
    assert!(out.contains("devices through the IO process (hil)"), "{out}");
    for k in ["payload_error", "base_error", "internal_force_deviation"] {
        assert!(out.lines().any(|l| l.starts_with(k) && l.ends_with("pass")), "{k}: {out}");
    }
    assert_orderly_end(&run, 2, 4);
    // Odometry integrates the wheels exactly: over 20 s and 2 m it stays within 0.1 mm of the
    // model's pose (encoder resolution, and the model's own integration between readings).
    let err = base_pose_error(&run);
    assert!(err < 1e-4, "base pose {err} m off");
    assert!(out.contains("io agent 0: base pose from wheel odometry alone (no pose input)"), "{out}");
    let io = json(&run.join("io.json"));
    for a in io["agents"].as_array().unwrap() {
        assert_eq!((a["periods"].as_u64(), a["late_answers"].as_u64()), (Some(20_000), Some(0)), "{a}");
    }
    // The IO process's loop allocates nothing of its own with two WMMs either (odometry,
    // codec, buses): one allocation per loaned sample.
    let alloc = json(&run.join("alloc_io.json"));
    assert_eq!(alloc["allocations"], alloc["sends"], "{alloc}");
    // The readings the agents got, in the robot kind's layout, with the four torques sent.
    let csv = std::fs::read_to_string(run.join("io_agent1.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("tick,x,y,phi,theta_r,theta_l,theta_1,theta_2,") && header.contains("tau_r,tau_l,tau_1,tau_2"), "{header}");
    assert_eq!(csv.lines().count(), 20_001);
}

#[test]
fn four_robots_carry_the_disc_through_sixteen_drives_and_four_sensors_in_lockstep() {
    let _serial = SERIAL.lock();
    let run = tmp("s10").join("run");
    let o = launch_lockstep(&scenario("s10_ring_4.toml"), &run, &[]);
    let out = text(&o);
    assert!(o.status.success() && out.contains("PASS"), "{out}");
    assert_orderly_end(&run, 4, 4);
    assert!(base_pose_error(&run) < 1e-4, "{}", base_pose_error(&run));
    let sim = json(&run.join("devices_sim.json"));
    for r in sim["robots"].as_array().unwrap() {
        assert!(r["netft"]["records_sent"].as_u64().unwrap() >= 20_000, "{r}");
    }
}

/// Lock-step through the devices is bit-for-bit reproducible, WMMs and odometry included.
#[test]
fn lockstep_through_wmm_devices_is_reproducible() {
    let _serial = SERIAL.lock();
    let dir = tmp("again");
    let (a, b) = (dir.join("a"), dir.join("b"));
    for run in [&a, &b] {
        let o = launch_lockstep(&scenario("s05_two_wmm_bar.toml"), run, &["--duration", "2"]);
        assert!(o.status.success(), "{}", text(&o));
    }
    let read = |run: &Path| std::fs::read_to_string(run.join("record.csv")).unwrap();
    assert!(read(&a) == read(&b), "two lock-step runs through the devices differ");
    let io = |run: &Path| std::fs::read_to_string(run.join("io_agent0.csv")).unwrap();
    assert!(io(&a) == io(&b), "the IO process's readings differ");
}

/// A pose input (simulated motion capture at 100 and 50 Hz) re-anchors odometry on every pose;
/// when robot 0's stream falls silent at 10 s, the robot carries on from odometry alone, and
/// the summary, io.json and its readings say so, tick by tick.
#[test]
fn a_pose_input_re_anchors_odometry_and_its_silence_is_reported() {
    let _serial = SERIAL.lock();
    let dir = tmp("pose");
    let s5 = std::fs::read_to_string(scenario("s05_two_wmm_bar.toml")).unwrap();
    let with_pose = s5
        .replacen(
            "internal_force = 1.0\n\n[[agents]]",
            "internal_force = 1.0\n[agents.io.pose]\nrate = 100.0\nsilence_at = 10.0\n\n[[agents]]",
            1,
        )
        .replace("[criteria]", "[agents.io.pose]\nrate = 50.0\ntimeout = 0.1\n\n[criteria]");
    assert_ne!(with_pose, s5);
    let file = dir.join("s5_pose.toml");
    std::fs::write(&file, with_pose).unwrap();
    let run = dir.join("run");
    let o = launch_lockstep(file.to_str().unwrap(), &run, &[]);
    let out = text(&o);
    assert!(o.status.success() && out.contains("PASS"), "{out}");
    let io = json(&run.join("io.json"));
    let (p0, p1) = (&io["agents"][0]["pose_input"], &io["agents"][1]["pose_input"]);
    // 100 Hz for 10 s, then silent; 50 Hz for 20 s.
    assert_eq!((p0["received"].as_u64(), p1["received"].as_u64()), (Some(1000), Some(1000)), "{io}");
    assert_eq!((p0["silences"].as_u64(), p1["silences"].as_u64()), (Some(1), Some(0)), "{io}");
    // Silent from 10 s; past the 0.1 s timeout (lock-step: in ticks) on odometry alone.
    let alone = p0["ticks_on_odometry_alone"].as_u64().unwrap();
    assert!((9_880..=9_920).contains(&alone), "{alone}");
    assert_eq!(p1["ticks_on_odometry_alone"], 0);
    for p in [p0, p1] {
        assert!(p["malformed"] == 0 && p["out_of_order"] == 0, "{p}");
        // Between poses, odometry moves less than a micrometre off the measured pose.
        assert!(p["odometry_off_max_m"].as_f64().unwrap() < 1e-5, "{p}");
    }
    assert!(out.contains("io agent 0: base pose from wheel odometry re-anchored on 1000 poses"), "{out}");
    assert!(out.contains("the pose input fell silent 1 time, "), "{out}");
    // The readings say which ticks took an external pose: every 10th until 10 s, none after.
    let csv = std::fs::read_to_string(run.join("io_agent0.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "pose_fresh").expect("a pose_fresh column");
    let fresh: Vec<u64> =
        lines.filter(|l| l.split(',').nth(col) == Some("1")).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(fresh.len(), 1000);
    assert!(fresh.iter().all(|k| k % 10 == 0 && *k < 10_000), "{:?}", &fresh[..5]);
}

/// In real time, the master's contract holds on the wire for each of the eight drives (the
/// drives' kernel receive times), start-up and end included: SYNC never paused for a
/// heartbeat period (10 ms), no master heartbeat was missed (gaps under two heartbeat
/// periods); no EMCY, and every drive ended in its defined state. A machine that stalls the
/// IO process longer breaks it; the run is tried again, at most three times.
#[test]
fn real_time_s5_keeps_the_wire_contract_for_every_drive() {
    let _serial = SERIAL.lock();
    let run = tmp("realtime").join("run");
    let mut last = String::new();
    for attempt in 1..=3 {
        let _ = std::fs::remove_dir_all(&run);
        let o = launch(&scenario("s05_two_wmm_bar.toml"), &run, &["--mode", "realtime", "--duration", "2"]);
        let out = text(&o);
        assert!(matches!(o.status.code(), Some(0) | Some(1)) && !out.contains("panicked"), "{out}");
        let sim = json(&run.join("devices_sim.json"));
        let robots = sim["robots"].as_array().unwrap();
        assert_eq!(robots.len(), 2, "{sim}");
        let gaps = |key: &str| {
            robots
                .iter()
                .map(|r| {
                    let w = &r["wire"];
                    assert_eq!((w["ended"].as_bool(), w["unstamped_frames"].as_u64()), (Some(true), Some(0)), "{w}");
                    w[key].as_f64().unwrap()
                })
                .fold(0.0, f64::max)
        };
        let (sync, heartbeat) = (gaps("sync_gap_max_ms"), gaps("heartbeat_gap_max_ms"));
        let emcys: u64 = robots.iter().flat_map(|r| r["drives"].as_array().unwrap()).map(|d| d["emcys_sent"].as_u64().unwrap()).sum();
        if sync < 10.0 && heartbeat < 20.0 && o.status.success() {
            assert_eq!(emcys, 0, "{sim}");
            assert_orderly_end(&run, 2, 4);
            assert!(out.contains("io agent 1: on the wire (drives' kernel timestamps, start to end)"), "{out}");
            return;
        }
        last = format!(
            "attempt {attempt}: longest gaps SYNC {sync:.1} ms, heartbeat {heartbeat:.1} ms, EMCYs {emcys}, exit {:?}",
            o.status.code()
        );
        eprintln!("{last}; the machine stalled the run, trying again");
    }
    panic!("three real-time runs broke the contract; {last}");
}

/// S5's two robots on one CAN bus (one master: one SYNC and one heartbeat for all eight
/// drives, node ids 1–8) give a record bit-identical to a bus each, in lock-step: the bus
/// layout changes the wiring, not the control.
#[test]
fn two_robots_on_one_bus_run_as_on_a_bus_each() {
    let _serial = SERIAL.lock();
    let dir = tmp("bus");
    let s5 = std::fs::read_to_string(scenario("s05_two_wmm_bar.toml")).unwrap();
    let on_bus = |nodes: &str| format!("[agents.io.drives]\nbus = \"base\"\nnodes = {nodes}\n[agents.io.netft]\n");
    let shared = s5
        .replacen("internal_force = 1.0\n\n[[agents]]", &format!("internal_force = 1.0\n{}\n[[agents]]", on_bus("[1, 2, 3, 4]")), 1)
        .replacen("[criteria]", &format!("{}\n[criteria]", on_bus("[5, 6, 7, 8]")), 1);
    let file = dir.join("s5_one_bus.toml");
    std::fs::write(&file, shared).unwrap();
    let (one, each) = (dir.join("one"), dir.join("each"));
    let o = launch_lockstep(file.to_str().unwrap(), &one, &["--duration", "3"]);
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(out.contains("io agent 0: its drives share bus 0 with agent 1 (one master, one SYNC)"), "{out}");
    let o = launch_lockstep(&scenario("s05_two_wmm_bar.toml"), &each, &["--duration", "3"]);
    assert!(o.status.success(), "{}", text(&o));
    let record = |run: &Path| std::fs::read_to_string(run.join("record.csv")).unwrap();
    assert!(record(&one) == record(&each), "one bus and a bus each differ");
    // One bus: both robots' drives saw the same SYNC stream; a bus each: two.
    let sim = json(&one.join("devices_sim.json"));
    let robots = sim["robots"].as_array().unwrap();
    assert!(robots.iter().all(|r| r["bus"] == 0 && r["drives"].as_array().unwrap().len() == 4), "{sim}");
    let io = json(&one.join("io.json"));
    let nodes: Vec<u64> = io["agents"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|a| a["drives_at_end"].as_array().unwrap().iter().map(|d| d["node"].as_u64().unwrap()))
        .collect();
    assert_eq!(nodes, [1, 2, 3, 4, 5, 6, 7, 8]);
    assert_eq!(io["agents"][0]["master"]["syncs"], io["agents"][1]["master"]["syncs"], "one master");
    assert_orderly_end(&one, 2, 4);
}

/// Hardware mode, against devices running as processes of their own as real ones would: both
/// WMMs' eight drives on one simulated bus (`cohort device drives`, nodes 1–8; the robots
/// share it because they name the same local socket), a `cohort device netft` per wrist, and
/// a motion-capture stream for robot 0 written here byte by byte from docs/protocols.md (not
/// with the crate's encoder). The run completes; the robots were seen on one bus, their
/// drives applied torques and were ended in order; robot 0 took the poses.
#[test]
fn hardware_mode_runs_two_wmms_on_one_bus_with_a_pose_stream() {
    use std::net::UdpSocket;
    use std::process::{Command, Stdio};
    let _serial = SERIAL.lock();
    let dir = tmp("hardware");
    let port = || UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().to_string();
    let (m, d, s0, s1, pose) = (port(), port(), port(), port(), port());
    // A device is up once it has said where it listens (its first line on stderr).
    let device = |args: &[&str]| {
        use std::io::BufRead;
        let mut c = Command::new(common::bin()).arg("device").args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
        let mut line = String::new();
        let _ = std::io::BufReader::new(c.stderr.take().unwrap()).read_line(&mut line);
        assert!(line.contains(" on 127.0.0.1:"), "device {args:?} did not start: {line}");
        c
    };
    let drives = device(&["drives", "--bind", &d, "--peer", &m, "--nodes", "1,2,3,4,5,6,7,8"]);
    let sensors = [device(&["netft", "--bind", &s0, "--rate", "1000"]), device(&["netft", "--bind", &s1, "--rate", "1000"])];
    let io = |nodes: &str, sensor: &str, offset: &str, extra: &str| {
        format!("[agents.io.drives]\nlocal = \"{m}\"\nremote = \"{d}\"\nnodes = {nodes}\noffset = {offset}\n[agents.io.netft]\naddress = \"{sensor}\"\n{extra}")
    };
    let s5 = std::fs::read_to_string(scenario("s05_two_wmm_bar.toml")).unwrap();
    let first = io(
        "[1, 2, 3, 4]",
        &s0,
        "[0.0, 0.0, 0.15814383185108533, -1.8052197501685765]",
        &format!("[agents.io.pose]\naddress = \"{pose}\"\ntimeout = 0.05\n"),
    );
    let second = io("[5, 6, 7, 8]", &s1, "[0.0, 0.0, -0.07897005001384713, 1.7393844106510001]", "");
    let text5 = s5
        .replacen("[plant]", "[io]\nmode = \"hardware\"\n\n[plant]", 1)
        .replacen("internal_force = 1.0\n\n[[agents]]", &format!("internal_force = 1.0\n{first}\n[[agents]]"), 1)
        .replacen("[criteria]", &format!("{second}\n[criteria]"), 1);
    let file = dir.join("hardware.toml");
    std::fs::write(&file, text5).unwrap();
    // Motion capture: robot 0 stands at its start pose, 200 poses per second.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let sender = {
        let (stop, to) = (stop.clone(), pose.clone());
        std::thread::spawn(move || {
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut seq = 0u32;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let mut b = Vec::with_capacity(48);
                b.extend_from_slice(b"CPOS");
                b.extend_from_slice(&1u16.to_le_bytes());
                b.extend_from_slice(&[0, 0]);
                b.extend_from_slice(&seq.to_le_bytes());
                b.extend_from_slice(&[0; 4]);
                b.extend_from_slice(&0u64.to_le_bytes());
                for v in [-0.1f64, 0.5, 0.0] {
                    b.extend_from_slice(&v.to_le_bytes());
                }
                let _ = sock.send_to(&b, &to);
                seq = seq.wrapping_add(1);
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
        })
    };
    std::thread::sleep(std::time::Duration::from_millis(200));
    let run = dir.join("run");
    let o = cohort(&[
        "launch",
        file.to_str().unwrap(),
        "--io",
        "hardware",
        "--mode",
        "realtime",
        "--duration",
        "1",
        "--record",
        run.to_str().unwrap(),
    ]);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    sender.join().unwrap();
    let finish = |c: std::process::Child| {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        let o = c.wait_with_output().unwrap();
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o)))
    };
    let drives_report = finish(drives);
    let sensor_reports: Vec<serde_json::Value> = sensors.into_iter().map(finish).collect();
    let out = text(&o);
    assert!(matches!(o.status.code(), Some(0) | Some(1)) && out.contains("criteria: not judged"), "{out}");
    for r in sensor_reports {
        assert!(r["starts"].as_u64().unwrap() >= 1 && r["stops"].as_u64().unwrap() >= 1, "{r}");
    }
    assert!(out.contains("io agent 1: its drives share bus 0 with agent 0"), "{out}");
    let io = json(&run.join("io.json"));
    for a in io["agents"].as_array().unwrap() {
        assert_eq!(a["bus"], 0, "{a}");
        for d in a["drives_at_end"].as_array().unwrap() {
            assert_eq!((d["power"].as_str(), d["nmt"].as_str()), (Some("switch on disabled"), Some("pre-operational")), "{a}");
        }
    }
    let ds = drives_report["drives"].as_array().unwrap();
    assert_eq!(ds.len(), 8, "{drives_report}");
    assert!(ds.iter().all(|d| d["rpdos_applied"].as_u64().unwrap() >= 500 && d["malformed"] == 0), "{drives_report}");
    // Robot 0 took the stream's poses; robot 1, without one, ran on odometry alone.
    let p = &io["agents"][0]["pose_input"];
    assert!(p["received"].as_u64().unwrap() >= 50 && p["malformed"] == 0, "{p}");
    assert!(io["agents"][1]["pose_input"].is_null());
    assert!(out.contains("io agent 0: base pose from wheel odometry re-anchored on"), "{out}");
    assert!(out.contains("io agent 1: base pose from wheel odometry alone"), "{out}");
}
