//! Counts per unit: unit conversion, the tolerant netftapi2.xml reader, READCALINFO bytes, and
//! both endpoints fetched from the simulated sensor on loopback.

use cohort_io::netft::calibration::{fetch_calinfo, fetch_netftapi2, parse_netftapi2, readcalinfo_request, xml_tag, CALINFO_REPLY_LEN};
use cohort_io::netft::{
    calinfo_reply, netftapi2_xml, CalInfo, CalibrationError, CalibrationSource, CountsPerUnit, ForceUnit, SimConfig, SimNetFt, TorqueUnit,
};
use std::io::{Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener};
use std::time::Duration;

const TIMEOUT: Duration = Duration::from_millis(500);

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

#[test]
fn counts_to_si() {
    let c = CountsPerUnit::si(1_000_000.0, 1_000_000.0).unwrap();
    assert_eq!(c.to_si([1_000_000, -2_500_000, 0, 1, -1, 3_000_000]), [1.0, -2.5, 0.0, 1e-6, -1e-6, 3.0]);
    // The thesis's sensor: 80 counts per force unit, 160 per torque unit.
    let c = CountsPerUnit::si(80.0, 160.0).unwrap();
    assert_eq!(c.to_si([80, 160, -40, 160, 320, -80]), [1.0, 2.0, -0.5, 1.0, 2.0, -0.5]);
    // Non-SI units are converted.
    let c = CountsPerUnit::new(1000.0, 1000.0, ForceUnit::Lbf, TorqueUnit::LbfInch).unwrap();
    let w = c.to_si([1000, 0, 0, 1000, 0, 0]);
    assert!(close(w[0], 4.448_221_615_260_5) && close(w[3], 0.112_984_829_027_616_7), "{w:?}");
    let c = CountsPerUnit::new(1.0, 1.0, ForceUnit::Kilonewton, TorqueUnit::NewtonMillimetre).unwrap();
    assert_eq!(c.to_si([2, 0, 0, 2, 0, 0]), [2000.0, 0.0, 0.0, 0.002, 0.0, 0.0]);
    // Back to counts (the simulator's direction), rounded and saturated.
    let c = CountsPerUnit::si(1_000_000.0, 1_000_000.0).unwrap();
    assert_eq!(c.to_counts([1.0, -0.25, 1e9, -1e9, f64::NAN, 0.0000004]), [1_000_000, -250_000, i32::MAX, i32::MIN, 0, 0]);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(CountsPerUnit::si(bad, 1.0).is_err() && CountsPerUnit::si(1.0, bad).is_err());
    }
}

#[test]
fn unit_codes_and_strings() {
    for u in ForceUnit::ALL {
        assert_eq!(ForceUnit::from_code(u.code()), Some(u));
        assert_eq!(ForceUnit::parse(u.symbol()), Some(u));
    }
    for u in TorqueUnit::ALL {
        assert_eq!(TorqueUnit::from_code(u.code()), Some(u));
        assert_eq!(TorqueUnit::parse(u.symbol()), Some(u));
    }
    assert_eq!(ForceUnit::from_code(2), Some(ForceUnit::Newton));
    assert_eq!(TorqueUnit::from_code(3), Some(TorqueUnit::NewtonMetre));
    for s in ["Nm", "N-m", "N·m", "n m", "N.m", "NM"] {
        assert_eq!(TorqueUnit::parse(s), Some(TorqueUnit::NewtonMetre), "{s}");
    }
    assert_eq!(TorqueUnit::parse("in-lb"), Some(TorqueUnit::LbfInch));
    assert_eq!(TorqueUnit::parse("Nmm"), Some(TorqueUnit::NewtonMillimetre));
    assert_eq!(ForceUnit::parse(" lbf "), Some(ForceUnit::Lbf));
    assert_eq!(ForceUnit::parse("furlong"), None);
    assert_eq!(ForceUnit::from_code(0), None);
    assert_eq!(TorqueUnit::from_code(7), None);
}

