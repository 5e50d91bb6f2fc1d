//! The CiA 402 master against simulated drives, in process (pure step loop, 1 ms virtual
//! periods): start-up, torque scaling and delay, faults, heartbeat loss, refused torque,
//! malformed frames, failures during configuration, a drive reboot.

use cohort_io::can::CanFrame;
use cohort_io::cia402::cob::{self, emcy_code, NmtCommand};
use cohort_io::cia402::heartbeat::HeartbeatStatus;
use cohort_io::cia402::od;
use cohort_io::cia402::pdo::{Rpdo1, RPDO1_MAP, TPDO1_MAP, TPDO2_MAP};
use cohort_io::cia402::sdo_client::SdoOutcome;
use cohort_io::cia402::sim_bus::Direction;
use cohort_io::cia402::{
    Malformed, Master, MasterConfig, MasterEvent, NodeFailure, NodePhase, PowerState, SimBus, SimDrive, SimDriveConfig,
};
use std::time::Duration;

const PERIOD: Duration = Duration::from_millis(1);

fn bus_with(cfg: MasterConfig, drives: Vec<SimDriveConfig>) -> SimBus {
    let master = Master::new(cfg).unwrap();
    SimBus::new(master, drives.into_iter().map(SimDrive::new).collect(), PERIOD)
}

fn bus(nodes: &[u8]) -> SimBus {
    bus_with(MasterConfig::new(nodes), nodes.iter().map(|&n| SimDriveConfig::new(n)).collect())
}

/// Run until every drive is in operation enabled; returns the periods it took.
fn start(b: &mut SimBus) -> usize {
    b.run_until(400, |b| b.master.all_enabled()).expect("all drives enabled")
}

/// The RPDO1 the master sent to `node` in the last period.
fn rpdo(b: &SimBus, node: u8) -> Option<Rpdo1> {
    b.last_master_frames().iter().find(|f| f.std_id() == Some(0x200 + node as u16)).map(|f| Rpdo1::decode(f.data()).unwrap())
}

fn events(b: &mut SimBus) -> Vec<MasterEvent> {
    b.master.drain_events()
}

