//! `cohort device …`: simulated devices as processes of their own, speaking the exact device
//! protocols, for testing an IO set-up (ours in hardware mode, or anyone's client) on a
//! machine without the hardware. Each runs until Ctrl-C or `--duration`, then prints what it
//! did as JSON.

use clap::{Args, Subcommand};
use cohort_io::cia402::SimDriveConfig;
use cohort_io::hil::{DriveCommand, DriveHost};
use cohort_io::netft::{CountsPerUnit, Faults, Silence, SimConfig, SimNetFt};
use std::net::SocketAddr;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Subcommand)]
pub enum DeviceCommand {
    /// A simulated ATI Net F/T: RDT on UDP, netftapi2.xml over HTTP, READCALINFO over TCP.
    Netft(NetFtArgs),
    /// Simulated CiA 402 drives on a cannelloni (CAN-over-UDP) socket, each turning an inertia.
    Drives(DrivesArgs),
}

#[derive(Args)]
pub struct NetFtArgs {
    /// RDT address (a real sensor: port 49152).
    #[arg(long, default_value = "127.0.0.1:49152")]
    pub bind: SocketAddr,
    /// Web server address serving /netftapi2.xml (omit: none).
    #[arg(long)]
    pub http: Option<SocketAddr>,
    /// READCALINFO address (a real sensor: port 49151; omit: none).
    #[arg(long)]
    pub calinfo: Option<SocketAddr>,
    /// Records per second, 1–7000.
    #[arg(long, default_value_t = 1000)]
    pub rate: u32,
    /// Records per datagram in buffered mode.
    #[arg(long, default_value_t = 4)]
    pub buffered: u32,
    #[arg(long, default_value_t = 1e6, allow_negative_numbers = true)]
    pub counts_per_force: f64,
    #[arg(long, default_value_t = 1e6, allow_negative_numbers = true)]
    pub counts_per_torque: f64,
    /// The wrench measured: Fx,Fy,Fz (N),Tx,Ty,Tz (N·m).
    #[arg(long, value_delimiter = ',', default_value = "0,0,0,0,0,0", allow_hyphen_values = true)]
    pub wrench: Vec<f64>,
    /// Random datagram loss probability.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub loss: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Drop / reorder / duplicate every n-th datagram, or follow it with a malformed one (0: off).
    #[arg(long, default_value_t = 0)]
    pub drop_every: u64,
    #[arg(long, default_value_t = 0)]
    pub reorder_every: u64,
    #[arg(long, default_value_t = 0)]
    pub duplicate_every: u64,
    #[arg(long, default_value_t = 0)]
    pub malformed_every: u64,
    /// Status word ORed into every record (e.g. 0x80020000: saturation), hexadecimal.
    #[arg(long, value_parser = parse_hex, default_value = "0")]
    pub status: u32,
    /// Go silent after this many datagrams, for `--silence-ms`.
    #[arg(long)]
    pub silence_after: Option<u64>,
    #[arg(long, default_value_t = 100)]
    pub silence_ms: u64,
    /// Ignore the first n start requests (a lost start).
    #[arg(long, default_value_t = 0)]
    pub ignore_starts: u64,
    /// Stop after this many seconds (default: until Ctrl-C or SIGTERM).
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
}

#[derive(Args)]
pub struct DrivesArgs {
    /// The drives' cannelloni socket.
    #[arg(long)]
    pub bind: SocketAddr,
    /// The master's cannelloni socket.
    #[arg(long)]
    pub peer: SocketAddr,
    /// Node ids, one drive each.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub nodes: Vec<u8>,
    /// Rated torque (0x6076), N·m.
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    pub rated_torque: f64,
    #[arg(long, default_value_t = 1 << 20)]
    pub counts_per_rev: u32,
    /// Each motor turns this inertia (kg·m²) against this viscous friction (N·m·s/rad).
    #[arg(long, default_value_t = 0.05, allow_negative_numbers = true)]
    pub inertia: f64,
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub damping: f64,
    /// At this time (s), drive number `--fault-drive` (0-based) faults (EMCY 0x2310).
    #[arg(long, allow_negative_numbers = true)]
    pub fault_at: Option<f64>,
    #[arg(long, default_value_t = 0)]
    pub fault_drive: usize,
    /// At this time (s), every drive stops its heartbeat.
    #[arg(long, allow_negative_numbers = true)]
    pub heartbeat_off_at: Option<f64>,
    /// Stop after this many seconds (default: until Ctrl-C or SIGTERM).
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
}

