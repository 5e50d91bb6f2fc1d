//! The simulated sensor's calibration endpoints: a minimal HTTP/1.0 server answering
//! `GET /netftapi2.xml` (any query string), and the TCP command interface answering
//! READCALINFO (20-byte request, byte 0 = 1) with the 24-byte reply. One thread polls both
//! non-blocking listeners and serves one connection at a time, each bounded by a timeout.

use super::calibration::{CalInfo, CALINFO_REQUEST_LEN, READCALINFO};
use super::sim::Shared;
use super::units::CountsPerUnit;
use std::io::{self, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::thread;
use std::time::Duration;

const IO_TIMEOUT: Duration = Duration::from_millis(500);
const MAX_REQUEST: usize = 8192;

/// The scale factors reported by READCALINFO (for the 16-bit TCP values; unused by RDT).
const SCALE_FACTORS: [u16; 6] = [1; 6];

/// The `netftapi2.xml` document the simulator serves.
pub fn netftapi2_xml(cal: &CountsPerUnit, rate_hz: u32, buffered_records: u32) -> String {
    format!(
        "<?xml version=\"1.0\" encoding=\"utf-8\"?>\r\n<netft>\r\n<prodname>Cohort simulated Net F/T</prodname>\r\n\
         <setserial>SIM-0001</setserial>\r\n<cfgcpf>{}</cfgcpf>\r\n<cfgcpt>{}</cfgcpt>\r\n\
         <scfgfu>{}</scfgfu>\r\n<scfgtu>{}</scfgtu>\r\n<cfgfu>{}</cfgfu>\r\n<cfgtu>{}</cfgtu>\r\n\
         <comrdte>Enabled</comrdte>\r\n<comrdtrate>{}</comrdtrate>\r\n<comrdtbsiz>{}</comrdtbsiz>\r\n</netft>\r\n",
        cal.counts_per_force(),
        cal.counts_per_torque(),
        cal.force_unit().symbol(),
        cal.torque_unit().symbol(),
        cal.force_unit().code(),
        cal.torque_unit().code(),
        rate_hz,
        buffered_records,
    )
}

/// The READCALINFO reply the simulator sends (counts rounded to whole numbers, as on the wire).
pub fn calinfo_reply(cal: &CountsPerUnit) -> CalInfo {
    CalInfo {
        force_units: cal.force_unit().code(),
        torque_units: cal.torque_unit().code(),
        counts_per_force: cal.counts_per_force().round() as u32,
        counts_per_torque: cal.counts_per_torque().round() as u32,
        scale_factors: SCALE_FACTORS,
    }
}

pub(super) fn serve(
    http: Option<TcpListener>,
    calinfo: Option<TcpListener>,
    shared: Arc<Shared>,
    cal: CountsPerUnit,
    rate_hz: u32,
    buffered_records: u32,
) {
    let xml = netftapi2_xml(&cal, rate_hz, buffered_records);
    let reply = calinfo_reply(&cal).encode();
    while !shared.stop.load(Ordering::Relaxed) {
        let mut busy = false;
        if let Some(Ok((s, _))) = http.as_ref().map(TcpListener::accept) {
            busy = true;
            shared.lock().stats.http_requests += 1;
            let _ = serve_http(s, &xml);
        }
        if let Some(Ok((s, _))) = calinfo.as_ref().map(TcpListener::accept) {
            busy = true;
            shared.lock().stats.calinfo_requests += 1;
            let _ = serve_calinfo(s, &reply);
        }
        if !busy {
            thread::sleep(Duration::from_millis(2));
        }
    }
}

fn prepare(s: &TcpStream) -> io::Result<()> {
    // Accepted sockets may inherit the listener's non-blocking mode on some platforms.
    s.set_nonblocking(false)?;
    s.set_read_timeout(Some(IO_TIMEOUT))?;
    s.set_write_timeout(Some(IO_TIMEOUT))
}

fn serve_http(mut s: TcpStream, xml: &str) -> io::Result<()> {
    prepare(&s)?;
    let mut req = Vec::new();
    let mut chunk = [0u8; 1024];
    while !req.windows(4).any(|w| w == b"\r\n\r\n") && req.len() < MAX_REQUEST {
        let n = s.read(&mut chunk)?;
        if n == 0 {
            break;
        }
        req.extend_from_slice(&chunk[..n]);
    }
    let text = String::from_utf8_lossy(&req);
    let mut words = text.lines().next().unwrap_or("").split_whitespace();
    let (method, target) = (words.next().unwrap_or(""), words.next().unwrap_or(""));
    let path = target.split('?').next().unwrap_or("");
    let response = if method == "GET" && path == "/netftapi2.xml" {
        format!("HTTP/1.0 200 OK\r\nContent-Type: text/xml\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{xml}", xml.len())
    } else {
        "HTTP/1.0 404 Not Found\r\nContent-Length: 0\r\nConnection: close\r\n\r\n".to_string()
    };
    s.write_all(response.as_bytes())?;
    s.flush()
}

fn serve_calinfo(mut s: TcpStream, reply: &[u8]) -> io::Result<()> {
    prepare(&s)?;
    let mut req = [0u8; CALINFO_REQUEST_LEN];
    s.read_exact(&mut req)?;
    if req[0] == READCALINFO {
        s.write_all(reply)?;
    }
    s.flush()
}
