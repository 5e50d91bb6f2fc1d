//! The master and simulated drives over cannelloni UDP on 127.0.0.1 (two sockets), in lock
//! step with 1 ms virtual periods: no frame lost in hundreds of periods, and the run is
//! identical, period by period, to the same scenario on the in-process bus.

use cohort_io::can::{CanFrame, CanTransport, CannelloniUdp};
use cohort_io::cia402::link::{exchange, LinkBuffers};
use cohort_io::cia402::{Master, MasterConfig, SimBus, SimDrive, SimDriveConfig};
use std::net::SocketAddr;
use std::time::{Duration, Instant};

const PERIOD: Duration = Duration::from_millis(1);
const PERIODS: usize = 400;
const NODES: [u8; 3] = [1, 2, 3];

/// Torque command for drive `i` at period `k` (0 during start-up, then a slow sine).
fn command(i: usize, k: usize) -> f64 {
    if k < 60 {
        0.0
    } else {
        0.8 * ((k as f64) * 0.05 + i as f64).sin()
    }
}

/// Joint position fed to drive `i` at period `k`.
fn joint(i: usize, k: usize) -> (f64, f64) {
    let t = k as f64 * 1e-3;
    ((t * 3.0 + i as f64).sin(), 3.0 * (t * 3.0 + i as f64).cos())
}

/// What is compared between the two runs, per period.
#[derive(Debug, PartialEq)]
struct Sample {
    applied: Vec<i16>,
    positions: Vec<i32>,
    controlwords: Vec<u16>,
    all_enabled: bool,
}

fn sample(master: &Master, drives: &[SimDrive]) -> Sample {
    Sample {
        applied: drives.iter().map(|d| d.io().torque_permille()).collect(),
        positions: master.nodes().map(|n| n.feedback.position_counts).collect(),
        controlwords: master.nodes().map(|n| n.last_controlword).collect(),
        all_enabled: master.all_enabled(),
    }
}

fn drives() -> Vec<SimDrive> {
    NODES.iter().map(|&n| SimDrive::new(SimDriveConfig::new(n))).collect()
}

fn in_process() -> Vec<Sample> {
    let mut bus = SimBus::new(Master::new(MasterConfig::new(&NODES)).unwrap(), drives(), PERIOD);
    let mut out = Vec::new();
    for k in 0..PERIODS {
        for (i, d) in bus.drives.iter().enumerate() {
            let (p, v) = joint(i, k);
            d.io().set_joint(p, v);
        }
        for i in 0..NODES.len() {
            bus.master.set_torque(i, command(i, k));
        }
        bus.period();
        out.push(sample(&bus.master, &bus.drives));
    }
    out
}

/// Block until `t` has a datagram waiting (the peer flushed exactly one this period).
fn await_datagram(t: &CannelloniUdp) {
    assert!(t.wait_readable(Duration::from_secs(1)).unwrap(), "datagram lost or late");
}

#[test]
fn master_and_drives_over_cannelloni_udp_lose_no_frame() {
    let wall = Instant::now();
    let reference = in_process();

    let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let mut master_link = CannelloniUdp::bind(any, any).unwrap();
    let mut drive_link = CannelloniUdp::bind(any, master_link.local_addr().unwrap()).unwrap();
    master_link.set_peer(drive_link.local_addr().unwrap());

    let mut master = Master::new(MasterConfig::new(&NODES)).unwrap();
    let mut drives = drives();
    let (mut mbufs, mut dbufs) = (LinkBuffers::default(), LinkBuffers::default());
    let mut frames_each_way = (0u64, 0u64);
    for (k, want) in reference.iter().enumerate() {
        let now = PERIOD * k as u32;
        for (i, d) in drives.iter().enumerate() {
            let (p, v) = joint(i, k);
            d.io().set_joint(p, v);
        }
        for i in 0..NODES.len() {
            master.set_torque(i, command(i, k));
        }
        // Master side: what the drives sent last period, then SYNC + RPDOs out.
        if drive_link.counters().frames_sent > master_link.counters().frames_received {
            await_datagram(&master_link);
        }
        exchange(&mut master_link, now, &mut mbufs, |now, rx, tx| master.step_into(now, rx, tx)).unwrap();
        assert_eq!(master_link.counters().frames_received, drive_link.counters().frames_sent, "period {k}");
        // Drive side: the master's frames of this period, every drive sees all of them.
        if master_link.counters().frames_sent > drive_link.counters().frames_received {
            await_datagram(&drive_link);
        }
        exchange(&mut drive_link, now, &mut dbufs, |now, rx: &[CanFrame], tx| {
            for d in drives.iter_mut() {
                d.step_into(now, rx, tx);
            }
        })
        .unwrap();
        assert_eq!(drive_link.counters().frames_received, master_link.counters().frames_sent, "period {k}");
        frames_each_way = (master_link.counters().frames_sent, drive_link.counters().frames_sent);
        assert_eq!(&sample(&master, &drives), want, "period {k} differs from the in-process run");
    }
    // The drives' frames of the last period are still on the wire: collect them too.
    let mut tail = 0;
    if drive_link.counters().frames_sent > master_link.counters().frames_received {
        await_datagram(&master_link);
        while master_link.try_recv().unwrap().is_some() {
            tail += 1;
        }
    }
    assert!(tail > 0);
    let (m, d) = (master_link.counters(), drive_link.counters());
    println!(
        "{PERIODS} periods over UDP in {:?}: master → drives {} frames in {} datagrams, drives → master {} frames in {} datagrams",
        wall.elapsed(),
        m.frames_sent,
        m.packets_sent,
        d.frames_sent,
        d.packets_sent
    );
    assert_eq!((m.frames_sent, d.frames_sent), frames_each_way);
    for c in [m, d] {
        assert_eq!((c.malformed, c.foreign, c.seq_gaps, c.send_errors, c.recv_errors, c.dropped), (0, 0, 0, 0, 0, 0));
    }
    assert_eq!(m.frames_sent, d.frames_received);
    assert_eq!(d.frames_sent, m.frames_received);
    assert!(master.all_enabled());
    assert!(master.counters().syncs_sent > 300);
    // Torque reached the drives with one period of delay (compare with the command).
    let last = PERIODS - 1;
    for (i, dr) in drives.iter().enumerate() {
        let want = (command(i, last - 1) / 2.5e-3).round() as i16;
        assert_eq!(dr.io().torque_permille(), want);
    }
    assert!(wall.elapsed() < Duration::from_secs(2));
}
