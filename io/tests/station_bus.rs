//! Two robots on one CAN bus (one master, one SYNC and one heartbeat for both), against
//! simulated drives on one socket: both come up together, each gets its own torques, and a
//! fault on one robot's drive quick-stops that robot only — the other keeps its torque.

use cohort_io::cia402::{MasterConfig, SimDriveConfig};
use cohort_io::hil::{DriveCommand, SimRobotConfig, SimRobotDevices};
use cohort_io::station::{JointMap, RobotConfig, Station, StationConfig, TransportConfig, FAULT_DRIVE};
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

const CPR: u32 = 1 << 20;
const RATED_MNM: u32 = 20_000;

fn free_port() -> SocketAddr {
    UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap()
}

fn setup() -> (Vec<SimRobotDevices>, Station) {
    let (master_addr, drives_addr) = (free_port(), free_port());
    let joints = vec![JointMap::default(); 2];
    let sim = |nodes: [u8; 2]| SimRobotConfig {
        drives: nodes.map(|n| SimDriveConfig { rated_torque_mnm: RATED_MNM, counts_per_rev: CPR, ..SimDriveConfig::new(n) }).to_vec(),
        joints: joints.clone(),
        can_local: drives_addr,
        can_peer: master_addr,
        force: None,
        wire_log: 100_000,
    };
    let devices = SimRobotDevices::start_bus(&[sim([1, 2]), sim([3, 4])]).unwrap();
    let mut master = MasterConfig::new(&[1, 2, 3, 4]);
    for (i, d) in master.drives.iter_mut().enumerate() {
        d.counts_per_rev = CPR;
        d.robot = i / 2;
    }
    master.heartbeat_timeout = Duration::from_millis(500);
    master.pdo_timeout = Duration::from_millis(500);
    master.consumer_timeout = Duration::from_millis(500);
    let cfg = StationConfig {
        transport: TransportConfig::Cannelloni { local: master_addr, remote: drives_addr },
        master,
        robots: vec![RobotConfig { joints: joints.clone(), force: None }, RobotConfig { joints, force: None }],
        answer_timeout: Duration::from_millis(200),
    };
    (devices, Station::open(&cfg).unwrap())
}

#[test]
fn a_fault_on_one_robot_of_a_shared_bus_stops_that_robot_only() {
    let (devices, mut station) = setup();
    assert_eq!(station.robots(), 2);
    station.bring_up(Duration::from_millis(1), Duration::from_secs(5)).expect("both robots up together");
    let mut fault_seen = None;
    for k in 0..80 {
        if k == 40 {
            devices[0].inject(DriveCommand::Fault { index: 1, code: 0x2310 });
        }
        station.command(0, Some([2.0, -2.0, 0.0, 0.0]), true);
        station.command(1, Some([1.0, 3.0, 0.0, 0.0]), true);
        station.send(Instant::now());
        station.collect(Instant::now() + Duration::from_millis(200));
        let (a, b) = (station.sample(0), station.sample(1));
        assert_eq!(b.faults, 0, "period {k}: the other robot saw no fault");
        if a.faults & FAULT_DRIVE != 0 && fault_seen.is_none() {
            fault_seen = Some(k);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let at = fault_seen.expect("robot 0's drive fault reached its sample");
    assert!((40..=43).contains(&at), "seen at period {at}");
    // Robot 0: both drives stopped (the faulted one and its partner). Robot 1: torque on.
    assert_eq!(devices[0].joint_torques(), [0.0; 4]);
    assert!(!devices[0].enabled());
    assert!(devices[1].enabled());
    let t = devices[1].joint_torques();
    assert!((t[0] - 1.0).abs() < 0.02 && (t[1] - 3.0).abs() < 0.02, "{t:?}");
    assert!(station.sample(1).enabled && !station.sample(0).enabled);
    // One bus: one SYNC per period for all four drives, not one per robot.
    station.shut_down(Duration::from_millis(1));
    let states: Vec<u8> = (0..2).flat_map(|r| station.drive_states(r)).map(|d| d.node).collect();
    assert_eq!(states, [1, 2, 3, 4]);
    drop(station);
    let [a, b]: [SimRobotDevices; 2] = devices.try_into().ok().unwrap();
    assert!(a.stop().is_none(), "the bus's host is still held by the other robot");
    let report = b.stop().expect("the last robot on the bus stops its host");
    let syncs = report.log.iter().filter(|(_, f)| f.std_id() == Some(0x080)).count() as u64;
    let c = &report.drives;
    assert_eq!(c.len(), 4);
    assert!(c.iter().all(|d| d.syncs == c[0].syncs), "every drive saw the same SYNCs: {c:?}");
    assert_eq!(syncs, c[0].syncs, "one SYNC stream on the bus");
    assert!(report.wire.heartbeats > 0);
}
