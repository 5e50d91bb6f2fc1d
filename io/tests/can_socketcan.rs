//! SocketCAN transport. The frame conversions need no kernel support and run everywhere. The
//! tests that need CAN sockets are ignored by default (so a machine without AF_CAN, like this
//! development VM, reports them as skipped, not passed); run them with `-- --ignored` on a host
//! with vcan0. Even then they check `af_can_available()` first and print "NOT RUN" if it is
//! missing.

use cohort_io::can::socketcan::{from_libc_classic, from_libc_fd, to_libc_classic, to_libc_fd};
use cohort_io::can::{af_can_available, CanFrame, CanTransport, SocketCanTransport, TransportError};
use std::io::Write;
use std::time::{Duration, Instant};

/// Print a NOT RUN line past the harness's capture, so it shows in every run.
fn not_run(test: &str, why: &str) {
    let _ = writeln!(std::io::stderr().lock(), "NOT RUN: {why}: can_socketcan::{test} did not run");
}

/// Whether `ifname` exists (e.g. `vcan0`).
fn has_iface(ifname: &str) -> bool {
    std::path::Path::new("/sys/class/net").join(ifname).exists()
}

#[test]
fn libc_conversions_round_trip() {
    let frames = [
        CanFrame::new(0x123, &[0x11, 0x22]).unwrap(),
        CanFrame::new(0x7FF, &[]).unwrap(),
        CanFrame::new_extended(0x1ABC_DEF0, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
        CanFrame::new_remote(0x601, false, 8).unwrap(),
        CanFrame::new_error(0x0000_0004, &[0, 0x10, 0, 0, 0, 0, 0, 0]).unwrap(),
    ];
    for f in frames {
        let raw = to_libc_classic(&f).unwrap();
        assert_eq!(raw.can_id, f.id_word());
        assert_eq!(raw.can_dlc as usize, f.len());
        assert_eq!(from_libc_classic(&raw).unwrap(), f);
    }
    let fd = CanFrame::new_fd(0x42, false, &[0xAB; 48], 0x01).unwrap();
    assert!(to_libc_classic(&fd).is_none());
    let raw = to_libc_fd(&fd);
    assert_eq!((raw.len, raw.flags), (48, 0x01 | 0x04));
    assert_eq!(from_libc_fd(&raw).unwrap(), fd);
}

#[test]
fn open_refused_without_af_can() {
    if af_can_available() {
        not_run("open_refused_without_af_can", "AF_CAN is present (this test covers its absence)");
        return;
    }
    assert!(matches!(SocketCanTransport::open("vcan0"), Err(TransportError::NoAfCan)));
    assert!(matches!(SocketCanTransport::open_fd("can0"), Err(TransportError::NoAfCan)));
}

#[test]
#[ignore = "needs AF_CAN and vcan0 (this VM's kernel has no AF_CAN): cargo test -p cohort-io --test can_socketcan -- --ignored"]
fn vcan_send_receive_requires_af_can() {
    if !af_can_available() {
        not_run("vcan_send_receive_requires_af_can", "no AF_CAN");
        return;
    }
    if !has_iface("vcan0") {
        not_run("vcan_send_receive_requires_af_can", "no vcan0 interface");
        return;
    }
    let mut a = SocketCanTransport::open("vcan0").unwrap();
    let mut b = SocketCanTransport::open("vcan0").unwrap();
    let sent: Vec<CanFrame> = (0..50u16).map(|i| CanFrame::new(0x180 + (i % 16), &i.to_le_bytes()).unwrap()).collect();
    for f in &sent {
        a.send(f).unwrap();
    }
    a.flush().unwrap();
    let deadline = Instant::now() + Duration::from_secs(1);
    let mut got = Vec::new();
    while got.len() < sent.len() && Instant::now() < deadline {
        if let Some(f) = b.try_recv().unwrap() {
            got.push(f);
        } else {
            b.wait_readable(Duration::from_millis(10)).unwrap();
        }
    }
    assert_eq!(got, sent);
    assert_eq!(a.counters().frames_sent, 50);
    assert_eq!(b.counters().frames_received, 50);
}

#[test]
#[ignore = "needs AF_CAN and vcan0 (this VM's kernel has no AF_CAN): cargo test -p cohort-io --test can_socketcan -- --ignored"]
fn vcan_fd_frames_require_af_can() {
    if !af_can_available() {
        not_run("vcan_fd_frames_require_af_can", "no AF_CAN");
        return;
    }
    if !has_iface("vcan0") {
        not_run("vcan_fd_frames_require_af_can", "no vcan0 interface");
        return;
    }
    let mut classic = SocketCanTransport::open("vcan0").unwrap();
    let fd = CanFrame::new_fd(0x100, false, &[1; 64], 0x01).unwrap();
    assert!(matches!(classic.send(&fd), Err(TransportError::Unsupported(_))));
    let mut a = SocketCanTransport::open_fd("vcan0").unwrap();
    let mut b = SocketCanTransport::open_fd("vcan0").unwrap();
    match a.send(&fd) {
        Ok(()) => {}
        Err(e) => {
            // vcan0 created without `mtu 72` carries classic frames only.
            not_run("vcan_fd_frames_require_af_can", &format!("vcan0 refuses CAN FD ({e})"));
            return;
        }
    }
    let deadline = Instant::now() + Duration::from_secs(1);
    while Instant::now() < deadline {
        if let Some(f) = b.try_recv().unwrap() {
            assert_eq!(f, fd);
            return;
        }
        b.wait_readable(Duration::from_millis(10)).unwrap();
    }
    panic!("CAN FD frame not received on vcan0");
}
