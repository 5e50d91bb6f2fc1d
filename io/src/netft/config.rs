//! Client configuration: where the sensor is, which stream to ask for, and the timing that
//! decides retries and health. [`NetFtConfig::new`] gives the defaults.

use super::health::DEFAULT_SILENCE_TIMEOUT;
use super::rdt::Command;
use super::units::CountsPerUnit;
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr};
use std::time::Duration;

/// Default interval between start requests while no data flows.
pub const DEFAULT_START_RETRY: Duration = Duration::from_millis(20);
/// Default bound on datagrams read by one poll.
pub const DEFAULT_MAX_DATAGRAMS_PER_POLL: usize = 4096;

/// Which start command to send.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StreamMode {
    /// 0x0002: one record per datagram.
    Realtime,
    /// 0x0003: several records per datagram.
    Buffered,
    /// 0x0004: multi-unit synchronised.
    MultiUnit,
}

impl StreamMode {
    pub const fn command(self) -> Command {
        match self {
            StreamMode::Realtime => Command::StartRealtime,
            StreamMode::Buffered => Command::StartBuffered,
            StreamMode::MultiUnit => Command::StartMultiUnit,
        }
    }
}

/// Client configuration. [`NetFtConfig::new`] gives the defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetFtConfig {
    /// The sensor's RDT address (port 49152 on a real sensor). Only datagrams from exactly this
    /// address and port are accepted.
    pub sensor: SocketAddr,
    /// Local address to bind. Default: loopback for a loopback sensor, otherwise the unspecified
    /// address of the sensor's family, port 0 (ephemeral).
    pub bind: SocketAddr,
    pub mode: StreamMode,
    /// Records per start request; 0 = stream until stopped.
    pub sample_count: u32,
    pub calibration: CountsPerUnit,
    /// Silence after which [`NetFtClient::health`](super::client::NetFtClient::health) reports
    /// a fault (default 5 ms; suits rates ≥ 200 Hz, a slower stream needs more).
    pub silence_timeout: Duration,
    /// While no record has arrived since the last start, the start is re-sent every
    /// `start_retry` (default 20 ms).
    pub start_retry: Duration,
    /// Also re-send the start when data stopped after it had flowed (a rebooted sensor, or
    /// another host took the stream): once silent for `max(silence_timeout, start_retry)`,
    /// then every `start_retry` (default true). Never for a finite `sample_count`. Two clients
    /// with this set and one sensor take the stream from each other: one owner per sensor.
    pub restart_on_silence: bool,
    /// Bound on datagrams one poll reads (the rest wait for the next poll).
    pub max_datagrams_per_poll: usize,
    /// Socket receive buffer (SO_RCVBUF) in bytes; `None`: the system default (about 280
    /// records on Linux, 40 ms at 7 kHz). Larger rides out longer stalls of the consumer
    /// without kernel drops (which show as `lost`); the poll still keeps only the newest.
    pub recv_buffer_bytes: Option<usize>,
}

impl NetFtConfig {
    pub fn new(sensor: SocketAddr, calibration: CountsPerUnit) -> NetFtConfig {
        let bind = match sensor {
            SocketAddr::V4(a) if a.ip().is_loopback() => SocketAddr::from((Ipv4Addr::LOCALHOST, 0)),
            SocketAddr::V4(_) => SocketAddr::from((Ipv4Addr::UNSPECIFIED, 0)),
            SocketAddr::V6(a) if a.ip().is_loopback() => SocketAddr::from((Ipv6Addr::LOCALHOST, 0)),
            SocketAddr::V6(_) => SocketAddr::from((Ipv6Addr::UNSPECIFIED, 0)),
        };
        NetFtConfig {
            sensor,
            bind,
            mode: StreamMode::Realtime,
            sample_count: 0,
            calibration,
            silence_timeout: DEFAULT_SILENCE_TIMEOUT,
            start_retry: DEFAULT_START_RETRY,
            restart_on_silence: true,
            max_datagrams_per_poll: DEFAULT_MAX_DATAGRAMS_PER_POLL,
            recv_buffer_bytes: None,
        }
    }
}
