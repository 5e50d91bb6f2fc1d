//! The IO process's view of one arm (master + Net F/T client) against the simulated devices
//! the plant hosts in hardware-in-the-loop runs, over real loopback sockets: start-up, the
//! round trip of joint state, force and torque through the protocols, and a drive fault
//! reaching the sample and quick-stopping the drives.

use cohort_io::cia402::{MasterConfig, SimDriveConfig};
use cohort_io::hil::{DriveCommand, SimRobotConfig, SimRobotDevices};
use cohort_io::netft::{CountsPerUnit, NetFtConfig, SimClock, SimConfig};
use cohort_io::robot::RobotCodec;
use cohort_io::station::{
    ForceSensorConfig, JointMap, RobotConfig, SensorMount, Station, StationConfig, StationSample, TransportConfig, FAULT_DRIVE, FAULT_PDO,
};
use cohort_plant::hosted::Sensing;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

const CPR: u32 = 1 << 20;
const RATED_MNM: u32 = 20_000;
const MOUNT: SensorMount = SensorMount { angle: 0.3 };

/// The contact force in the world, as the arm's codec reads it from the sample.
fn world_force(s: &StationSample) -> [f64; 2] {
    let Sensing::Arm(o) = RobotCodec::arm(MOUNT).sensing(s) else { unreachable!("an arm senses as one") };
    [o.contact_force.x, o.contact_force.y]
}

fn free_port() -> SocketAddr {
    UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap()
}

fn joints() -> Vec<JointMap> {
    vec![JointMap { sign: 1.0, gear: 1.0, offset: 0.0 }, JointMap { sign: -1.0, gear: 3.0, offset: 0.2 }]
}

fn setup() -> (SimRobotDevices, Station) {
    setup_with_tare(0)
}

fn setup_with_tare(tare: u32) -> (SimRobotDevices, Station) {
    setup_with(tare, |_| {})
}

fn setup_with(tare: u32, tune: impl FnOnce(&mut MasterConfig)) -> (SimRobotDevices, Station) {
    let cal = CountsPerUnit::si(1_000_000.0, 1_000_000.0).unwrap();
    let (master_addr, drives_addr) = (free_port(), free_port());
    let mut sensor = SimConfig::loopback(cal);
    sensor.http_bind = None;
    sensor.calinfo_bind = None;
    sensor.clock = SimClock::External;
    let drives = [1u8, 2].map(|n| SimDriveConfig { rated_torque_mnm: RATED_MNM, counts_per_rev: CPR, ..SimDriveConfig::new(n) }).to_vec();
    let devices = SimRobotDevices::start(&SimRobotConfig {
        drives,
        joints: joints(),
        can_local: drives_addr,
        can_peer: master_addr,
        force: Some((sensor, MOUNT)),
        wire_log: 100_000,
    })
    .unwrap();
    let mut master = MasterConfig::new(&[1, 2]);
    for d in &mut master.drives {
        d.counts_per_rev = CPR;
    }
    master.heartbeat_timeout = Duration::from_millis(500);
    master.pdo_timeout = Duration::from_millis(500);
    master.consumer_timeout = Duration::from_millis(500);
    tune(&mut master);
    let mut client = NetFtConfig::new(devices.netft_addr().unwrap(), cal);
    client.silence_timeout = Duration::from_millis(500);
    let cfg = StationConfig {
        transport: TransportConfig::Cannelloni { local: master_addr, remote: drives_addr },
        master,
        robots: vec![RobotConfig { joints: joints(), force: Some(ForceSensorConfig { client, tare }) }],
        answer_timeout: Duration::from_millis(200),
    };
    let station = Station::open(&cfg).unwrap();
    (devices, station)
}

