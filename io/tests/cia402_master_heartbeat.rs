//! The master's own heartbeat and the drives' consumer of it (pure step loop, virtual time):
//! start-up writes 0x1016 / 0x6007; a master that stops stepping gets every drive
//! quick-stopped within the consumer time plus one period, with EMCY 0x8130 once; a running
//! master never trips it; a master that comes back re-enables the drives through the power
//! state machine; enable operation is refused while the heartbeat is missing; the other
//! abort options; configuration checks of the master's node id, consumer time and option.

use cohort_io::can::CanFrame;
use cohort_io::cia402::cob::{self, emcy_code, parse_emcy};
use cohort_io::cia402::master_types::DEFAULT_MASTER_NODE_ID;
use cohort_io::cia402::od;
use cohort_io::cia402::sim_bus::Direction;
use cohort_io::cia402::{ConfigError, Master, MasterConfig, MasterEvent, PowerState, SimBus, SimDrive, SimDriveConfig};
use std::time::Duration;

const PERIOD: Duration = Duration::from_millis(1);
const CONSUMER: Duration = Duration::from_millis(30);

fn bus_with(cfg: MasterConfig, period: Duration) -> SimBus {
    let drives = cfg.drives.iter().map(|d| SimDrive::new(SimDriveConfig::new(d.node_id))).collect();
    SimBus::new(Master::new(cfg).unwrap(), drives, period)
}

fn bus(nodes: &[u8]) -> SimBus {
    bus_with(MasterConfig::new(nodes), PERIOD)
}

fn start(b: &mut SimBus) {
    b.run_until(400, |b| b.master.all_enabled()).expect("all drives enabled");
}

/// Start, then command torque until every drive applies it. Returns what each applies, ‰.
fn start_with_torque(b: &mut SimBus) -> Vec<i16> {
    start(b);
    for i in 0..b.drives.len() {
        b.master.set_torque(i, 0.5 - 0.3 * i as f64);
    }
    b.run(5);
    let applied: Vec<i16> = b.drives.iter().map(|d| d.io().torque_permille()).collect();
    assert!(applied.iter().all(|&t| t != 0), "{applied:?}");
    applied
}

/// EMCY frames with `code` from `node` among `frames`.
fn emcys(frames: &[CanFrame], node: u8, code: u16) -> usize {
    frames
        .iter()
        .filter(|f| f.std_id() == Some(cob::COB_EMCY + node as u16))
        .filter(|f| parse_emcy(f.data()).is_some_and(|e| e.code == code))
        .count()
}

/// The time of the last master heartbeat in the log.
fn last_master_heartbeat(b: &SimBus, master: u8) -> Duration {
    b.log()
        .iter()
        .filter(|(_, d, f)| *d == Direction::ToDrives && f.std_id() == Some(0x700 + master as u16))
        .map(|(t, _, _)| *t)
        .next_back()
        .expect("a master heartbeat")
}

#[test]
fn startup_writes_consumer_heartbeat_and_abort_option() {
    let mut b = bus(&[1, 5]);
    b.enable_log();
    start(&mut b);
    for d in &b.drives {
        let od = d.od();
        assert_eq!(od.get(od::CONSUMER_HEARTBEAT_TIME, 0), 1, "one consumer entry");
        assert_eq!(od.get(od::CONSUMER_HEARTBEAT_TIME, 1), 127 << 16 | 30, "master 127, 30 ms");
        assert_eq!(od.get_signed(od::ABORT_CONNECTION, 0), 3, "quick stop");
        assert_eq!(d.counters().sdo_aborts_sent, 0);
        assert_eq!(d.counters().consumer_timeouts, 0);
    }
    // Byte-exact, and both before the node's NMT start.
    let to_drives: Vec<&CanFrame> = b.log().iter().filter(|(_, d, _)| *d == Direction::ToDrives).map(|(_, _, f)| f).collect();
    let at = |id: u16, data: &[u8]| to_drives.iter().position(|f| f.std_id() == Some(id) && f.data() == data);
    let start_5 = at(0x000, &[0x01, 0x05]).expect("NMT start");
    let abort_5 = at(0x605, &[0x2B, 0x07, 0x60, 0x00, 0x03, 0x00, 0, 0]).expect("0x6007 = 3");
    let consumer_5 = at(0x605, &[0x23, 0x16, 0x10, 0x01, 30, 0, 0x7F, 0]).expect("0x1016 sub 1");
    assert!(abort_5 < consumer_5 && consumer_5 < start_5);
    // The master's heartbeat: 0x77F, operational, from the first period, every 10 ms.
    let hb: Vec<Duration> = b
        .log()
        .iter()
        .filter(|(_, d, f)| *d == Direction::ToDrives && f.std_id() == Some(0x77F))
        .inspect(|(_, _, f)| assert_eq!(f.data(), [0x05]))
        .map(|(t, _, _)| *t)
        .collect();
    assert_eq!(hb[0], Duration::ZERO);
    assert!(hb.windows(2).all(|w| w[1] - w[0] == Duration::from_millis(10)), "{hb:?}");
    assert_eq!(b.master.counters().heartbeats_sent, hb.len() as u64);
    // It is the last frame of its period.
    let p0: Vec<&CanFrame> =
        b.log().iter().filter(|(t, d, _)| *t == Duration::ZERO && *d == Direction::ToDrives).map(|(_, _, f)| f).collect();
    assert_eq!(p0.last().unwrap().std_id(), Some(0x77F));
}

