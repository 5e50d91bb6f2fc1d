//! Simulated CiA 402 drives on a thread of their own, answering a cannelloni UDP socket: each
//! datagram from the master is handled when it arrives (SDO answers, SYNC → TPDOs and the
//! buffered torque applied), and the heartbeat runs on the thread's clock, as on a real bus.
//! Every frame from the master is timed by the kernel on arrival and fed to a
//! [`WireMonitor`] (the master's SYNC and heartbeat gaps, start to end); a bounded log of
//! those frames can be kept for tests that check the wire frame by frame.

use crate::can::{CanFrame, CanTransport, CannelloniUdp, TransportCounters};
use crate::cia402::link::{exchange_observed, LinkBuffers};
use crate::cia402::sim_drive::SimDriveCounters;
use crate::cia402::{DriveIo, Malformed, SimDrive, SimDriveConfig};
use crate::cia402::{WireMonitor, WireReport};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// COB-ID of SYNC.
const SYNC_COB_ID: u16 = 0x080;

/// Fault injection and control, applied by the drives' thread at the next SYNC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriveCommand {
    /// Drive `index` faults with this EMCY code.
    Fault { index: usize, code: u16 },
    /// Drive `index` stops (false) or resumes its heartbeat.
    Heartbeat { index: usize, on: bool },
    /// Drive `index` sends nothing at all (a pulled cable) or talks again.
    Silent { index: usize, silent: bool },
    /// Drive `index` sends one malformed frame.
    Malformed { index: usize, kind: Malformed },
}

/// What the thread hands back when it stops.
#[derive(Debug, Clone)]
pub struct HostReport {
    pub drives: Vec<SimDriveCounters>,
    pub link: TransportCounters,
    /// The master's contract on the wire, as the drives received it.
    pub wire: WireReport,
    /// Frames from the master with their kernel arrival time (ns), the first `log` of them
    /// (see [`DriveHost::start_logged`]); the fault injections' SYNC positions in it.
    pub log: Vec<(u64, CanFrame)>,
    pub injected_at: Vec<usize>,
}

/// Drives serving one cannelloni socket from their own thread. Dropping it stops the thread.
pub struct DriveHost {
    ios: Vec<DriveIo>,
    local: SocketAddr,
    commands: Sender<DriveCommand>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<HostReport>>,
}

impl DriveHost {
    /// Binds `local` (port 0: ephemeral), talks to `peer` (the master), starts the drives.
    pub fn start(drives: &[SimDriveConfig], local: SocketAddr, peer: SocketAddr) -> std::io::Result<DriveHost> {
        Self::start_logged(drives, local, peer, 0)
    }

    /// [`start`](Self::start), keeping the first `log` frames from the master.
    pub fn start_logged(drives: &[SimDriveConfig], local: SocketAddr, peer: SocketAddr, log: usize) -> std::io::Result<DriveHost> {
        let mut link = CannelloniUdp::bind(local, peer)?;
        link.enable_kernel_timestamps()?;
        let mut wire = WireMonitor::new(&drives.iter().map(|d| d.node_id).collect::<Vec<_>>());
        let local = link.local_addr()?;
        let mut sims: Vec<SimDrive> = drives.iter().map(|c| SimDrive::new(*c)).collect();
        let ios = sims.iter().map(SimDrive::io).collect();
        let (commands, rx) = channel::<DriveCommand>();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new().name("sim-drives".into()).spawn(move || {
            let epoch = Instant::now();
            let mut bufs = LinkBuffers::default();
            let mut frames: Vec<(u64, CanFrame)> = Vec::with_capacity(log);
            let mut injected_at = Vec::new();
            while !flag.load(Ordering::Relaxed) {
                // Heartbeats need a step at least every millisecond even on a quiet bus.
                let _ = link.wait_readable(Duration::from_millis(1));
                let now = epoch.elapsed();
                // Every frame timed by the kernel, into the wire monitor and the log.
                let observe = |link: &CannelloniUdp, f: &CanFrame| {
                    let t = link.last_rx_kernel_ns();
                    wire.on_frame(t, f);
                    if frames.len() < log {
                        frames.push((t.unwrap_or(0), *f));
                    }
                };
                let mut injected = Vec::new();
                let received = exchange_observed(&mut link, now, &mut bufs, observe, |now, frames, tx| {
                    // Injections take effect at a SYNC, just before the drives see it: a fault
                    // queued ahead of SYNC k acts at SYNC k, and its EMCY goes out with the
                    // answers to SYNC k, in every run (reproducible lock-step).
                    if let Some(k) = frames.iter().position(|f| f.std_id() == Some(SYNC_COB_ID)) {
                        while let Ok(c) = rx.try_recv() {
                            apply(&mut sims, c);
                            injected.push(k);
                        }
                    }
                    for d in sims.iter_mut() {
                        d.step_into(now, frames, tx);
                    }
                });
                // Where in the log the SYNC of each injection is.
                let batch_start = frames.len().saturating_sub(received.unwrap_or(0));
                injected_at.extend(injected.into_iter().map(|k| batch_start + k));
            }
            let now_ns = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
            HostReport {
                drives: sims.iter().map(SimDrive::counters).collect(),
                link: link.counters(),
                wire: wire.report(now_ns),
                log: frames,
                injected_at,
            }
        })?;
        Ok(DriveHost { ios, local, commands, stop, thread: Some(thread) })
    }

    /// The drives' socket (where the master sends).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Drive `index`'s joint-state / torque handle.
    pub fn io(&self, index: usize) -> Option<&DriveIo> {
        self.ios.get(index)
    }

    pub fn len(&self) -> usize {
        self.ios.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ios.is_empty()
    }

    /// Queue a fault injection for the drives' thread.
    pub fn command(&self, c: DriveCommand) {
        let _ = self.commands.send(c);
    }

    /// Stops the thread; the drives' and the socket's counters.
    pub fn stop(mut self) -> Option<HostReport> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().and_then(|t| t.join().ok())
    }
}

fn apply(sims: &mut [SimDrive], c: DriveCommand) {
    let index = match c {
        DriveCommand::Fault { index, .. }
        | DriveCommand::Heartbeat { index, .. }
        | DriveCommand::Silent { index, .. }
        | DriveCommand::Malformed { index, .. } => index,
    };
    let Some(d) = sims.get_mut(index) else { return };
    match c {
        DriveCommand::Fault { code, .. } => d.inject_fault(code),
        DriveCommand::Heartbeat { on, .. } => d.set_heartbeat_enabled(on),
        DriveCommand::Silent { silent, .. } => d.set_silent(silent),
        DriveCommand::Malformed { kind, .. } => d.inject_malformed(kind),
    }
}

impl Drop for DriveHost {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
