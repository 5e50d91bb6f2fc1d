//! The orderly end of a run, against simulated drives whose heartbeat consumer runs in every
//! NMT state (as CiA 301 has it): quick stop, disable voltage, consumer off, NMT
//! pre-operational — and then silence from the master raises nothing. The same silence
//! without the orderly end raises EMCY 0x8130 on every drive, so the test can fail.

use cohort_io::cia402::cob::{emcy_code, NmtState};
use cohort_io::cia402::pdo::Rpdo1;
use cohort_io::cia402::power::controlword;
use cohort_io::cia402::sim_bus::Direction;
use cohort_io::cia402::{od, EndStage, Master, MasterConfig, MasterEvent, PowerState, SimBus, SimDrive, SimDriveConfig};
use std::time::Duration;

const PERIOD: Duration = Duration::from_millis(1);

fn running_bus(missing: &[u16]) -> SimBus {
    let nodes = [1u8, 2];
    let drives = nodes
        .iter()
        .map(|&n| {
            let mut d = SimDrive::new(SimDriveConfig::new(n));
            for &index in missing {
                d.remove_object(index);
            }
            d
        })
        .collect();
    let mut cfg = MasterConfig::new(&nodes);
    for d in &mut cfg.drives {
        d.rated_torque_mnm = Some(2500);
    }
    let mut b = SimBus::new(Master::new(cfg).unwrap(), drives, PERIOD);
    b.run_until(400, |b| b.master.all_enabled()).expect("enabled");
    b.master.set_torques(&[0.8, -0.8]);
    b.run(20);
    b
}

/// The master goes away: 300 ms of the drives alone. Returns the EMCY codes they sent.
fn silence(b: &mut SimBus) -> Vec<u16> {
    let before: u64 = b.drives.iter().map(|d| d.counters().emcys_sent).sum();
    b.period(); // what came before is the master's
    for _ in 0..300 {
        b.period_without_master();
    }
    let codes: Vec<u16> = b
        .pending_to_master()
        .iter()
        .filter(|f| matches!(f.std_id(), Some(id) if (0x81..=0xFF).contains(&id)))
        .map(|f| u16::from_le_bytes([f.data()[0], f.data()[1]]))
        .collect();
    let sent: u64 = b.drives.iter().map(|d| d.counters().emcys_sent).sum::<u64>() - before;
    assert_eq!(codes.len() as u64, sent, "every EMCY the drives counted is on the bus");
    codes
}

#[test]
fn the_orderly_end_leaves_drives_disabled_pre_operational_and_quiet() {
    let mut b = running_bus(&[]);
    b.enable_log();
    let from = b.log().len();
    let emcys_before: u64 = b.drives.iter().map(|d| d.counters().emcys_sent).sum();
    assert_eq!(emcys_before, 0, "no EMCY from start-up and running");
    b.master.end();
    let periods = b.run_until(3000, |b| b.master.ended()).expect("the end finishes");
    println!("orderly end: {periods} periods of 1 ms");
    assert!(periods < 200, "{periods}");
    // On the wire, in order: quick stop with torque 0, then disable voltage, then the consumer
    // switched off (0x1016:01 = 0, expedited 4-byte download), then NMT pre-operational.
    let to_drives: Vec<_> = b.log()[from..].iter().filter(|(_, d, _)| *d == Direction::ToDrives).map(|(_, _, f)| *f).collect();
    let first = |p: &dyn Fn(&cohort_io::can::CanFrame) -> bool| to_drives.iter().position(p);
    let cw = |f: &cohort_io::can::CanFrame, want: u16| {
        f.std_id() == Some(0x201) && Rpdo1::decode(f.data()).is_ok_and(|r| r.controlword == want && r.target_torque == 0)
    };
    let quick = first(&|f| cw(f, controlword::QUICK_STOP)).expect("quick stop");
    let disable = first(&|f| cw(f, controlword::DISABLE_VOLTAGE)).expect("disable voltage");
    let consumer_off = first(&|f| f.std_id() == Some(0x601) && f.data() == [0x23, 0x16, 0x10, 0x01, 0, 0, 0, 0]).expect("0x1016:01 = 0");
    let pre_op = first(&|f| f.std_id() == Some(0) && f.data() == [0x80, 0x01]).expect("NMT pre-operational to node 1");
    assert!(quick < disable && disable < consumer_off && consumer_off < pre_op, "{quick} {disable} {consumer_off} {pre_op}");
    // Every RPDO after the end began carried torque 0.
    assert!(to_drives.iter().filter(|f| f.std_id() == Some(0x201)).all(|f| Rpdo1::decode(f.data()).unwrap().target_torque == 0));
    for d in &b.drives {
        assert_eq!((d.state(), d.nmt_state()), (PowerState::SwitchOnDisabled, NmtState::PreOperational), "node {}", d.node_id());
        assert_eq!(d.od().get(od::CONSUMER_HEARTBEAT_TIME, 1), 0, "node {}: consumer off", d.node_id());
    }
    let ended: Vec<String> =
        b.master.drain_events().iter().filter(|e| matches!(e, MasterEvent::Ended { .. })).map(|e| e.to_string()).collect();
    assert_eq!(
        ended,
        ["node 1: ended in switch on disabled / NMT pre-operational", "node 2: ended in switch on disabled / NMT pre-operational"]
    );
    assert_eq!(b.master.end_stage(), Some(EndStage::Done));
    assert_eq!(b.drives.iter().map(|d| d.counters().emcys_sent).sum::<u64>(), 0, "no EMCY during the end");
    // The master is gone: nothing from the drives but their heartbeats.
    assert_eq!(silence(&mut b), Vec::<u16>::new());
    assert!(b.drives.iter().all(|d| d.counters().consumer_timeouts == 0 && d.state() == PowerState::SwitchOnDisabled));
}