#[test]
fn tag_extractor_is_tolerant_and_exact() {
    let doc = "<netft>\n <cfgcpfx>9</cfgcpfx>\n <CFGCPF attr=\"1\" > 1000000 </ CFGCPF >\r\n<cfgcpt>2e6</cfgcpt>\
               <empty/><open>1<other></other></netft>";
    assert_eq!(xml_tag(doc, "cfgcpf"), Some("1000000"));
    assert_eq!(xml_tag(doc, "cfgcpfx"), Some("9"));
    assert_eq!(xml_tag(doc, "cfgcpt"), Some("2e6"));
    assert_eq!(xml_tag(doc, "empty"), None);
    assert_eq!(xml_tag(doc, "open"), None);
    assert_eq!(xml_tag(doc, "missing"), None);
    assert_eq!(xml_tag("<a>é</a>", "a"), Some("é"));
    assert_eq!(xml_tag("<a>", "a"), None);
}

#[test]
fn netftapi2_fields() {
    let doc = "<?xml version=\"1.0\"?><netft><setserial>FT1</setserial><cfgcpf>1000000</cfgcpf>\
               <cfgcpt>1000</cfgcpt><scfgfu>lbf</scfgfu><scfgtu>lbf-in</scfgtu><comrdtrate>7000</comrdtrate></netft>";
    let c = parse_netftapi2(doc).unwrap();
    assert_eq!((c.counts_per_force(), c.counts_per_torque()), (1_000_000.0, 1000.0));
    assert_eq!((c.force_unit(), c.torque_unit()), (ForceUnit::Lbf, TorqueUnit::LbfInch));
    // Unit strings absent: numeric codes.
    let c = parse_netftapi2("<cfgcpf>80</cfgcpf><cfgcpt>160</cfgcpt><cfgfu>2</cfgfu><cfgtu>3</cfgtu>").unwrap();
    assert_eq!((c.force_unit(), c.torque_unit()), (ForceUnit::Newton, TorqueUnit::NewtonMetre));
    // Errors name the field.
    let err = |d: &str| parse_netftapi2(d).unwrap_err();
    assert!(matches!(err("<cfgcpt>1</cfgcpt>"), CalibrationError::MissingField("cfgcpf")));
    assert!(matches!(err("<cfgcpf>x</cfgcpf>"), CalibrationError::BadNumber { field: "cfgcpf", .. }));
    assert!(matches!(
        err("<cfgcpf>1</cfgcpf><cfgcpt>1</cfgcpt><scfgfu>stone</scfgfu><scfgtu>Nm</scfgtu>"),
        CalibrationError::UnknownUnit { field: "scfgfu", .. }
    ));
    assert!(matches!(err("<cfgcpf>1</cfgcpf><cfgcpt>1</cfgcpt><scfgfu>N</scfgfu>"), CalibrationError::MissingField("scfgtu")));
    assert!(matches!(err("<cfgcpf>0</cfgcpf><cfgcpt>1</cfgcpt><scfgfu>N</scfgfu><scfgtu>Nm</scfgtu>"), CalibrationError::Invalid(_)));
}

