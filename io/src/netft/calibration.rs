//! Counts per unit, read from the sensor at start-up (docs/protocols.md, Calibration: never
//! hard-coded): from the web server's `GET /netftapi2.xml` (`cfgcpf`, `cfgcpt`, `scfgfu`,
//! `scfgtu`), from the TCP interface on port 49151 (READCALINFO), or given in configuration.
//!
//! The XML is read with a tiny tolerant tag extractor (no XML crate): the fields are flat
//! leaf elements with numeric or short text content. Every network operation is bounded by a
//! timeout.

use super::rdt::HEADER;
use super::units::{CountsPerUnit, ForceUnit, InvalidCounts, TorqueUnit};
use std::fmt;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

/// TCP port of the sensor's command interface.
pub const CALINFO_PORT: u16 = 49151;
/// TCP port of the sensor's web server (`/netftapi2.xml`).
pub const HTTP_PORT: u16 = 80;
/// Length of a TCP command (READCALINFO is byte 0 = 1, the rest zero).
pub const CALINFO_REQUEST_LEN: usize = 20;
/// Length of the READCALINFO reply.
pub const CALINFO_REPLY_LEN: usize = 24;
/// READCALINFO command byte.
pub const READCALINFO: u8 = 1;
/// Largest HTTP response read from the sensor's web server.
pub const MAX_HTTP_RESPONSE: usize = 256 * 1024;

/// Why no calibration was obtained.
#[derive(Debug)]
pub enum CalibrationError {
    Io(io::Error),
    /// The web server answered with this HTTP status (or a malformed status line: 0).
    Http(u16),
    /// A required XML field is absent or empty.
    MissingField(&'static str),
    /// A field's text is not a number.
    BadNumber {
        field: &'static str,
        text: String,
    },
    /// A unit string or code we do not know; the sensor's values cannot be converted.
    UnknownUnit {
        field: &'static str,
        text: String,
    },
    /// The READCALINFO reply does not start with 0x1234.
    BadHeader(u16),
    /// The READCALINFO reply has the wrong length.
    WrongLength(usize),
    Invalid(InvalidCounts),
}

impl fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CalibrationError::Io(e) => write!(f, "calibration: {e}"),
            CalibrationError::Http(code) => write!(f, "calibration: HTTP status {code}"),
            CalibrationError::MissingField(n) => write!(f, "calibration: field <{n}> missing"),
            CalibrationError::BadNumber { field, text } => {
                write!(f, "calibration: <{field}> = {text:?} is not a number")
            }
            CalibrationError::UnknownUnit { field, text } => {
                write!(f, "calibration: unknown unit <{field}> = {text:?}")
            }
            CalibrationError::BadHeader(h) => write!(f, "READCALINFO reply header 0x{h:04x}, not 0x1234"),
            CalibrationError::WrongLength(n) => {
                write!(f, "READCALINFO reply is {n} bytes, not {CALINFO_REPLY_LEN}")
            }
            CalibrationError::Invalid(e) => write!(f, "calibration: {e}"),
        }
    }
}

impl std::error::Error for CalibrationError {}

impl From<io::Error> for CalibrationError {
    fn from(e: io::Error) -> Self {
        CalibrationError::Io(e)
    }
}

impl From<InvalidCounts> for CalibrationError {
    fn from(e: InvalidCounts) -> Self {
        CalibrationError::Invalid(e)
    }
}

/// The text content of the first `<tag …>…</tag>` in `doc`, trimmed. Tolerant: attributes,
/// whitespace inside the tags and any letter case are accepted; `<tagx>` does not match `tag`.
/// `None` if absent, self-closing or unterminated. Entities are not decoded (unit strings and
/// numbers have none).
pub fn xml_tag<'a>(doc: &'a str, tag: &str) -> Option<&'a str> {
    let bytes = doc.as_bytes();
    let name = tag.as_bytes();
    let mut from = 0;
    while let Some(rel) = doc.get(from..)?.find('<') {
        let open = from + rel;
        from = open + 1;
        let after = open + 1 + name.len();
        let is_name = bytes.get(open + 1..after).is_some_and(|s| s.eq_ignore_ascii_case(name));
        let boundary = matches!(bytes.get(after), Some(b'>' | b' ' | b'\t' | b'\r' | b'\n' | b'/'));
        if !(is_name && boundary) {
            continue;
        }
        let gt = after + doc.get(after..)?.find('>')?;
        if bytes[gt - 1] == b'/' {
            return None; // <tag/>: empty
        }
        let content_start = gt + 1;
        // The closing tag: "</" name ">", case-insensitive, spaces tolerated around the name.
        let mut search = content_start;
        while let Some(rel) = doc.get(search..)?.find("</") {
            let close = search + rel;
            search = close + 2;
            let mut at = close + 2;
            while bytes.get(at).is_some_and(u8::is_ascii_whitespace) {
                at += 1;
            }
            let end = at + name.len();
            if bytes.get(at..end).is_some_and(|s| s.eq_ignore_ascii_case(name)) {
                let rest = doc.get(end..)?.trim_start();
                if rest.starts_with('>') {
                    return doc.get(content_start..close).map(str::trim);
                }
            }
        }
        return None;
    }
    None
}