#[test]
fn stalled_master_quick_stops_every_drive_within_the_consumer_time() {
    let mut b = bus(&[1, 2, 3]);
    b.enable_log();
    let applied = start_with_torque(&mut b);
    // The worst case: the master stops right after a heartbeat.
    b.run_until(20, |b| b.last_master_frames().iter().any(|f| f.std_id() == Some(0x77F))).unwrap();
    let last_step = b.now() - PERIOD;
    let last_hb = last_master_heartbeat(&b, 127);
    // The master stops; the drives go on with their clock.
    let mut stopped_at = vec![None; b.drives.len()];
    for _ in 0..100 {
        b.period_without_master();
        let t = b.now() - PERIOD;
        for (i, d) in b.drives.iter().enumerate() {
            if stopped_at[i].is_none() {
                if d.state() == PowerState::QuickStopActive {
                    stopped_at[i] = Some(t);
                } else {
                    // Until then the drive still applies the last torque: the gap this closes.
                    assert_eq!(d.io().torque_permille(), applied[i], "drive {i} at {t:?}");
                }
            }
        }
    }
    for (i, d) in b.drives.iter().enumerate() {
        let at = stopped_at[i].expect("quick stop");
        assert_eq!(last_hb, last_step);
        println!("drive {i}: last master step {last_step:?}, last heartbeat {last_hb:?}, quick stop at {at:?}");
        assert!(at - last_hb > CONSUMER, "not before the consumer time: {at:?}");
        assert!(at - last_step <= CONSUMER + PERIOD, "within the consumer time + one period: {at:?}");
        assert_eq!(d.state(), PowerState::QuickStopActive);
        assert_eq!(d.io().torque_permille(), 0);
        assert_eq!(d.applied_permille(), 0);
        assert!(!d.io().enabled());
        assert!(d.master_heartbeat_lost());
        assert_eq!(d.counters().consumer_timeouts, 1);
        assert_eq!(d.od().get(od::ERROR_REGISTER, 0), 0x11, "generic + communication");
        // EMCY 0x8130 exactly once, although 70 more periods passed without a heartbeat.
        assert_eq!(emcys(b.pending_to_master(), d.node_id(), emcy_code::HEARTBEAT), 1, "drive {i}");
    }
}