#[test]
fn readcalinfo_bytes() {
    let req = readcalinfo_request();
    assert_eq!(req.len(), 20);
    assert_eq!(req[0], 1);
    assert!(req[1..].iter().all(|b| *b == 0));
    let info = CalInfo {
        force_units: 2,
        torque_units: 3,
        counts_per_force: 1_000_000,
        counts_per_torque: 0x0102_0304,
        scale_factors: [1, 2, 3, 4, 5, 0xabcd],
    };
    let b = info.encode();
    assert_eq!(b.len(), CALINFO_REPLY_LEN);
    assert_eq!(b, [0x12, 0x34, 2, 3, 0x00, 0x0f, 0x42, 0x40, 1, 2, 3, 4, 0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0xab, 0xcd]);
    assert_eq!(CalInfo::decode(&b).unwrap(), info);
    let c = info.counts_per_unit().unwrap();
    assert_eq!((c.force_unit(), c.torque_unit()), (ForceUnit::Newton, TorqueUnit::NewtonMetre));
    assert!(matches!(CalInfo::decode(&b[..23]), Err(CalibrationError::WrongLength(23))));
    let mut bad = b;
    bad[0] = 0;
    assert!(matches!(CalInfo::decode(&bad), Err(CalibrationError::BadHeader(0x0034))));
    let unknown = CalInfo { force_units: 9, ..info };
    assert!(matches!(unknown.counts_per_unit(), Err(CalibrationError::UnknownUnit { field: "force_units", .. })));
    let zero = CalInfo { counts_per_force: 0, ..info };
    assert!(matches!(zero.counts_per_unit(), Err(CalibrationError::Invalid(_))));
}

#[test]
fn simulator_documents_parse_back() {
    let cal = CountsPerUnit::new(1000.0, 10.0, ForceUnit::Kilonewton, TorqueUnit::NewtonMillimetre).unwrap();
    assert_eq!(parse_netftapi2(&netftapi2_xml(&cal, 1000, 4)).unwrap(), cal);
    assert_eq!(calinfo_reply(&cal).counts_per_unit().unwrap(), cal);
}

#[test]
fn fetch_both_endpoints_from_the_simulator() {
    let cal = CountsPerUnit::new(1_000_000.0, 500_000.0, ForceUnit::Newton, TorqueUnit::NewtonMetre).unwrap();
    let sim = SimNetFt::start(SimConfig::loopback(cal)).unwrap();
    let http = sim.http_addr().unwrap();
    let tcp = sim.calinfo_addr().unwrap();
    assert!(http.ip().is_loopback() && tcp.ip().is_loopback());
    assert_eq!(fetch_netftapi2(http, TIMEOUT).unwrap(), cal);
    let info = fetch_calinfo(tcp, TIMEOUT).unwrap();
    assert_eq!((info.counts_per_force, info.counts_per_torque), (1_000_000, 500_000));
    assert_eq!(CalibrationSource::Tcp(tcp).resolve(TIMEOUT).unwrap(), cal);
    assert_eq!(CalibrationSource::Http(http).resolve(TIMEOUT).unwrap(), cal);
    assert_eq!(CalibrationSource::Configured(cal).resolve(TIMEOUT).unwrap(), cal);
    let s = sim.stats();
    assert_eq!((s.http_requests, s.calinfo_requests), (2, 2));
}

#[test]
fn http_errors_and_silent_servers_are_bounded() {
    // A server that answers 404.
    let l = TcpListener::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    let addr = l.local_addr().unwrap();
    let t = std::thread::spawn(move || {
        let (mut s, _) = l.accept().unwrap();
        let mut b = [0u8; 512];
        let _ = s.read(&mut b);
        let _ = s.write_all(b"HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\n\r\n");
    });
    assert!(matches!(fetch_netftapi2(addr, TIMEOUT), Err(CalibrationError::Http(404))));
    t.join().unwrap();
    // A server that accepts and never answers: a timeout, not a hang.
    let l = TcpListener::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
    let addr = l.local_addr().unwrap();
    let begin = std::time::Instant::now();
    let r = fetch_calinfo(addr, Duration::from_millis(100));
    assert!(matches!(r, Err(CalibrationError::Io(_))), "{r:?}");
    let r = fetch_netftapi2(addr, Duration::from_millis(100));
    assert!(matches!(r, Err(CalibrationError::Io(_))), "{r:?}");
    assert!(begin.elapsed() < Duration::from_secs(1));
    drop(l);
    // Nothing listening: connection refused.
    let r = fetch_calinfo(SocketAddr::from((Ipv4Addr::LOCALHOST, addr.port())), TIMEOUT);
    assert!(matches!(r, Err(CalibrationError::Io(_))), "{r:?}");
}
