//! CiA 402 / CANopen protocol pieces, byte-exact: COB-IDs, NMT, SDO expedited frames and
//! aborts, the CST PDO layouts, statusword masks and controlword sequences, heartbeat
//! monitoring, EMCY parsing, torque scaling, the SDO client's timeouts; and the fuzz entry
//! points on generated input.

use cohort_io::can::CanFrame;
use cohort_io::cia402::cob::{self, classify, parse_emcy, parse_heartbeat, parse_nmt, Cob, Emcy, NmtCommand, NmtState};
use cohort_io::cia402::heartbeat::{HeartbeatMonitor, HeartbeatStatus};
use cohort_io::cia402::pdo::{cst_mapping_jobs, Rpdo1, Tpdo1, Tpdo2, RPDO1_MAP, TPDO1_MAP, TPDO2_MAP};
use cohort_io::cia402::power::{controlword as cw, decode_command, Command, DevicePower, PowerController};
use cohort_io::cia402::sdo::{abort, SdoParseError, SdoRequest, SdoResponse};
use cohort_io::cia402::sdo_client::{SdoClient, SdoJob, SdoOutcome};
use cohort_io::cia402::{fuzz_pdo, fuzz_sdo, to_permille, PowerGoal, PowerState};
use std::time::Duration;

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

#[test]
fn cob_ids_and_nmt_bytes() {
    let f = cob::nmt_frame(NmtCommand::Start, 5);
    assert_eq!((f.std_id(), f.data()), (Some(0x000), &[0x01, 0x05][..]));
    assert_eq!(cob::nmt_frame(NmtCommand::PreOperational, 0).data(), [0x80, 0x00]);
    assert_eq!(cob::nmt_frame(NmtCommand::ResetCommunication, 127).data(), [0x82, 0x7F]);
    assert_eq!(parse_nmt(&[0x81, 3]), Some((NmtCommand::ResetNode, 3)));
    assert_eq!(parse_nmt(&[0x03, 3]), None);
    assert_eq!(parse_nmt(&[0x01]), None);
    assert_eq!(parse_nmt(&[0x01, 0x80]), None);
    let s = cob::sync_frame();
    assert_eq!((s.std_id(), s.len()), (Some(0x080), 0));
    assert_eq!(cob::heartbeat_frame(3, NmtState::Operational).data(), [0x05]);
    assert_eq!(cob::heartbeat_frame(3, NmtState::PreOperational).std_id(), Some(0x703));
    assert_eq!(parse_heartbeat(&[0x7F]), Some(NmtState::PreOperational));
    assert_eq!(parse_heartbeat(&[0x00]), Some(NmtState::BootUp));
    assert_eq!(parse_heartbeat(&[0x85]), Some(NmtState::Operational), "toggle bit ignored");
    assert_eq!(parse_heartbeat(&[0x42]), None);
    assert_eq!(parse_heartbeat(&[0x05, 0]), None);
    for (id, want) in [
        (0x000, Cob::Nmt),
        (0x080, Cob::Sync),
        (0x081, Cob::Emcy(1)),
        (0x185, Cob::Tpdo(1, 5)),
        (0x285, Cob::Tpdo(2, 5)),
        (0x4FF, Cob::Tpdo(4, 127)),
        (0x205, Cob::Rpdo(1, 5)),
        (0x585, Cob::SdoTx(5)),
        (0x605, Cob::SdoRx(5)),
        (0x705, Cob::Heartbeat(5)),
        (0x180, Cob::Other(0x180)),
        (0x7E5, Cob::Other(0x7E5)),
    ] {
        assert_eq!(classify(id), want, "{id:#x}");
    }
}

