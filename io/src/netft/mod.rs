//! ATI Net F/T force/torque sensor over Raw Data Transfer (RDT, UDP port 49152), after
//! docs/protocols.md, Net F/T, and thesis §7.3.
//!
//! - [`rdt`]: request / record byte layouts, status word, wrap-safe sequence arithmetic.
//! - [`sequence`]: per-stream lost / duplicate / out-of-order accounting.
//! - [`units`], [`calibration`]: counts per unit (web `netftapi2.xml`, TCP READCALINFO, or
//!   configured) and conversion to N and N·m.
//! - [`health`]: `Ok` / `Warning` / `Fault(reason)` from the newest record and a silence
//!   timeout, decided at a `now` passed in.
//! - [`client`] (+ [`config`]): the non-blocking UDP client.
//! - [`sim`] (+ `sim_stream`, `sim_tcp`): a simulated sensor with fault injection, for tests and
//!   hardware-free runs.
//!
//! The usual driver mistakes (docs/protocols.md, Net F/T client) are avoided by construction:
//! no receive blocks (the socket is non-blocking); sequence gaps use `(seq − last) as i32`;
//! every poll drains the socket and keeps the newest record; a start is re-sent until data
//! flows; the socket is unconnected, so an ICMP "port unreachable" cannot fail a receive (and
//! any receive error is only counted).

pub mod calibration;
pub mod client;
pub mod config;
pub mod health;
pub mod rdt;
pub mod sequence;
pub mod sim;
mod sim_stream;
mod sim_tcp;
pub mod units;

pub use calibration::{CalInfo, CalibrationError, CalibrationSource};
pub use client::{Counters, NetFtClient, NetFtConfig, Reading, StreamMode};
pub use health::{FaultReason, Health, HealthMonitor};
pub use rdt::{Command, Record, RecordError, Request, RequestError, Status};
pub use sequence::{SeqEvent, SequenceTracker};
pub use sim::{Faults, Silence, SimClock, SimConfig, SimNetFt, SimStats};
pub use sim_tcp::{calinfo_reply, netftapi2_xml};
pub use units::{CountsPerUnit, ForceUnit, TorqueUnit};

/// Fuzz entry point (`cargo fuzz`): parses `data` as an RDT datagram and as a request, runs the
/// records through status classification and sequence accounting, and checks that decoding
/// and encoding round-trip. Never panics, for any input.
pub fn fuzz_parse_record(data: &[u8]) {
    let _ = Record::decode(data);
    if let Ok(req) = Request::decode(data) {
        debug_assert_eq!(&req.encode()[..], data);
    }
    if let Ok(records) = rdt::decode_datagram(data) {
        let mut tracker = SequenceTracker::new();
        for (record, bytes) in records.zip(data.chunks_exact(rdt::RECORD_LEN)) {
            debug_assert_eq!(&record.encode()[..], bytes);
            let _ = record.status_class().is_fault();
            let _ = tracker.observe(record.rdt_sequence);
        }
    }
}

/// Fuzz entry point for the calibration parsers (XML tag extraction, `netftapi2.xml`, the
/// READCALINFO reply). Never panics, for any input.
pub fn fuzz_parse_calibration(data: &[u8]) {
    if let Ok(info) = CalInfo::decode(data) {
        let _ = info.counts_per_unit();
    }
    let text = String::from_utf8_lossy(data);
    let _ = calibration::parse_netftapi2(&text);
    let _ = calibration::xml_tag(&text, "cfgcpf");
}