#[test]
fn without_the_orderly_end_the_drives_raise_a_heartbeat_emcy() {
    let mut b = running_bus(&[]);
    // The old end: quick stop for a few periods, then silence.
    b.master.set_agent_safe(false);
    b.run(5);
    let codes = silence(&mut b);
    assert_eq!(codes, [emcy_code::HEARTBEAT, emcy_code::HEARTBEAT], "one EMCY 0x8130 per drive");
    assert!(b.drives.iter().all(|d| d.nmt_state() == NmtState::Operational && d.state() == PowerState::QuickStopActive));
}

#[test]
fn a_drive_without_0x1016_ends_pre_operational_with_no_consumer_to_switch_off() {
    let mut b = running_bus(&[od::CONSUMER_HEARTBEAT_TIME]);
    b.enable_log();
    let from = b.log().len();
    b.master.end();
    b.run_until(3000, |b| b.master.ended()).expect("the end finishes");
    let sdo_writes = b.log()[from..].iter().filter(|(_, d, f)| *d == Direction::ToDrives && f.std_id() == Some(0x601)).count();
    assert_eq!(sdo_writes, 0, "no SDO to an object the drive lacks");
    assert!(b.drives.iter().all(|d| d.nmt_state() == NmtState::PreOperational && d.state() == PowerState::SwitchOnDisabled));
    assert_eq!(silence(&mut b), Vec::<u16>::new());
}

#[test]
fn a_drive_that_failed_during_the_run_is_released_too_and_every_outcome_is_reported() {
    use cohort_io::cia402::cob::{nmt_frame, NmtCommand};
    use cohort_io::cia402::{NodeFailure, NodePhase};
    let mut b = running_bus(&[]);
    // Node 2 is sent to pre-operational behind the master's back: it fails, still watching.
    b.inject_to_drives(nmt_frame(NmtCommand::PreOperational, 2));
    b.run(30);
    assert_eq!(b.master.node(1).unwrap().phase, NodePhase::Failed(NodeFailure::LeftOperational(NmtState::PreOperational)));
    b.master.end();
    b.run_until(3000, |b| b.master.ended()).expect("the end finishes");
    assert_eq!(b.drives[1].od().get(od::CONSUMER_HEARTBEAT_TIME, 1), 0, "the failed drive's watch is off too");
    assert_eq!(b.master.node(0).unwrap().consumer_off, Some(true));
    assert_eq!(b.master.node(1).unwrap().consumer_off, Some(true));
    let codes = silence(&mut b);
    assert_eq!(codes, Vec::<u16>::new(), "no drive speaks once the master is gone");
}