#[test]
fn sdo_expedited_bytes() {
    let dl = |job: SdoJob| match job.op {
        cohort_io::cia402::sdo_client::SdoOp::Download { data, len } => {
            SdoRequest::Download { index: job.index, sub: job.sub, data, len }.encode()
        }
        _ => unreachable!(),
    };
    // Mode 10 to 0x6060: the vector of docs/protocols.md, Test vectors.
    assert_eq!(dl(SdoJob::write_i8(0x6060, 0, 10)), [0x2F, 0x60, 0x60, 0x00, 0x0A, 0x00, 0x00, 0x00]);
    assert_eq!(dl(SdoJob::write_u16(0x1017, 0, 10)), [0x2B, 0x17, 0x10, 0x00, 0x0A, 0x00, 0x00, 0x00]);
    assert_eq!(dl(SdoJob::write_u32(0x1400, 1, 0x8000_0205)), [0x23, 0x00, 0x14, 0x01, 0x05, 0x02, 0x00, 0x80]);
    let three = SdoRequest::Download { index: 0x2000, sub: 2, data: [1, 2, 3, 0], len: 3 };
    assert_eq!(three.encode(), [0x27, 0x00, 0x20, 0x02, 1, 2, 3, 0]);
    assert_eq!(SdoRequest::Upload { index: 0x6076, sub: 0 }.encode(), [0x40, 0x76, 0x60, 0x00, 0, 0, 0, 0]);
    assert_eq!(
        SdoRequest::Abort { index: 0x6060, sub: 0, code: abort::TIMEOUT }.encode(),
        [0x80, 0x60, 0x60, 0x00, 0x00, 0x00, 0x04, 0x05]
    );
    assert_eq!(SdoResponse::DownloadAck { index: 0x6060, sub: 0 }.encode(), [0x60, 0x60, 0x60, 0, 0, 0, 0, 0]);
    let up = SdoResponse::Upload { index: 0x6076, sub: 0, data: 2500u32.to_le_bytes(), len: 4 };
    assert_eq!(up.encode(), [0x43, 0x76, 0x60, 0x00, 0xC4, 0x09, 0x00, 0x00]);
    assert_eq!(
        SdoResponse::parse(&[0x4B, 0x41, 0x60, 0, 0x27, 0x02, 0, 0]).unwrap(),
        SdoResponse::Upload { index: 0x6041, sub: 0, data: [0x27, 0x02, 0, 0], len: 2 }
    );
    assert_eq!(
        SdoResponse::parse(&[0x4F, 0x61, 0x60, 0, 10, 0, 0, 0]).unwrap(),
        SdoResponse::Upload { index: 0x6061, sub: 0, data: [10, 0, 0, 0], len: 1 }
    );
    assert_eq!(
        SdoResponse::parse(&[0x80, 0x76, 0x60, 0, 0x00, 0x00, 0x02, 0x06]).unwrap(),
        SdoResponse::Abort { index: 0x6076, sub: 0, code: abort::NO_OBJECT }
    );
    // Segmented upload answer: understood as unsupported, not malformed.
    assert_eq!(SdoResponse::parse(&[0x41, 0x08, 0x10, 0, 20, 0, 0, 0]), Err(SdoParseError::Unsupported { index: 0x1008, sub: 0 }));
    assert_eq!(SdoResponse::parse(&[0x60, 0x17]), Err(SdoParseError::Malformed));
    assert_eq!(SdoRequest::parse(&[0x2F, 0x60, 0x60, 0x00]), Err(SdoParseError::Malformed), "1 data byte missing");
    assert_eq!(SdoRequest::parse(&[0x40, 0x41, 0x60, 0x00]), Ok(SdoRequest::Upload { index: 0x6041, sub: 0 }), "short upload accepted");
    assert_eq!(SdoRequest::parse(&[0x21, 0x00, 0x20, 0, 9, 0, 0, 0]), Err(SdoParseError::Unsupported { index: 0x2000, sub: 0 }));
}

#[test]
fn cst_pdo_layouts() {
    let r = Rpdo1 { controlword: 0x000F, target_torque: -500 };
    let f = r.to_frame(3);
    assert_eq!((f.std_id(), f.data()), (Some(0x203), &[0x0F, 0x00, 0x0C, 0xFE][..]));
    assert_eq!(Rpdo1::decode(f.data()), Ok(r));
    let t1 = Tpdo1 { statusword: 0x0237, position: -2, torque: 250 };
    let f = t1.to_frame(3);
    assert_eq!((f.std_id(), f.data()), (Some(0x183), &[0x37, 0x02, 0xFE, 0xFF, 0xFF, 0xFF, 0xFA, 0x00][..]));
    assert_eq!(Tpdo1::decode(f.data()), Ok(t1));
    let t2 = Tpdo2 { velocity: 4096, mode_display: 10 };
    let f = t2.to_frame(3);
    assert_eq!((f.std_id(), f.data()), (Some(0x283), &[0x00, 0x10, 0x00, 0x00, 0x0A][..]));
    assert_eq!(Tpdo2::decode(f.data()), Ok(t2));
    assert!(Tpdo1::decode(&[0; 7]).is_err());
    assert!(Rpdo1::decode(&[0; 3]).is_err());
    assert_eq!(Tpdo2::decode(&[0, 0, 0, 0, 10, 0xEE]).unwrap().mode_display, 10, "longer accepted");
    assert_eq!(RPDO1_MAP, [0x6040_0010, 0x6071_0010]);
    assert_eq!(TPDO1_MAP, [0x6041_0010, 0x6064_0020, 0x6077_0010]);
    assert_eq!(TPDO2_MAP, [0x606C_0020, 0x6061_0008]);
    // The mapping procedure for RPDO1 of node 3 starts by disabling it and ends by enabling it.
    let jobs = cst_mapping_jobs(3);
    assert_eq!((jobs[0].index, jobs[0].sub), (0x1400, 1));
    assert_eq!(jobs.len(), (5 + 2) + (5 + 3) + (5 + 2));
}