fn number(doc: &str, field: &'static str) -> Result<f64, CalibrationError> {
    let text = xml_tag(doc, field).filter(|t| !t.is_empty()).ok_or(CalibrationError::MissingField(field))?;
    text.parse::<f64>().map_err(|_| CalibrationError::BadNumber { field, text: text.to_string() })
}

/// Counts per unit from the text of `netftapi2.xml`: `cfgcpf`, `cfgcpt` and the unit strings
/// `scfgfu`, `scfgtu`; where a unit string is absent, the numeric codes `cfgfu`, `cfgtu` (same
/// codes as READCALINFO) are used instead.
pub fn parse_netftapi2(doc: &str) -> Result<CountsPerUnit, CalibrationError> {
    let cpf = number(doc, "cfgcpf")?;
    let cpt = number(doc, "cfgcpt")?;
    let fu = unit(doc, "scfgfu", "cfgfu", ForceUnit::parse, ForceUnit::from_code)?;
    let tu = unit(doc, "scfgtu", "cfgtu", TorqueUnit::parse, TorqueUnit::from_code)?;
    Ok(CountsPerUnit::new(cpf, cpt, fu, tu)?)
}

fn unit<U>(
    doc: &str,
    text_field: &'static str,
    code_field: &'static str,
    parse: fn(&str) -> Option<U>,
    from_code: fn(u8) -> Option<U>,
) -> Result<U, CalibrationError> {
    if let Some(text) = xml_tag(doc, text_field).filter(|t| !t.is_empty()) {
        return parse(text).ok_or(CalibrationError::UnknownUnit { field: text_field, text: text.to_string() });
    }
    let text = xml_tag(doc, code_field).filter(|t| !t.is_empty()).ok_or(CalibrationError::MissingField(text_field))?;
    text.parse::<u8>().ok().and_then(from_code).ok_or(CalibrationError::UnknownUnit { field: code_field, text: text.to_string() })
}

/// The READCALINFO request: 20 bytes, byte 0 = 1.
pub fn readcalinfo_request() -> [u8; CALINFO_REQUEST_LEN] {
    let mut b = [0u8; CALINFO_REQUEST_LEN];
    b[0] = READCALINFO;
    b
}

/// The READCALINFO reply: `u16 0x1234, u8 force_units, u8 torque_units, u32 counts_per_force,
/// u32 counts_per_torque, u16 scale_factors[6]`, big-endian.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CalInfo {
    pub force_units: u8,
    pub torque_units: u8,
    pub counts_per_force: u32,
    pub counts_per_torque: u32,
    /// Scale factors of the 16-bit TCP READFT values; unused by RDT.
    pub scale_factors: [u16; 6],
}

impl CalInfo {
    pub fn encode(&self) -> [u8; CALINFO_REPLY_LEN] {
        let mut b = [0u8; CALINFO_REPLY_LEN];
        b[0..2].copy_from_slice(&HEADER.to_be_bytes());
        b[2] = self.force_units;
        b[3] = self.torque_units;
        b[4..8].copy_from_slice(&self.counts_per_force.to_be_bytes());
        b[8..12].copy_from_slice(&self.counts_per_torque.to_be_bytes());
        for (i, s) in self.scale_factors.iter().enumerate() {
            b[12 + 2 * i..14 + 2 * i].copy_from_slice(&s.to_be_bytes());
        }
        b
    }

    pub fn decode(data: &[u8]) -> Result<CalInfo, CalibrationError> {
        if data.len() != CALINFO_REPLY_LEN {
            return Err(CalibrationError::WrongLength(data.len()));
        }
        let header = u16::from_be_bytes([data[0], data[1]]);
        if header != HEADER {
            return Err(CalibrationError::BadHeader(header));
        }
        let u32_at = |i: usize| u32::from_be_bytes([data[i], data[i + 1], data[i + 2], data[i + 3]]);
        let mut scale_factors = [0u16; 6];
        for (i, s) in scale_factors.iter_mut().enumerate() {
            *s = u16::from_be_bytes([data[12 + 2 * i], data[13 + 2 * i]]);
        }
        Ok(CalInfo {
            force_units: data[2],
            torque_units: data[3],
            counts_per_force: u32_at(4),
            counts_per_torque: u32_at(8),
            scale_factors,
        })
    }