#[test]
fn startup_reaches_operation_enabled() {
    let mut b = bus(&[1, 5]);
    b.enable_log();
    let periods = start(&mut b);
    println!("start-up to operation enabled: {periods} periods of 1 ms");
    assert!(periods < 100, "{periods}");

    let log = b.log();
    let to_drives: Vec<&CanFrame> = log.iter().filter(|(_, d, _)| *d == Direction::ToDrives).map(|(_, _, f)| f).collect();
    // First period: NMT pre-operational to each node, then the first SDO (device type).
    assert_eq!(to_drives[0].data(), [0x80, 0x01]);
    assert_eq!((to_drives[1].std_id(), to_drives[1].data()), (Some(0x601), &[0x40, 0x00, 0x10, 0, 0, 0, 0, 0][..]));
    // Mode 10, byte-exact, to 0x605.
    let mode = [0x2F, 0x60, 0x60, 0x00, 0x0A, 0x00, 0x00, 0x00];
    assert!(to_drives.iter().any(|f| f.std_id() == Some(0x605) && f.data() == mode));
    // NMT start `01 05` on 0x000, after the node's last SDO request and before any SYNC of it.
    let start_at = to_drives.iter().position(|f| f.std_id() == Some(0) && f.data() == [0x01, 0x05]).unwrap();
    let last_sdo = to_drives.iter().rposition(|f| f.std_id() == Some(0x605)).unwrap();
    assert!(last_sdo < start_at);
    // Controlwords to node 5, consecutive repeats merged: exactly 0x06 → 0x07 → 0x0F, all at
    // target torque 0.
    let mut cws: Vec<u16> = Vec::new();
    for f in to_drives.iter().filter(|f| f.std_id() == Some(0x205)) {
        let r = Rpdo1::decode(f.data()).unwrap();
        assert_eq!(r.target_torque, 0);
        if cws.last() != Some(&r.controlword) {
            cws.push(r.controlword);
        }
    }
    assert_eq!(cws, [0x06, 0x07, 0x0F]);

    for (i, d) in b.drives.iter().enumerate() {
        let od = d.od();
        assert_eq!(od.get_signed(od::MODES_OF_OPERATION, 0), 10);
        assert_eq!(od.get(od::HEARTBEAT_TIME, 0), 10);
        assert_eq!(od.get(od::RPDO_MAP, 0), 2);
        assert_eq!([od.get(od::RPDO_MAP, 1), od.get(od::RPDO_MAP, 2)], RPDO1_MAP);
        assert_eq!([od.get(od::TPDO_MAP, 1), od.get(od::TPDO_MAP, 2), od.get(od::TPDO_MAP, 3)], TPDO1_MAP);
        assert_eq!([od.get(od::TPDO_MAP + 1, 1), od.get(od::TPDO_MAP + 1, 2)], TPDO2_MAP);
        assert_eq!(od.get(od::TPDO_COMM, 2), 1, "synchronous");
        assert_eq!(od.get(od::RPDO_COMM, 1), 0x200 + d.node_id() as u32, "valid");
        assert_ne!(od.get(od::RPDO_COMM + 1, 1) & od::PDO_INVALID, 0, "RPDO2 disabled");
        assert_ne!(od.get(od::TPDO_COMM + 3, 1) & od::PDO_INVALID, 0, "TPDO4 disabled");
        assert_eq!(d.counters().sdo_aborts_sent, 0);
        assert_eq!(d.state(), PowerState::OperationEnabled);
        let n = b.master.node(i).unwrap();
        assert_eq!(n.phase, NodePhase::Operational);
        assert_eq!(n.rated_torque_mnm, Some(2500));
        assert_eq!(n.feedback.mode_display, 10);
        assert_eq!(n.heartbeat, HeartbeatStatus::Alive);
        assert!(!n.stop.any());
    }
    let ev = events(&mut b);
    for node in [1, 5] {
        assert!(ev.contains(&MasterEvent::Configured { node }));
        assert!(ev.contains(&MasterEvent::Operational { node }));
        assert!(ev.contains(&MasterEvent::Enabled { node }));
    }
    assert!(!ev.iter().any(|e| matches!(e, MasterEvent::Failed { .. })));
    let c = b.master.counters();
    assert_eq!((c.malformed, c.foreign), (0, 0));
    println!("SDO requests for two nodes: {}", c.sdo_requests);
}

#[test]
fn torque_scaling_and_one_period_delay() {
    let mut b = bus(&[3]);
    start(&mut b);
    let io = b.drives[0].io();
    // Rated 2.5 N·m: ‰ = N·m / 0.0025. Distinct commands each period.
    let mut sent = Vec::new();
    let mut applied = Vec::new();
    for k in 0..30i32 {
        let nm = (k - 15) as f64 * 0.0125;
        b.master.set_torque(0, nm);
        b.period();
        sent.push(rpdo(&b, 3).unwrap().target_torque);
        applied.push((io.torque_permille(), io.torque_nm()));
        assert_eq!(sent[k as usize], ((k - 15) * 5) as i16, "scaling at period {k}");
    }
    for k in 1..30 {
        assert_eq!(applied[k].0, sent[k - 1], "period {k}: the drive applies the previous period's command");
        assert!((applied[k].1 - sent[k - 1] as f64 * 0.0025).abs() < 1e-12);
        assert_ne!(applied[k].0, sent[k], "not the same period's");
    }
    // TPDO1 torque actual reaches the master one more period later.
    b.master.set_torque(0, 0.5);
    b.run(3);
    let n = b.master.node(0).unwrap();
    assert_eq!(n.feedback.torque_permille, 200);
    assert!((n.feedback.torque_nm - 0.5).abs() < 1e-12);
    // Saturation at the master's ±1000 ‰ limit.
    b.master.set_torque(0, 10.0);
    b.period();
    assert_eq!(rpdo(&b, 3).unwrap().target_torque, 1000);
    b.master.set_torque(0, -10.0);
    b.period();
    assert_eq!(rpdo(&b, 3).unwrap().target_torque, -1000);
    b.period();
    assert_eq!(io.torque_permille(), -1000);
    assert!((io.torque_nm() + 2.5).abs() < 1e-12);
    // Encoder: joint state in → counts → rad at the master.
    io.set_joint(1.0, -2.0);
    b.run(2);
    let fb = b.master.node(0).unwrap().feedback;
    assert_eq!(fb.position_counts, (1.0f64 / std::f64::consts::TAU * 4096.0).round() as i32);
    assert!((fb.position_rad - 1.0).abs() <= std::f64::consts::TAU / 4096.0);
    assert!((fb.velocity_rad_s + 2.0).abs() <= std::f64::consts::TAU / 4096.0);
}