#[test]
fn statusword_masks() {
    use PowerState::*;
    let cases = [
        (0x0000, NotReadyToSwitchOn),
        (0x0040, SwitchOnDisabled),
        (0x0250, SwitchOnDisabled),
        (0x0021, ReadyToSwitchOn),
        (0x0231, ReadyToSwitchOn),
        (0x0023, SwitchedOn),
        (0x0027, OperationEnabled),
        (0x1637, OperationEnabled),
        (0x0007, QuickStopActive),
        (0x0217, QuickStopActive),
        (0x000F, FaultReactionActive),
        (0x0008, Fault),
        (0x0228, Fault),
        (0x02B8, Fault),
    ];
    for (sw, want) in cases {
        assert_eq!(PowerState::from_statusword(sw), Some(want), "{sw:#06x}");
        assert_eq!(PowerState::from_statusword(want.statusword_bits()), Some(want));
    }
    assert_eq!(PowerState::from_statusword(0x0001), None);
    assert_eq!(PowerState::from_statusword(0x0061), None);
}

#[test]
fn controlword_sequence_and_fault_reset_edge() {
    use PowerState::*;
    let mut pc = PowerController::new();
    assert_eq!(pc.next(None, PowerGoal::Enable), cw::SHUTDOWN);
    assert_eq!(pc.next(Some(SwitchOnDisabled), PowerGoal::Enable), 0x06);
    assert_eq!(pc.next(Some(ReadyToSwitchOn), PowerGoal::Enable), 0x07);
    assert_eq!(pc.next(Some(SwitchedOn), PowerGoal::Enable), 0x0F);
    assert_eq!(pc.next(Some(OperationEnabled), PowerGoal::Enable), 0x0F);
    assert_eq!(pc.next(Some(OperationEnabled), PowerGoal::QuickStop), 0x02);
    assert_eq!(pc.next(Some(QuickStopActive), PowerGoal::QuickStop), 0x02);
    assert_eq!(pc.next(Some(QuickStopActive), PowerGoal::Enable), 0x00);
    assert_eq!(pc.next(Some(OperationEnabled), PowerGoal::Shutdown), 0x06);
    // In fault: nothing but 0 until a reset is asked for; then one rising edge of bit 7,
    // held, dropped, retried, and given up after the attempts.
    assert_eq!(pc.next(Some(Fault), PowerGoal::Enable), 0x00);
    pc.request_fault_reset();
    let seq: Vec<u16> = (0..16).map(|_| pc.next(Some(Fault), PowerGoal::QuickStop)).collect();
    assert_eq!(seq[..6], [0x80, 0x80, 0x80, 0x80, 0x00, 0x80]);
    assert!(!pc.fault_reset_pending(), "gave up after 3 edges");
    assert!(seq[15] == 0x00);
    pc.request_fault_reset();
    assert_eq!(pc.next(Some(Fault), PowerGoal::Enable), 0x80);
    assert_eq!(pc.next(Some(SwitchOnDisabled), PowerGoal::Enable), 0x06, "out of fault: bit 7 drops");
    assert!(!pc.fault_reset_pending());

    for (word, want) in [
        (0x06, Command::Shutdown),
        (0x07, Command::SwitchOn),
        (0x0F, Command::EnableOperation),
        (0x00, Command::DisableVoltage),
        (0x02, Command::QuickStop),
        (0x0B, Command::QuickStop),
        (0x8F, Command::FaultResetBit),
    ] {
        assert_eq!(decode_command(word), want, "{word:#x}");
    }
}