    /// The counts per unit this reply describes (units must be known codes, counts > 0).
    pub fn counts_per_unit(&self) -> Result<CountsPerUnit, CalibrationError> {
        let fu = ForceUnit::from_code(self.force_units)
            .ok_or(CalibrationError::UnknownUnit { field: "force_units", text: self.force_units.to_string() })?;
        let tu = TorqueUnit::from_code(self.torque_units)
            .ok_or(CalibrationError::UnknownUnit { field: "torque_units", text: self.torque_units.to_string() })?;
        Ok(CountsPerUnit::new(f64::from(self.counts_per_force), f64::from(self.counts_per_torque), fu, tu)?)
    }
}

fn connect(addr: SocketAddr, timeout: Duration) -> io::Result<TcpStream> {
    let stream = TcpStream::connect_timeout(&addr, timeout)?;
    stream.set_read_timeout(Some(timeout))?;
    stream.set_write_timeout(Some(timeout))?;
    Ok(stream)
}

/// Asks the TCP interface (`addr`, normally port 49151) with READCALINFO. Each step (connect,
/// write, read) is bounded by `timeout`.
pub fn fetch_calinfo(addr: SocketAddr, timeout: Duration) -> Result<CalInfo, CalibrationError> {
    let mut stream = connect(addr, timeout)?;
    stream.write_all(&readcalinfo_request())?;
    let mut reply = [0u8; CALINFO_REPLY_LEN];
    stream.read_exact(&mut reply)?;
    CalInfo::decode(&reply)
}

/// `GET /netftapi2.xml` from the web server at `addr` (normally port 80) and parses it. HTTP/1.0
/// so the body comes unchunked and the server closes the connection; the whole exchange is
/// bounded by `timeout` and [`MAX_HTTP_RESPONSE`].
pub fn fetch_netftapi2(addr: SocketAddr, timeout: Duration) -> Result<CountsPerUnit, CalibrationError> {
    let deadline = Instant::now() + timeout;
    let mut stream = connect(addr, timeout)?;
    let request = format!("GET /netftapi2.xml HTTP/1.0\r\nHost: {}\r\nConnection: close\r\n\r\n", addr.ip());
    stream.write_all(request.as_bytes())?;
    let mut response = Vec::new();
    let mut chunk = [0u8; 4096];
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(io::Error::new(io::ErrorKind::TimedOut, "netftapi2.xml: response too slow").into());
        }
        stream.set_read_timeout(Some(left))?;
        match stream.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => response.extend_from_slice(&chunk[..n]),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e.into()),
        }
        if response.len() > MAX_HTTP_RESPONSE {
            return Err(io::Error::new(io::ErrorKind::InvalidData, "netftapi2.xml: response too large").into());
        }
    }
    let text = String::from_utf8_lossy(&response);
    let status = text.lines().next().and_then(|l| l.split_whitespace().nth(1)).and_then(|c| c.parse::<u16>().ok()).unwrap_or(0);
    if status != 200 {
        return Err(CalibrationError::Http(status));
    }
    let body = text.find("\r\n\r\n").map_or(&text[..], |i| &text[i + 4..]);
    parse_netftapi2(body)
}

/// Where counts per unit come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CalibrationSource {
    /// Given in configuration.
    Configured(CountsPerUnit),
    /// The web server (address of port 80): `GET /netftapi2.xml`.
    Http(SocketAddr),
    /// The TCP interface (address of port 49151): READCALINFO.
    Tcp(SocketAddr),
}

impl CalibrationSource {
    /// Where the calibration is asked for, as an error names it.
    pub fn endpoint(&self) -> String {
        match self {
            CalibrationSource::Configured(_) => "the configuration".into(),
            CalibrationSource::Http(addr) => format!("http://{addr}/netftapi2.xml"),
            CalibrationSource::Tcp(addr) => format!("READCALINFO at tcp {addr}"),
        }
    }

    /// Obtain the counts per unit; network sources are bounded by `timeout`.
    pub fn resolve(&self, timeout: Duration) -> Result<CountsPerUnit, CalibrationError> {
        match *self {
            CalibrationSource::Configured(c) => Ok(c),
            CalibrationSource::Http(addr) => fetch_netftapi2(addr, timeout),
            CalibrationSource::Tcp(addr) => fetch_calinfo(addr, timeout)?.counts_per_unit(),
        }
    }
}
