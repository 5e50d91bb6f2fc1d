//! Drives without the optional objects 0x1016 (consumer heartbeat), 0x6007 (abort connection
//! option) and 0x6076 (rated torque): the master degrades with one event each and carries on,
//! or fails the node naming the object, the abort code in hex and what to configure.

use cohort_io::cia402::sdo::abort;
use cohort_io::cia402::{od, Master, MasterConfig, MasterEvent, NodeFailure, NodePhase, SimBus, SimDrive, SimDriveConfig};
use std::time::Duration;

const PERIOD: Duration = Duration::from_millis(1);

fn bus_without(cfg: MasterConfig, missing: &[u16]) -> SimBus {
    let drives = cfg
        .drives
        .iter()
        .map(|d| {
            let mut s = SimDrive::new(SimDriveConfig::new(d.node_id));
            for &index in missing {
                s.remove_object(index);
            }
            s
        })
        .collect();
    SimBus::new(Master::new(cfg).unwrap(), drives, PERIOD)
}

#[test]
fn a_drive_without_the_watch_objects_and_rated_torque_still_runs_on_the_configured_one() {
    let mut cfg = MasterConfig::new(&[1, 2]);
    for d in &mut cfg.drives {
        d.rated_torque_mnm = Some(4000); // the sim's own 0x6076 would say 2500
    }
    let mut b = bus_without(cfg, &[od::CONSUMER_HEARTBEAT_TIME, od::ABORT_CONNECTION, od::RATED_TORQUE]);
    b.run_until(400, |b| b.master.all_enabled()).expect("enabled without the optional objects");
    let missing: Vec<MasterEvent> =
        b.master.drain_events().into_iter().filter(|e| matches!(e, MasterEvent::OptionalMissing { .. })).collect();
    // One warning per object and node, each naming the object and the abort code in hex.
    assert_eq!(missing.len(), 6, "{missing:?}");
    let text: Vec<String> = missing.iter().map(|e| e.to_string()).collect();
    for (node, index) in [(1, "0x1016:01"), (1, "0x6007:00"), (1, "0x6076:00"), (2, "0x1016:01"), (2, "0x6007:00"), (2, "0x6076:00")] {
        let want = format!("node {node}: {index} aborted 0x06020000 (object does not exist); ");
        assert!(text.iter().any(|t| t.starts_with(&want)), "{want} in {text:#?}");
    }
    for n in b.master.nodes() {
        assert!(!n.watches_master && n.rated_torque_configured && n.rated_torque_mnm == Some(4000), "{n:?}");
    }
    // Torque is scaled by the configured rating: 1 N·m = 250 ‰ of 4 N·m.
    b.master.set_torques(&[1.0, -1.0]);
    b.period();
    let rpdo = |node: u16| {
        b.last_master_frames().iter().find(|f| f.std_id() == Some(0x200 + node)).map(|f| i16::from_le_bytes([f.data()[2], f.data()[3]]))
    };
    assert_eq!((rpdo(1), rpdo(2)), (Some(250), Some(-250)));
    // The master's own supervision is still there: a silent drive is caught.
    b.drives[1].set_silent(true);
    b.run(60);
    assert!(b.master.node(1).unwrap().stop.pdo_stale && b.master.stopping());
}

#[test]
fn without_0x6076_and_no_configured_rating_the_node_fails_saying_what_to_set() {
    let mut b = bus_without(MasterConfig::new(&[3]), &[od::RATED_TORQUE]);
    b.run(200);
    let phase = b.master.node(0).unwrap().phase;
    assert_eq!(phase, NodePhase::Failed(NodeFailure::RatedTorqueUnknown { code: abort::NO_OBJECT }));
    let NodePhase::Failed(f) = phase else { unreachable!() };
    assert_eq!(
        f.to_string(),
        "0x6076:00 aborted 0x06020000 (object does not exist) and no rated torque configured (set drives.rated_torque)"
    );
    // A required object missing is a failure too, named the same way.
    let mut b = bus_without(MasterConfig::new(&[4]), &[od::MODES_OF_OPERATION]);
    b.run(200);
    let NodePhase::Failed(f) = b.master.node(0).unwrap().phase else { panic!("node 4 should fail") };
    assert_eq!(f.to_string(), "0x6060:00 aborted 0x06020000 (object does not exist)");
    let e = b.master.drain_events().into_iter().find(|e| matches!(e, MasterEvent::Failed { .. })).unwrap();
    assert_eq!(e.to_string(), "node 4: failed: 0x6060:00 aborted 0x06020000 (object does not exist)");
}