#[test]
fn running_master_never_trips_the_consumer() {
    for period in [PERIOD, Duration::from_millis(7)] {
        let mut cfg = MasterConfig::new(&[1, 2]);
        // 7 ms periods: the heartbeat goes out every 14 ms at worst, still within 30 ms; the
        // master's own supervision of the drives needs more room too.
        cfg.heartbeat_timeout = Duration::from_millis(50);
        cfg.pdo_timeout = Duration::from_millis(50);
        let mut b = bus_with(cfg, period);
        b.run_until(400, |b| b.master.all_enabled()).expect("all drives enabled");
        b.master.set_torques(&[0.5, -0.5]);
        b.run(5000);
        assert!(b.master.all_enabled() && !b.master.stopping(), "{period:?}");
        for d in &b.drives {
            assert_eq!(d.counters().consumer_timeouts, 0, "{period:?}");
            assert!(!d.master_heartbeat_lost());
            assert_eq!(d.state(), PowerState::OperationEnabled);
            assert_eq!(d.io().torque_permille().abs(), 200, "{period:?}");
        }
        let ev = b.master.drain_events();
        assert!(!ev.iter().any(|e| matches!(e, MasterEvent::Emcy { emcy, .. } if emcy.code == emcy_code::HEARTBEAT)));
        let sent = b.master.counters().heartbeats_sent;
        let span = b.now().as_millis() as u64;
        assert!(sent >= span / 14 && sent <= span / 10 + 1, "{period:?}: {sent} heartbeats in {span} ms");
    }
}

#[test]
fn resumed_master_re_enables_the_drives() {
    let mut b = bus(&[1, 2]);
    let applied = start_with_torque(&mut b);
    b.run_without_master(40);
    assert!(b.drives.iter().all(|d| d.state() == PowerState::QuickStopActive && d.io().torque_permille() == 0));
    // The master comes back with its last torque command: it takes in the backlog (each
    // drive's EMCY 0x8130 latches a drive fault) and keeps the drives stopped.
    b.period();
    for i in 0..2 {
        assert!(b.master.node(i).unwrap().stop.drive_fault, "{:?}", b.master.node(i).unwrap().stop);
    }
    let ev = b.master.drain_events();
    for node in [1, 2] {
        assert!(ev.iter().any(|e| matches!(e, MasterEvent::Emcy { node: n, emcy } if *n == node && emcy.code == 0x8130)));
    }
    b.run(15);
    for d in &b.drives {
        assert!(!d.master_heartbeat_lost(), "the master's heartbeat is back");
        assert_eq!(d.state(), PowerState::QuickStopActive, "no re-enable before reset_faults");
        assert_eq!(d.io().torque_permille(), 0);
        assert_eq!(d.od().get(od::ERROR_REGISTER, 0), 0, "error gone (EMCY 0x0000)");
    }
    let ev = b.master.drain_events();
    assert!(ev.iter().any(|e| matches!(e, MasterEvent::Emcy { emcy, .. } if emcy.is_reset())));
    // Normal recovery: quick stop active → disable voltage → shutdown → switch on → enable.
    b.master.reset_faults();
    let took = b.run_until(50, |b| b.master.all_enabled()).expect("re-enabled");
    println!("re-enabled {took} periods after reset_faults");
    b.run(3);
    for (i, d) in b.drives.iter().enumerate() {
        assert_eq!(d.io().torque_permille(), applied[i], "torque flows again");
        assert_eq!(d.counters().consumer_timeouts, 1);
    }
}

/// Master and one drive stepped by hand; `drop_heartbeat` loses the master's heartbeat on
/// the way, everything else gets through.
struct Link {
    master: Master,
    drive: SimDrive,
    to_master: Vec<CanFrame>,
    now: Duration,
}

impl Link {
    fn new(cfg: MasterConfig) -> Self {
        let drive = SimDrive::new(SimDriveConfig::new(cfg.drives[0].node_id));
        Self { master: Master::new(cfg).unwrap(), drive, to_master: Vec::new(), now: Duration::ZERO }
    }

    fn period(&mut self, drop_heartbeat: bool) {
        let rx = std::mem::take(&mut self.to_master);
        let mut out = self.master.step(self.now, &rx);
        if drop_heartbeat {
            out.retain(|f| cob::classify(f.std_id().unwrap()) != cob::Cob::Heartbeat(127));
        }
        self.drive.step_into(self.now, &out, &mut self.to_master);
        self.now += PERIOD;
    }

    fn run(&mut self, n: usize, drop_heartbeat: bool) {
        for _ in 0..n {
            self.period(drop_heartbeat);
        }
    }
}