#[test]
fn drive_fault_emcy_quick_stop_and_reset() {
    let mut b = bus(&[1, 2]);
    b.enable_log();
    start(&mut b);
    b.master.set_torques(&[0.5, 0.5]);
    b.run(5);
    events(&mut b);
    b.drives[1].inject_fault(emcy_code::OVER_CURRENT);
    b.run(2);
    let ev = events(&mut b);
    let emcy = ev.iter().find_map(|e| match e {
        MasterEvent::Emcy { node: 2, emcy } => Some(*emcy),
        _ => None,
    });
    assert_eq!(emcy.map(|e| (e.code, e.register)), Some((0x2310, 0x03)));
    assert!(b.master.node(1).unwrap().stop.drive_fault);
    // Quick stop with zero torque to the healthy drive in the same period the EMCY arrived.
    assert_eq!(rpdo(&b, 1), Some(Rpdo1 { controlword: 0x02, target_torque: 0 }));
    b.run(3);
    assert_eq!(b.drives[0].state(), PowerState::QuickStopActive);
    assert_eq!(b.drives[1].state(), PowerState::Fault);
    assert_eq!(b.drives[0].io().torque_permille(), 0);
    assert_eq!(b.drives[1].io().torque_permille(), 0);
    // Latched: nothing re-enables by itself.
    b.run(50);
    assert!(b.master.stopping());
    assert_eq!(b.drives[0].state(), PowerState::QuickStopActive);
    assert_eq!(b.drives[1].state(), PowerState::Fault);

    let before = b.log().len();
    b.master.reset_faults();
    let took = b.run_until(60, |b| b.master.all_enabled()).expect("re-enabled after fault reset");
    println!("fault reset to operation enabled: {took} periods");
    let cws: Vec<u16> = b.log()[before..]
        .iter()
        .filter(|(_, d, f)| *d == Direction::ToDrives && f.std_id() == Some(0x202))
        .map(|(_, _, f)| Rpdo1::decode(f.data()).unwrap().controlword)
        .collect();
    let first_reset = cws.iter().position(|&c| c == 0x80).expect("fault reset bit sent");
    assert!(first_reset == 0 || cws[first_reset - 1] & 0x80 == 0, "a rising edge");
    assert!(cws[first_reset..].windows(2).any(|w| w == [0x80, 0x06]), "then shutdown once out of fault");
    let ev = events(&mut b);
    assert!(ev.iter().any(|e| matches!(e, MasterEvent::Emcy { node: 2, emcy } if emcy.is_reset())), "EMCY 0x0000");
    b.run(3);
    assert_eq!(b.drives[1].io().torque_permille(), 200);
    assert_eq!(b.drives[0].io().torque_permille(), 200);
}

#[test]
fn heartbeat_loss_detected_within_timeout() {
    let mut b = bus(&[4]);
    b.enable_log();
    start(&mut b);
    b.master.set_torque(0, 0.25);
    b.run(25);
    events(&mut b);
    b.drives[0].set_heartbeat_enabled(false);
    let found = b.run_until(200, |b| b.master.node(0).unwrap().stop.heartbeat_lost);
    assert!(found.is_some(), "heartbeat loss detected");
    let lost_at = events(&mut b)
        .iter()
        .find_map(|e| match e {
            MasterEvent::HeartbeatLost { node: 4, at } => Some(*at),
            _ => None,
        })
        .unwrap();
    let last_hb =
        b.log().iter().filter(|(_, d, f)| *d == Direction::ToMaster && f.std_id() == Some(0x704)).map(|(t, _, _)| *t).next_back().unwrap();
    let timeout = Duration::from_millis(30);
    let gap = lost_at - last_hb;
    println!("heartbeat: last seen {last_hb:?}, loss declared {lost_at:?} (gap {gap:?}, timeout {timeout:?})");
    assert!(gap > timeout && gap <= timeout + PERIOD, "{gap:?}");
    b.period();
    assert_eq!(rpdo(&b, 4), Some(Rpdo1 { controlword: 0x02, target_torque: 0 }));
    b.run(3);
    assert_eq!(b.drives[0].state(), PowerState::QuickStopActive);
    // Heartbeats back: clearable, and the drive comes back.
    b.drives[0].set_heartbeat_enabled(true);
    b.run(15);
    b.master.reset_faults();
    b.run_until(30, |b| b.master.all_enabled()).expect("re-enabled");
}