#[test]
fn device_state_machine_transitions() {
    use PowerState::*;
    let mut d = DevicePower::new();
    assert_eq!(d.state(), NotReadyToSwitchOn);
    d.apply(0x06);
    assert_eq!(d.state(), NotReadyToSwitchOn, "no command before initialisation");
    d.power_up();
    for (word, want) in [(0x0F, SwitchOnDisabled), (0x06, ReadyToSwitchOn), (0x07, SwitchedOn), (0x0F, OperationEnabled)] {
        d.apply(word);
        assert_eq!(d.state(), want);
    }
    d.apply(0x02);
    assert_eq!(d.state(), QuickStopActive);
    d.apply(0x0F);
    assert_eq!(d.state(), OperationEnabled, "option code 5..8: back from quick stop");
    d.fault();
    assert_eq!(d.state(), FaultReactionActive);
    d.fault_reaction_done();
    assert_eq!(d.state(), Fault);
    assert!(d.apply(0x80), "rising edge of bit 7 resets");
    assert_eq!(d.state(), SwitchOnDisabled);
    d.fault();
    d.fault_reaction_done();
    assert!(!d.apply(0x80), "bit 7 already high: no edge");
    assert_eq!(d.state(), Fault);
    d.apply(0x00);
    assert!(d.apply(0x80));
    assert_eq!(d.state(), SwitchOnDisabled);
}

#[test]
fn heartbeat_monitor_timing() {
    let mut m = HeartbeatMonitor::new(ms(30));
    assert_eq!(m.check(ms(1000)), (HeartbeatStatus::Idle, false));
    m.arm(ms(0));
    assert_eq!(m.check(ms(30)), (HeartbeatStatus::Alive, false), "a node gets its full timeout from arming");
    assert_eq!(m.check(ms(31)), (HeartbeatStatus::Lost, true));
    assert_eq!(m.check(ms(32)), (HeartbeatStatus::Lost, false), "reported once");
    m.on_heartbeat(ms(40), NmtState::Operational);
    assert_eq!(m.check(ms(50)), (HeartbeatStatus::Alive, false));
    assert_eq!(m.check(ms(70)), (HeartbeatStatus::Alive, false));
    assert_eq!(m.check(ms(71)), (HeartbeatStatus::Lost, true));
    assert_eq!(m.losses(), 2);
}

#[test]
fn emcy_parsing() {
    let e = parse_emcy(&[0x10, 0x23, 0x03, 1, 2, 3, 4, 5]).unwrap();
    assert_eq!(e, Emcy { code: 0x2310, register: 0x03, vendor: [1, 2, 3, 4, 5] });
    assert_eq!(e.to_frame(4).data(), [0x10, 0x23, 0x03, 1, 2, 3, 4, 5]);
    assert_eq!(e.to_frame(4).std_id(), Some(0x084));
    assert_eq!(parse_emcy(&[0, 0, 0]).map(|e| e.is_reset()), Some(true), "short EMCY tolerated");
    assert_eq!(parse_emcy(&[0x10, 0x23]), None);
    assert_eq!(parse_emcy(&[]), None);
}

#[test]
fn torque_per_mille_scaling() {
    // Rated 2.5 N·m: 1 ‰ = 2.5 mN·m.
    assert_eq!(to_permille(1.25, Some(2500), 1000), 500);
    assert_eq!(to_permille(-0.5, Some(2500), 1000), -200);
    assert_eq!(to_permille(0.00124, Some(2500), 1000), 0);
    assert_eq!(to_permille(0.00126, Some(2500), 1000), 1);
    assert_eq!(to_permille(10.0, Some(2500), 1000), 1000, "saturated");
    assert_eq!(to_permille(-1e300, Some(2500), 1000), -1000, "saturated");
    assert_eq!(to_permille(1.0, Some(2500), 0), 0);
    assert_eq!(to_permille(f64::NAN, Some(2500), 1000), 0);
    assert_eq!(to_permille(1.0, None, 1000), 0, "no rated torque, no torque");
}