#[test]
fn enable_refused_while_the_master_heartbeat_is_missing() {
    let mut l = Link::new(MasterConfig::new(&[4]));
    l.run(150, false);
    assert!(l.master.all_enabled());
    l.master.set_torque(0, 0.25);
    l.run(40, true);
    assert_eq!(l.drive.state(), PowerState::QuickStopActive);
    assert!(l.master.node(0).unwrap().stop.drive_fault, "EMCY 0x8130 latched");
    // RPDOs still arrive and the master tries to re-enable, but the heartbeat does not.
    for _ in 0..10 {
        l.master.reset_faults();
        l.run(10, true);
        assert_ne!(l.drive.state(), PowerState::OperationEnabled);
        assert_eq!(l.drive.io().torque_permille(), 0);
    }
    assert_eq!(l.drive.state(), PowerState::SwitchedOn, "held just short of operation enabled");
    assert_eq!(l.drive.counters().consumer_timeouts, 1);
    // Heartbeat back: the same requests now succeed.
    l.run(5, false);
    l.master.reset_faults();
    l.run(10, false);
    assert!(l.master.all_enabled());
    assert_eq!(l.drive.io().torque_permille(), 100);
}

#[test]
fn other_abort_options() {
    for (option, want) in [(2, PowerState::SwitchOnDisabled), (1, PowerState::Fault), (0, PowerState::OperationEnabled)] {
        let mut cfg = MasterConfig::new(&[3]);
        cfg.abort_option = option;
        let mut b = bus_with(cfg, PERIOD);
        start_with_torque(&mut b);
        b.run_without_master(40);
        let d = &b.drives[0];
        assert_eq!(d.od().get_signed(od::ABORT_CONNECTION, 0), option as i32);
        assert_eq!(d.state(), want, "0x6007 = {option}");
        assert_eq!(emcys(b.pending_to_master(), 3, emcy_code::HEARTBEAT), 1, "0x6007 = {option}");
        if option == 0 {
            assert_eq!(d.io().torque_permille(), 200, "no action");
        } else {
            assert_eq!(d.io().torque_permille(), 0);
        }
        if option == 1 {
            assert_eq!(d.od().get(od::ERROR_CODE, 0), 0x8130);
            // Recovery from fault: heartbeat back, fault reset edge, enable.
            b.run(15);
            b.master.reset_faults();
            b.run_until(50, |b| b.master.all_enabled()).expect("fault reset and re-enabled");
            b.run(3);
            assert_eq!(b.drives[0].io().torque_permille(), 200);
        }
    }
}

#[test]
fn consumer_off_by_default_in_the_drive() {
    // A drive nobody configured (0x1016 sub 1 = 0) consumes nothing: NMT start, no master
    // heartbeat ever, no reaction.
    let mut d = SimDrive::new(SimDriveConfig::new(1));
    d.step(Duration::ZERO, &[]);
    d.step(PERIOD, &[cob::nmt_frame(cob::NmtCommand::Start, 1)]);
    for k in 2..1000 {
        d.step(PERIOD * k, &[]);
    }
    assert_eq!(d.counters().consumer_timeouts, 0);
    assert_eq!(d.counters().emcys_sent, 0);
    // The dictionary's rules: sub 0 read-only, no sub 2, reserved bits, unsupported 0x6007.
    let sdo = |d: &mut SimDrive, t: u32, req: [u8; 8]| {
        let out = d.step(PERIOD * t, &[CanFrame::new(0x601, &req).unwrap()]);
        out.iter().find(|f| f.std_id() == Some(0x581)).unwrap().data().to_vec()
    };
    assert_eq!(sdo(&mut d, 1000, [0x2F, 0x16, 0x10, 0x00, 2, 0, 0, 0])[4..], [0x02, 0x00, 0x01, 0x06], "read only");
    assert_eq!(sdo(&mut d, 1001, [0x23, 0x16, 0x10, 0x02, 30, 0, 127, 0])[4..], [0x11, 0x00, 0x09, 0x06], "no sub 2");
    assert_eq!(sdo(&mut d, 1002, [0x23, 0x16, 0x10, 0x01, 30, 0, 127, 1])[4..], [0x30, 0x00, 0x09, 0x06], "reserved");
    assert_eq!(sdo(&mut d, 1003, [0x2B, 0x07, 0x60, 0x00, 4, 0, 0, 0])[4..], [0x30, 0x00, 0x09, 0x06], "option 4");
    assert_eq!(sdo(&mut d, 1004, [0x40, 0x07, 0x60, 0x00, 0, 0, 0, 0])[..6], [0x4B, 0x07, 0x60, 0x00, 1, 0], "default 1");
    // Written while operational: the timer starts at the write.
    assert_eq!(sdo(&mut d, 1005, [0x23, 0x16, 0x10, 0x01, 20, 0, 127, 0])[0], 0x60);
    for t in 1006..=1025 {
        d.step(PERIOD * t, &[]);
    }
    assert_eq!(d.counters().consumer_timeouts, 0, "20 ms after the write: not yet");
    d.step(PERIOD * 1026, &[]);
    assert_eq!(d.counters().consumer_timeouts, 1, "more than 20 ms");
}