#[test]
fn non_finite_torque_refused_with_quick_stop() {
    let mut b = bus(&[1, 2]);
    start(&mut b);
    b.master.set_torques(&[0.25, 0.25]);
    b.run(3);
    assert_eq!(b.drives[0].io().torque_permille(), 100);
    b.master.set_torque(0, f64::NAN);
    assert!(events(&mut b).contains(&MasterEvent::TorqueRefused { node: 1 }));
    b.period();
    // Both drives (one robot): quick stop, torque 0.
    assert_eq!(rpdo(&b, 1), Some(Rpdo1 { controlword: 0x02, target_torque: 0 }));
    assert_eq!(rpdo(&b, 2), Some(Rpdo1 { controlword: 0x02, target_torque: 0 }));
    b.run(3);
    for d in &b.drives {
        assert_eq!(d.state(), PowerState::QuickStopActive);
        assert_eq!(d.io().torque_permille(), 0);
    }
    b.master.set_torque(1, f64::INFINITY);
    assert!(events(&mut b).contains(&MasterEvent::TorqueRefused { node: 2 }));
    b.master.set_torques(&[0.25, -0.25]);
    b.run(10);
    assert!(b.master.stopping(), "a refused torque stays latched");
    b.master.reset_faults();
    b.run_until(30, |b| b.master.all_enabled()).expect("re-enabled");
    b.run(3);
    assert_eq!(b.drives[0].io().torque_permille(), 100);
    assert_eq!(b.drives[1].io().torque_permille(), -100);
}

#[test]
fn agent_unsafe_quick_stops_every_drive() {
    let mut b = bus(&[1, 2]);
    start(&mut b);
    b.master.set_torques(&[0.25, 0.25]);
    b.master.set_agent_safe(false);
    b.period();
    assert_eq!(rpdo(&b, 1).unwrap().controlword, 0x02);
    assert_eq!(rpdo(&b, 2).unwrap().controlword, 0x02);
    b.run(3);
    assert!(b.drives.iter().all(|d| d.state() == PowerState::QuickStopActive && d.io().torque_permille() == 0));
    b.master.set_agent_safe(true);
    b.run_until(30, |b| b.master.all_enabled()).expect("back once safe");
}

#[test]
fn malformed_frames_ignored_and_counted() {
    let mut b = bus(&[1]);
    start(&mut b);
    b.master.set_torque(0, 0.5);
    b.run(3);
    let kinds = [
        Malformed::ShortTpdo1,
        Malformed::ShortTpdo2,
        Malformed::BadHeartbeatState,
        Malformed::LongHeartbeat,
        Malformed::ShortEmcy,
        Malformed::ShortSdo,
        Malformed::ExtendedTpdo1,
    ];
    for k in kinds {
        b.drives[0].inject_malformed(k);
    }
    // Into the drive: short RPDO1, 3-byte NMT, 2-byte SDO request, SYNC with 2 bytes.
    b.inject_to_drives(CanFrame::new(0x201, &[0x0F, 0x00]).unwrap());
    b.inject_to_drives(CanFrame::new(0x000, &[0x01, 0x01, 0x00]).unwrap());
    b.inject_to_drives(CanFrame::new(0x601, &[0x40, 0x41]).unwrap());
    b.inject_to_drives(CanFrame::new(0x080, &[1, 2]).unwrap());
    b.run(5);
    let c = b.master.counters();
    assert_eq!((c.malformed, c.foreign), (6, 1));
    let d = b.drives[0].counters();
    assert_eq!((d.malformed, d.rpdo_short), (3, 1));
    // The drive answered the short RPDO with EMCY 0x8210: logged, not a drive fault.
    assert!(events(&mut b).iter().any(|e| matches!(e, MasterEvent::Emcy { emcy, .. } if emcy.code == 0x8210)));
    let n = b.master.node(0).unwrap();
    assert!(!n.stop.any(), "{:?}", n.stop);
    assert!(b.master.all_enabled());
    assert_eq!(b.drives[0].io().torque_permille(), 200);
}