#[test]
fn joint_state_force_and_torque_cross_the_protocols() {
    let (devices, mut station) = setup();
    devices.feed_joints(&[0.4, -0.7], &[0.0, 0.0]);
    station.bring_up(Duration::from_millis(1), Duration::from_secs(5)).expect("devices up");
    assert!(devices.enabled());
    let mut torques_seen = Vec::new();
    for k in 0..200u32 {
        let t = k as f64 * 1e-3;
        let q = [0.4 + 0.5 * t, -0.7 + (3.0 * t).sin()];
        let qd = [0.5, 3.0 * (3.0 * t).cos()];
        let contact = [-10.0 - t, 0.25];
        devices.feed_joints(&q, &qd);
        devices.measure_force(q[0] + q[1], contact);
        let tau = [2.0 + t, -3.0 * t];
        station.command(0, Some([tau[0], tau[1], 0.0, 0.0]), true);
        station.send(Instant::now());
        let s = station.collect(Instant::now() + Duration::from_millis(200))[0];
        assert!(s.drives_fresh && s.force_fresh, "period {k}: {s:?}");
        assert_eq!(s.faults, 0, "period {k}");
        // Encoder resolution: one count of 2^20 per motor revolution (joint 2 geared 3:1).
        for i in 0..2 {
            assert!((s.q[i] - q[i]).abs() <= std::f64::consts::TAU / CPR as f64, "q{i} {} vs {}", s.q[i], q[i]);
            assert!((s.qd[i] - qd[i]).abs() <= std::f64::consts::TAU / CPR as f64, "qd{i}");
        }
        // Force: 1e-6 N per count, rotated into the sensor frame with the true angle and back
        // with the encoders' (each within a count of 2π/2^20 rad).
        let tol = 1e-5 + contact[0].hypot(contact[1]) * 2.0 * std::f64::consts::TAU / CPR as f64;
        let f = world_force(&s);
        assert!((f[0] - contact[0]).abs() < tol && (f[1] - contact[1]).abs() < tol, "{f:?}");
        torques_seen.push((tau, devices.joint_torques()));
    }
    // The drives apply, at SYNC k, the RPDO sent after SYNC k−1: torque k−1, to 1 ‰ of rated.
    for k in 1..torques_seen.len() {
        let (sent, _) = torques_seen[k - 1];
        let (_, applied) = torques_seen[k];
        let step = [RATED_MNM as f64 * 1e-6, 3.0 * RATED_MNM as f64 * 1e-6];
        for i in 0..2 {
            assert!((applied[i] - sent[i]).abs() <= 0.5 * step[i] + 1e-12, "period {k} joint {i}: sent {} applied {}", sent[i], applied[i]);
        }
    }
    let c = station.counters(0);
    assert_eq!(c.late_answers, 0);
    assert_eq!(c.netft.lost + c.netft.malformed + c.can.malformed, 0, "{c:?}");
    drop(station);
    let report = devices.stop().unwrap();
    assert!(report.drives.iter().all(|d| d.syncs >= 200 && d.malformed == 0));
    assert_eq!(report.link.malformed, 0);
}