fn parse_hex(s: &str) -> Result<u32, String> {
    let t = s.trim_start_matches("0x").trim_start_matches("0X");
    u32::from_str_radix(t, 16).map_err(|e| format!("{s:?}: {e}"))
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

fn install_stop() {
    // SAFETY: the handler only stores to an atomic (async-signal-safe).
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

fn done(begin: Instant, duration: Option<f64>) -> bool {
    STOP.load(Ordering::Relaxed) || duration.is_some_and(|d| begin.elapsed().as_secs_f64() >= d)
}

pub fn run(cmd: DeviceCommand) -> ExitCode {
    install_stop();
    let r = match cmd {
        DeviceCommand::Netft(a) => netft(&a),
        DeviceCommand::Drives(a) => drives(&a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cohort device: {e}");
            ExitCode::from(2)
        }
    }
}

/// A time flag: seconds, finite and at least 0 (at most a day: a simulated device is a test).
fn check_seconds(flag: &str, v: Option<f64>) -> Result<(), String> {
    match v {
        Some(v) if !(0.0..=86_400.0).contains(&v) => Err(format!("{flag} must be from 0 to 86400 s, got {v}")),
        _ => Ok(()),
    }
}

fn netft(a: &NetFtArgs) -> Result<(), String> {
    if !(0.0..=1.0).contains(&a.loss) {
        return Err(format!("--loss is a probability, 0 to 1, got {}", a.loss));
    }
    if a.silence_ms > 86_400_000 {
        return Err(format!("--silence-ms must be at most 86400000 (a day), got {}", a.silence_ms));
    }
    check_seconds("--duration", a.duration)?;
    if !(1..=7000).contains(&a.rate) {
        return Err(format!("--rate must be from 1 to 7000 Hz (the sensor's range), got {}", a.rate));
    }
    if !(1..=255).contains(&a.buffered) {
        return Err(format!("--buffered must be from 1 to 255 records a datagram, got {}", a.buffered));
    }
    let calibration = CountsPerUnit::si(a.counts_per_force, a.counts_per_torque).map_err(|e| format!("counts: {e}"))?;
    let mut c = SimConfig::loopback(calibration);
    c.rdt_bind = a.bind;
    c.http_bind = a.http;
    c.calinfo_bind = a.calinfo;
    c.rate_hz = a.rate;
    c.buffered_records = a.buffered;
    c.faults = Faults {
        loss_rate: a.loss,
        seed: a.seed,
        drop_every: a.drop_every,
        reorder_every: a.reorder_every,
        duplicate_every: a.duplicate_every,
        malformed_every: a.malformed_every,
        status: a.status,
        silence: a.silence_after.map(|n| Silence { after_datagrams: n, duration: Duration::from_millis(a.silence_ms) }),
        ignore_starts: a.ignore_starts,
    };
    let sim = SimNetFt::start(c).map_err(|e| format!("{}: {e}", a.bind))?;
    let w: [f64; 6] = a.wrench.as_slice().try_into().map_err(|_| format!("--wrench needs 6 values, got {}", a.wrench.len()))?;
    sim.set_force(w);
    eprintln!(
        "simulated Net F/T: RDT on {}{}{}",
        sim.rdt_addr(),
        sim.http_addr().map(|h| format!(", web on {h}")).unwrap_or_default(),
        sim.calinfo_addr().map(|h| format!(", READCALINFO on {h}")).unwrap_or_default()
    );
    let begin = Instant::now();
    while !done(begin, a.duration) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let s = sim.stats();
    let v = serde_json::json!({
        "device": "netft", "requests": s.requests, "bad_requests": s.bad_requests, "starts": s.starts, "stops": s.stops,
        "biases": s.biases, "datagrams_sent": s.datagrams_sent, "records_sent": s.records_sent, "dropped": s.dropped,
        "reordered": s.reordered, "duplicated": s.duplicated, "malformed": s.malformed, "http_requests": s.http_requests,
        "calinfo_requests": s.calinfo_requests, "owner": s.owner.map(|o| o.to_string()),
    });
    println!("{v}");
    Ok(())
}

fn drives(a: &DrivesArgs) -> Result<(), String> {
    check_seconds("--duration", a.duration)?;
    check_seconds("--fault-at", a.fault_at)?;
    check_seconds("--heartbeat-off-at", a.heartbeat_off_at)?;
    if !(a.inertia <= 1e5 && a.damping <= 1e9) {
        return Err(format!("--inertia must be at most 1e5 kg·m² and --damping at most 1e9, got {} and {}", a.inertia, a.damping));
    }
    let valid = a.inertia > 0.0 && a.damping >= 0.0 && a.rated_torque > 0.0 && a.rated_torque <= 1e6 && a.counts_per_rev > 0;
    if !valid {
        return Err("--inertia, --rated-torque (≤ 1e6) and --counts-per-rev must be positive, --damping not negative".into());
    }
    for (k, &n) in a.nodes.iter().enumerate() {
        if !(1..=127).contains(&n) || a.nodes[..k].contains(&n) {
            return Err(format!("--nodes: node ids are distinct, 1..=127; got {:?}", a.nodes));
        }
    }
    if a.nodes.is_empty() || a.fault_drive >= a.nodes.len() {
        return Err(format!("--fault-drive {} names no drive of {:?}", a.fault_drive, a.nodes));
    }
    let cfgs: Vec<SimDriveConfig> = a
        .nodes
        .iter()
        .map(|&n| SimDriveConfig {
            rated_torque_mnm: (a.rated_torque * 1e3).round() as u32,
            counts_per_rev: a.counts_per_rev,
            ..SimDriveConfig::new(n)
        })
        .collect();
    let host = DriveHost::start(&cfgs, a.bind, a.peer).map_err(|e| format!("{}: {e}", a.bind))?;
    eprintln!("simulated CiA 402 drives {:?} on {} (master at {})", a.nodes, host.local_addr(), a.peer);
    // Each motor turns an inertia against viscous friction, integrated every millisecond.
    let mut state = vec![(0.0f64, 0.0f64); cfgs.len()];
    let begin = Instant::now();
    let mut last = begin;
    let (mut faulted, mut silenced) = (false, false);
    while !done(begin, a.duration) {
        std::thread::sleep(Duration::from_millis(1));
        let now = Instant::now();
        let dt = (now - last).as_secs_f64().min(0.01);
        last = now;
        let t = (now - begin).as_secs_f64();
        if !faulted && a.fault_at.is_some_and(|f| t >= f) {
            faulted = true;
            host.command(DriveCommand::Fault { index: a.fault_drive, code: 0x2310 });
        }
        if !silenced && a.heartbeat_off_at.is_some_and(|f| t >= f) {
            silenced = true;
            for index in 0..cfgs.len() {
                host.command(DriveCommand::Heartbeat { index, on: false });
            }
        }
        for (i, (p, v)) in state.iter_mut().enumerate() {
            let Some(io) = host.io(i) else { continue };
            let acc = (io.torque_nm() - a.damping * *v) / a.inertia;
            *v += acc * dt;
            *p += *v * dt;
            io.set_joint(*p, *v);
        }
    }
    let positions: Vec<f64> = state.iter().map(|s| s.0).collect();
    let enabled: Vec<bool> = (0..cfgs.len()).map(|i| host.io(i).is_some_and(|io| io.enabled())).collect();
    let torques: Vec<f64> = (0..cfgs.len()).map(|i| host.io(i).map_or(0.0, |io| io.torque_nm())).collect();
    let report = host.stop().ok_or("the drives' thread failed")?;
    let drives: Vec<serde_json::Value> = report
        .drives
        .iter()
        .map(|c| serde_json::json!({"syncs": c.syncs, "rpdos_applied": c.rpdos_applied, "tpdos_sent": c.tpdos_sent, "heartbeats_sent": c.heartbeats_sent, "emcys_sent": c.emcys_sent, "sdo_requests": c.sdo_requests, "malformed": c.malformed}))
        .collect();
    println!(
        "{}",
        serde_json::json!({"device": "drives", "drives": drives, "positions_rad": positions, "enabled": enabled, "torque_nm": torques, "can_malformed": report.link.malformed, "can_frames_received": report.link.frames_received, "wire": crate::roles::devices::wire_json(&report.wire)})
    );
    Ok(())
}