#[test]
fn sdo_client_timeouts_retries_and_aborts() {
    let mut c = SdoClient::new(2, ms(10), 1);
    let mut out = Vec::new();
    c.push(SdoJob::read(0x6076, 0).tagged(7));
    c.push(SdoJob::write_i8(0x6060, 0, 10));
    assert!(c.poll(ms(0), &mut out).is_none());
    assert_eq!(out.len(), 1);
    assert_eq!((out[0].std_id(), out[0].data()), (Some(0x602), &[0x40, 0x76, 0x60, 0, 0, 0, 0, 0][..]));
    out.clear();
    assert!(c.poll(ms(9), &mut out).is_none());
    assert!(out.is_empty(), "not yet timed out");
    assert!(c.poll(ms(10), &mut out).is_none());
    assert_eq!(out.len(), 1, "one retry");
    out.clear();
    let done = c.poll(ms(20), &mut out).unwrap();
    assert_eq!((done.outcome, done.job.tag), (SdoOutcome::TimedOut, 7));
    // Abort to the server, then the next job starts.
    assert_eq!(out[0].data(), [0x80, 0x76, 0x60, 0, 0x00, 0x00, 0x04, 0x05]);
    assert_eq!(out[1].data(), [0x2F, 0x60, 0x60, 0, 0x0A, 0, 0, 0]);
    out.clear();
    // A response for another object is ignored; an abort ends the job.
    assert_eq!(c.on_response(&[0x60, 0x17, 0x10, 0, 0, 0, 0, 0], &mut out), Ok(None));
    let done = c.on_response(&[0x80, 0x60, 0x60, 0, 0x30, 0x00, 0x09, 0x06], &mut out).unwrap().unwrap();
    assert_eq!(done.outcome, SdoOutcome::Aborted(abort::VALUE_RANGE));
    // Wrong kind of answer: protocol error and an abort 0x05040001 to the server.
    c.push(SdoJob::read(0x6041, 0));
    c.poll(ms(30), &mut out);
    out.clear();
    let done = c.on_response(&[0x60, 0x41, 0x60, 0, 0, 0, 0, 0], &mut out).unwrap().unwrap();
    assert_eq!(done.outcome, SdoOutcome::Protocol);
    assert_eq!(out[0].data(), [0x80, 0x41, 0x60, 0, 0x01, 0x00, 0x04, 0x05]);
    assert!(c.on_response(&[0x4B], &mut out).is_err());
    let k = c.counters();
    assert_eq!((k.timeouts, k.retries, k.aborts_received, k.malformed, k.unexpected), (1, 1, 1, 1, 1));
    assert!(c.is_idle());
}

/// xorshift64*.
fn gen(seed: &mut u64) -> u64 {
    *seed ^= *seed >> 12;
    *seed ^= *seed << 25;
    *seed ^= *seed >> 27;
    seed.wrapping_mul(0x2545_F491_4F6C_DD1D)
}

#[test]
fn fuzz_sdo_never_panics() {
    let mut s = 99u64;
    let cmds = [0x23u8, 0x27, 0x2B, 0x2F, 0x22, 0x21, 0x40, 0x43, 0x4F, 0x41, 0x60, 0x80, 0x00, 0xFF];
    let objects = [
        (0x6060u16, 0u8),
        (0x1017, 0),
        (0x1600, 0),
        (0x1600, 1),
        (0x1A00, 3),
        (0x1400, 1),
        (0x1800, 2),
        (0x6041, 0),
        (0x6076, 0),
        (0x1234, 0),
        (0x1018, 9),
    ];
    for _ in 0..3000 {
        let r = gen(&mut s);
        let (index, sub) = objects[(r % objects.len() as u64) as usize];
        let mut b = vec![cmds[((r >> 8) % cmds.len() as u64) as usize], index as u8, (index >> 8) as u8, sub];
        b.extend((r >> 16).to_le_bytes()[..4].iter());
        b.truncate(((r >> 48) % 10) as usize);
        fuzz_sdo(&b);
    }
}

#[test]
fn fuzz_pdo_never_panics() {
    let mut s = 7u64;
    for _ in 0..60 {
        let r = gen(&mut s);
        let n = (r % 10) as usize;
        let b: Vec<u8> = (0..n).map(|i| (gen(&mut s) >> (i % 8)) as u8).collect();
        fuzz_pdo(&b);
    }
    let f = CanFrame::new(0x201, &[0x0F, 0, 0xFF, 0x7F]).unwrap();
    fuzz_pdo(&[0, 0x0F, 0, 0xFF]);
    fuzz_pdo(f.data());
}