#[test]
fn a_drive_fault_quick_stops_both_drives() {
    let (devices, mut station) = setup();
    station.bring_up(Duration::from_millis(1), Duration::from_secs(5)).expect("devices up");
    let mut faulted_at = None;
    for k in 0..100 {
        if k == 20 {
            devices.inject(DriveCommand::Fault { index: 1, code: 0x2310 });
        }
        station.command(0, Some([5.0, 5.0, 0.0, 0.0]), true);
        station.send(Instant::now());
        let s = station.collect(Instant::now() + Duration::from_millis(200))[0];
        if s.faults & FAULT_DRIVE != 0 && faulted_at.is_none() {
            faulted_at = Some(k);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let at = faulted_at.expect("fault seen");
    assert!((20..=23).contains(&at), "fault seen at period {at}");
    // Both drives stopped: no torque anywhere, although 5 N·m is still asked for.
    assert_eq!(devices.joint_torques(), [0.0; 4]);
    assert!(!devices.enabled());
}

#[test]
fn software_tare_removes_the_start_up_reading() {
    let (devices, mut station) = setup_with_tare(50);
    // A tool weight the sensor reads before any contact: 0.7 N along its own x, 0.2 along y.
    let q = [0.4, -0.7];
    devices.feed_joints(&q, &[0.0; 2]);
    let tool = MOUNT.to_world(q[0] + q[1], nalgebra::Vector2::new(0.7, 0.2));
    devices.sensor().unwrap().set_force([0.7, 0.2, 0.0, 0.0, 0.0, 0.0]);
    station.bring_up(Duration::from_millis(1), Duration::from_secs(5)).expect("devices up, tare done");
    // The same tool plus a contact of (−10, 0) N in the world: only the contact remains.
    let contact = [-10.0, 0.0];
    devices.measure_force(q[0] + q[1], [contact[0] + tool.x, contact[1] + tool.y]);
    station.command(0, None, true);
    station.send(Instant::now());
    let s = station.collect(Instant::now() + Duration::from_millis(200))[0];
    assert!(s.force_fresh);
    let f = world_force(&s);
    assert!((f[0] - contact[0]).abs() < 1e-4 && (f[1] - contact[1]).abs() < 1e-4, "{f:?}");
}

#[test]
fn a_latched_silent_drive_is_reported_once_not_late_every_period() {
    let (devices, mut station) = setup_with(0, |m| m.pdo_timeout = Duration::from_millis(30));
    station.bring_up(Duration::from_millis(1), Duration::from_secs(5)).expect("devices up");
    for _ in 0..20 {
        station.command(0, Some([0.0; 4]), true);
        station.send(Instant::now());
        station.collect(Instant::now() + Duration::from_millis(20));
        std::thread::sleep(Duration::from_millis(1));
    }
    let before = station.counters(0).late_answers;
    devices.inject(DriveCommand::Silent { index: 1, silent: true });
    let mut stale_at = None;
    for k in 0..300 {
        station.command(0, Some([0.0; 4]), true);
        station.send(Instant::now());
        // Long enough that the healthy drive is never late on a loaded machine; the silent one
        // is waited for that long each period until its PDOs are stale.
        let s = station.collect(Instant::now() + Duration::from_millis(50))[0];
        if s.faults & FAULT_PDO != 0 && stale_at.is_none() {
            stale_at = Some((k, station.counters(0).late_answers));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let (k, late_at_latch) = stale_at.expect("the silent drive's PDOs go stale");
    let late = station.counters(0).late_answers;
    // Late while the drive was expected to answer (until the PDO timeout latched), then not.
    assert!(late_at_latch > before && late_at_latch - before <= k as u64 + 1, "{before} {late_at_latch} {k}");
    assert!(late - late_at_latch <= 2, "late answers went on after the latch: {late_at_latch} → {late}");
    assert_eq!(devices.joint_torques(), [0.0; 4]);
}

/// The fault reaction is on the wire within the period it is seen: between the SYNC at which
/// a drive faulted (its EMCY comes back with that SYNC's answers) and the next SYNC, each
/// drive's last RPDO1 is a quick stop with torque 0 — replacing the torque RPDO the master had
/// already sent, which a synchronous drive would otherwise apply at the next SYNC.
#[test]
fn a_drive_fault_is_quick_stopped_on_the_wire_before_the_next_sync() {
    use cohort_io::cia402::pdo::Rpdo1;
    let (devices, mut station) = setup();
    station.bring_up(Duration::from_millis(1), Duration::from_secs(5)).expect("devices up");
    for k in 0..60 {
        if k == 30 {
            devices.inject(DriveCommand::Fault { index: 1, code: 0x2310 });
        }
        station.command(0, Some([5.0, 5.0, 0.0, 0.0]), true);
        station.send(Instant::now());
        station.collect(Instant::now() + Duration::from_millis(200));
        std::thread::sleep(Duration::from_millis(2));
    }
    drop(station);
    let report = devices.stop().unwrap();
    let log = &report.log;
    let at = *report.injected_at.first().expect("the fault was injected at a SYNC");
    assert_eq!(log[at].1.std_id(), Some(0x080), "injected at a SYNC");
    let next_sync = at + 1 + log[at + 1..].iter().position(|(_, f)| f.std_id() == Some(0x080)).expect("a later SYNC");
    let window = &log[at + 1..next_sync];
    for node in [1u16, 2] {
        let rpdos: Vec<Rpdo1> =
            window.iter().filter(|(_, f)| f.std_id() == Some(0x200 + node)).map(|(_, f)| Rpdo1::decode(f.data()).unwrap()).collect();
        let last = rpdos.last().unwrap_or_else(|| panic!("node {node}: no RPDO1 between the fault's SYNC and the next"));
        // The healthy drive gets quick stop; the faulted one (in fault, torque off already)
        // the controlword for fault (0x00); both torque 0.
        let want = if node == 1 { 0x02 } else { 0x00 };
        assert_eq!((last.controlword, last.target_torque), (want, 0), "node {node}: {rpdos:?}");
        // The torque RPDO of that period had gone out first: the reaction replaced it.
        assert!(rpdos.len() >= 2 && rpdos[0].target_torque != 0, "node {node}: {rpdos:?}");
    }
    // After that period the reaction is not repeated: one RPDO1 per drive and period, however
    // many times the station reads the bus in it.
    let syncs: Vec<usize> = log.iter().enumerate().filter(|(_, (_, f))| f.std_id() == Some(0x080)).map(|(i, _)| i).collect();
    let later: Vec<&[usize]> = syncs.windows(2).filter(|w| w[0] > next_sync).take(20).collect();
    assert!(later.len() >= 10, "periods after the fault: {}", later.len());
    for w in later {
        for node in [1u16, 2] {
            let n = log[w[0] + 1..w[1]].iter().filter(|(_, f)| f.std_id() == Some(0x200 + node)).count();
            assert_eq!(n, 1, "node {node}: {n} RPDO1s in one period after the fault");
        }
    }
    // Kernel arrival times on every frame, in order.
    assert!(log.iter().all(|(t, _)| *t > 0) && log.windows(2).all(|w| w[0].0 <= w[1].0));
}

/// A wheel turns on and on: the drive's 32-bit position counter wraps (after 2048 motor
/// revolutions at 2^20 counts), and the joint angle goes on through the wrap, as odometry
/// needs it.
#[test]
fn a_joint_angle_goes_on_through_the_drives_counter_wrap() {
    let (devices, mut station) = setup();
    let wrap = f64::from(u32::MAX) / 2.0 / CPR as f64 * std::f64::consts::TAU; // rad at i32::MAX counts
    let mut q = wrap - 0.05;
    devices.feed_joints(&[q, 0.0], &[0.0, 0.0]);
    station.bring_up(Duration::from_millis(1), Duration::from_secs(5)).expect("devices up");
    for _ in 0..10 {
        q += 0.01;
        devices.feed_joints(&[q, 0.0], &[0.0, 0.0]);
        station.command(0, None, true);
        station.send(Instant::now());
        let s = station.collect(Instant::now() + Duration::from_millis(200))[0];
        assert!(s.drives_fresh);
        assert!((s.q[0] - q).abs() <= 2.0 * std::f64::consts::TAU / CPR as f64, "{} vs {q}", s.q[0]);
    }
    assert!(q > wrap, "the counter wrapped");
}
