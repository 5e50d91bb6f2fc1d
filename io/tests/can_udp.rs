//! The cannelloni UDP transport on 127.0.0.1: batching into one datagram per flush, splitting
//! at the payload limit, malformed and foreign datagrams dropped and counted, timeouts.

use cohort_io::can::cannelloni::encode_packet;
use cohort_io::can::{CanFrame, CanTransport, CannelloniUdp};
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

fn any_local() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

/// Two connected endpoints.
fn pair() -> (CannelloniUdp, CannelloniUdp) {
    let mut a = CannelloniUdp::bind(any_local(), any_local()).unwrap();
    let b = CannelloniUdp::bind(any_local(), a.local_addr().unwrap()).unwrap();
    a.set_peer(b.local_addr().unwrap());
    (a, b)
}

/// Receive until `n` frames arrived or 1 s passed.
fn recv_n(t: &mut CannelloniUdp, n: usize) -> Vec<CanFrame> {
    let deadline = Instant::now() + Duration::from_secs(1);
    let mut got = Vec::new();
    while got.len() < n && Instant::now() < deadline {
        if let Some(f) = t.recv_timeout(Duration::from_millis(20)).unwrap() {
            got.push(f);
        }
    }
    got
}

#[test]
fn batches_one_datagram_per_flush() {
    let (mut a, mut b) = pair();
    let frames: Vec<CanFrame> = (0..10u16).map(|i| CanFrame::new(0x180 + i, &[i as u8; 8]).unwrap()).collect();
    for f in &frames {
        a.send(f).unwrap();
    }
    assert_eq!(a.pending_frames(), 10);
    assert_eq!(a.counters().packets_sent, 0, "nothing leaves before flush");
    assert_eq!(b.try_recv().unwrap(), None);
    a.flush().unwrap();
    assert_eq!(a.pending_frames(), 0);
    assert_eq!(recv_n(&mut b, 10), frames);
    let (ca, cb) = (a.counters(), b.counters());
    assert_eq!((ca.packets_sent, ca.frames_sent), (1, 10));
    assert_eq!((cb.packets_received, cb.frames_received, cb.malformed, cb.seq_gaps), (1, 10, 0, 0));
    a.flush().unwrap();
    assert_eq!(a.counters().packets_sent, 1, "an empty flush sends nothing");
}

#[test]
fn splits_at_payload_limit_and_keeps_order() {
    let (mut a, mut b) = pair();
    a.set_max_payload(200);
    let frames: Vec<CanFrame> = (0..100u16).map(|i| CanFrame::new(i, &(i as u64).to_le_bytes()).unwrap()).collect();
    for f in &frames {
        a.send(f).unwrap();
    }
    a.flush().unwrap();
    // 13 bytes per frame, 5 of header: 15 frames per 200-byte datagram → 7 datagrams.
    assert_eq!(a.counters().packets_sent, 7);
    assert_eq!(recv_n(&mut b, 100), frames);
    assert_eq!(b.counters().packets_received, 7);
    assert_eq!(b.counters().seq_gaps, 0);
}

#[test]
fn malformed_and_foreign_datagrams_dropped_and_counted() {
    // The peer is a raw socket, so it can send anything.
    let raw = UdpSocket::bind(any_local()).unwrap();
    let mut t = CannelloniUdp::bind(any_local(), raw.local_addr().unwrap()).unwrap();
    let to = t.local_addr().unwrap();
    let good = {
        let mut b = Vec::new();
        encode_packet(0, &[CanFrame::new(0x123, &[0x11, 0x22]).unwrap()], &mut b).unwrap();
        b
    };
    raw.send_to(&[0xFF, 0x00, 0x00], to).unwrap(); // too short
    raw.send_to(&[3, 0, 0, 0, 0], to).unwrap(); // bad version
    raw.send_to(&good[..good.len() - 1], to).unwrap(); // truncated
    raw.send_to(&good, to).unwrap();
    let stranger = UdpSocket::bind(any_local()).unwrap();
    stranger.send_to(&good, to).unwrap();
    let got = recv_n(&mut t, 1);
    assert_eq!(got, [CanFrame::new(0x123, &[0x11, 0x22]).unwrap()]);
    // Let the stranger's datagram arrive too, then drain.
    let deadline = Instant::now() + Duration::from_secs(1);
    while t.counters().foreign == 0 && Instant::now() < deadline {
        assert_eq!(t.recv_timeout(Duration::from_millis(10)).unwrap(), None);
    }
    let c = t.counters();
    assert_eq!((c.malformed, c.foreign, c.frames_received, c.packets_received), (3, 1, 1, 4));
    assert!(t.last_error().is_some());
}

#[test]
fn sequence_gaps_are_counted_not_enforced() {
    let raw = UdpSocket::bind(any_local()).unwrap();
    let mut t = CannelloniUdp::bind(any_local(), raw.local_addr().unwrap()).unwrap();
    let to = t.local_addr().unwrap();
    let f = CanFrame::new(0x1, &[1]).unwrap();
    let mut b = Vec::new();
    for seq in [0u8, 1, 5, 6] {
        encode_packet(seq, &[f], &mut b).unwrap();
        raw.send_to(&b, to).unwrap();
    }
    assert_eq!(recv_n(&mut t, 4).len(), 4);
    assert_eq!(t.counters().seq_gaps, 3);
}

#[test]
fn recv_timeout_returns_none_in_time() {
    let (_a, mut b) = pair();
    let t0 = Instant::now();
    assert_eq!(b.recv_timeout(Duration::from_millis(30)).unwrap(), None);
    let waited = t0.elapsed();
    assert!(waited >= Duration::from_millis(25) && waited < Duration::from_millis(500), "{waited:?}");
    assert_eq!(b.try_recv().unwrap(), None);
}

#[test]
fn a_flood_of_foreign_datagrams_cannot_hold_a_receive() {
    let (mut a, mut b) = pair();
    let stranger = UdpSocket::bind(any_local()).unwrap();
    let to = a.local_addr().unwrap();
    // Far more than one call reads, then one real frame behind them.
    // (Three calls' worth: more could overflow the socket's receive buffer and drop datagrams.)
    let flood = 3 * cohort_io::can::cannelloni_udp::MAX_DATAGRAMS_PER_RECV;
    for _ in 0..flood {
        stranger.send_to(&[0xde, 0xad, 0xbe, 0xef], to).unwrap();
    }
    let frame = CanFrame::new(0x181, &[1, 2, 3]).unwrap();
    b.send(&frame).unwrap();
    b.flush().unwrap();
    // Each call returns after a bounded number of datagrams, with nothing for the caller.
    assert_eq!(a.try_recv().unwrap(), None);
    assert_eq!(a.counters().foreign as usize, cohort_io::can::cannelloni_udp::MAX_DATAGRAMS_PER_RECV);
    // Later calls work through the rest, and the real frame arrives, unharmed.
    let mut got = None;
    for _ in 0..10 {
        if let Some(f) = a.try_recv().unwrap() {
            got = Some(f);
            break;
        }
    }
    assert_eq!(got, Some(frame));
    assert_eq!(a.counters().foreign as usize, flood);
}