#[test]
fn master_node_id_and_consumer_checks() {
    let new = |f: &dyn Fn(&mut MasterConfig)| {
        let mut c = MasterConfig::new(&[1, 2]);
        f(&mut c);
        Master::new(c).err()
    };
    assert_eq!(DEFAULT_MASTER_NODE_ID, 127);
    assert_eq!(MasterConfig::new(&[1]).master_node_id, 127);
    assert_eq!(MasterConfig::new(&[1]).consumer_timeout, CONSUMER);
    assert_eq!(MasterConfig::new(&[1]).abort_option, 3);
    assert_eq!(new(&|_| {}), None);
    assert_eq!(new(&|c| c.master_node_id = 0), Some(ConfigError::BadMasterNodeId(0)));
    assert_eq!(new(&|c| c.master_node_id = 128), Some(ConfigError::BadMasterNodeId(128)));
    assert_eq!(new(&|c| c.master_node_id = 2), Some(ConfigError::MasterNodeIdTaken(2)));
    assert_eq!(Master::new(MasterConfig::new(&[1, 127])).err(), Some(ConfigError::MasterNodeIdTaken(127)));
    assert_eq!(new(&|c| c.master_node_id = 100), None);
    assert_eq!(new(&|c| c.heartbeat_producer_ms = 0), Some(ConfigError::ZeroHeartbeatPeriod));
    for bad in [0, 10, 5] {
        let t = Duration::from_millis(bad);
        assert_eq!(new(&|c| c.consumer_timeout = t), Some(ConfigError::BadConsumerTimeout(t)), "{bad} ms");
    }
    for t in [Duration::from_micros(65_535_001), Duration::from_millis(65_536), Duration::from_micros(9_999)] {
        assert_eq!(new(&|c| c.consumer_timeout = t), Some(ConfigError::BadConsumerTimeout(t)), "{t:?}");
    }
    assert_eq!(new(&|c| c.consumer_timeout = Duration::from_millis(65_535)), None);
    assert_eq!(new(&|c| c.consumer_timeout = Duration::from_millis(11)), None);
    // Sent in whole ms, rounded up: 10.2 ms is 11 ms, longer than the 10 ms period.
    assert_eq!(new(&|c| c.consumer_timeout = Duration::from_micros(10_200)), None);
    for bad in [-1, 4] {
        assert_eq!(new(&|c| c.abort_option = bad), Some(ConfigError::BadAbortOption(bad)));
    }
    // Another master id: its heartbeat on 0x764 and in the drives' 0x1016.
    let mut cfg = MasterConfig::new(&[1]);
    cfg.master_node_id = 100;
    cfg.consumer_timeout = Duration::from_secs_f64(0.045); // not exactly 45 ms in binary
    let mut b = bus_with(cfg, PERIOD);
    b.enable_log();
    start(&mut b);
    assert_eq!(b.drives[0].od().get(od::CONSUMER_HEARTBEAT_TIME, 1), 100 << 16 | 45);
    assert!(b.log().iter().any(|(_, _, f)| f.std_id() == Some(0x764)));
    assert!(!b.log().iter().any(|(_, _, f)| f.std_id() == Some(0x77F)));
    b.run(7);
    let last_hb = last_master_heartbeat(&b, 100);
    let at = (0..100)
        .find_map(|_| {
            b.period_without_master();
            (b.drives[0].state() == PowerState::QuickStopActive).then(|| b.now() - PERIOD)
        })
        .expect("quick stop");
    assert_eq!(at - last_hb, Duration::from_millis(46), "first step past 45 ms");
}