#[test]
fn silent_node_fails_configuration_by_sdo_timeout() {
    let mut b = bus(&[1, 2]);
    b.enable_log();
    b.drives[1].set_silent(true);
    b.run(400);
    let failed = b.master.node(1).unwrap().phase;
    assert_eq!(failed, NodePhase::Failed(NodeFailure::Sdo { index: 0x1000, sub: 0, outcome: SdoOutcome::TimedOut }));
    // 3 tries × 50 ms, then an abort 0x05040000 to the node.
    let abort = b.log().iter().find(|(_, d, f)| *d == Direction::ToDrives && f.std_id() == Some(0x602) && f.data()[0] == 0x80).unwrap();
    assert_eq!(abort.0, Duration::from_millis(150));
    assert_eq!(abort.2.data(), [0x80, 0x00, 0x10, 0x00, 0x00, 0x00, 0x04, 0x05]);
    // The healthy drive started but is held in quick stop: the robot is not complete.
    assert_eq!(b.master.node(0).unwrap().phase, NodePhase::Operational);
    assert_ne!(b.drives[0].state(), PowerState::OperationEnabled);
    assert!(!b.master.all_enabled());
}

#[test]
fn bad_rated_torque_fails_the_node_and_drive_refuses_unknown_mode() {
    let mut cfg = SimDriveConfig::new(1);
    cfg.rated_torque_mnm = 0;
    let mut b = bus_with(MasterConfig::new(&[1]), vec![cfg]);
    b.run(100);
    assert_eq!(b.master.node(0).unwrap().phase, NodePhase::Failed(NodeFailure::BadRatedTorque(0)));
    assert!(b.master.stopping());
    // The drive's SDO server refuses a mode it does not support (1 = profile position).
    let mut d = SimDrive::new(SimDriveConfig::new(1));
    d.step(Duration::ZERO, &[]);
    let reply = d.step(PERIOD, &[CanFrame::new(0x601, &[0x2F, 0x60, 0x60, 0x00, 0x01, 0, 0, 0]).unwrap()]);
    let sdo = reply.iter().find(|f| f.std_id() == Some(0x581)).unwrap();
    assert_eq!(sdo.data(), [0x80, 0x60, 0x60, 0x00, 0x30, 0x00, 0x09, 0x06], "value range abort");
    // And a mapping write while the PDO is valid (CiA 301 order not followed).
    let reply = d.step(PERIOD * 2, &[CanFrame::new(0x601, &[0x2F, 0x00, 0x16, 0x00, 0x00, 0, 0, 0]).unwrap()]);
    let sdo = reply.iter().find(|f| f.std_id() == Some(0x581)).unwrap();
    assert_eq!(sdo.data(), [0x80, 0x00, 0x16, 0x00, 0x22, 0x00, 0x00, 0x08], "device state abort");
}

#[test]
fn drive_reboot_detected_and_reconfigured() {
    let mut b = bus(&[1, 2]);
    start(&mut b);
    b.inject_to_drives(cob::nmt_frame(NmtCommand::ResetNode, 2));
    b.run(3);
    assert_eq!(b.master.node(1).unwrap().phase, NodePhase::Failed(NodeFailure::Rebooted));
    assert_eq!(b.drives[1].od().get_signed(od::MODES_OF_OPERATION, 0), 0, "the drive lost its configuration");
    b.run(2);
    assert_eq!(b.drives[0].state(), PowerState::QuickStopActive);
    b.master.reconfigure(1);
    b.master.reset_faults();
    b.run_until(200, |b| b.master.all_enabled()).expect("reconfigured and enabled");
    assert_eq!(b.drives[1].od().get_signed(od::MODES_OF_OPERATION, 0), 10);
}
