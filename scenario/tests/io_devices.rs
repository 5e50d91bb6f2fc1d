//! `[agents.io]` for WMMs: the kind's defaults (four drives), shared buses and what robots on
//! one must agree on, the pose input, and the keys refused for robots they do not fit — each
//! refusal naming its field and line.

use cohort_scenario::{IoMode, Scenario};
use std::path::PathBuf;

fn s5() -> String {
    std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/s05_two_wmm_bar.toml")).unwrap()
}

/// S5 with `first` under agent 0's `[agents.io]` and `second` under agent 1's.
fn s5_with(first: &str, second: &str) -> String {
    let s = s5();
    let s = s.replacen("internal_force = 1.0\n\n[[agents]]", &format!("internal_force = 1.0\n{first}\n\n[[agents]]"), 1);
    s.replacen("[criteria]", &format!("{second}\n\n[criteria]"), 1)
}

fn refusal(text: &str) -> (String, Option<usize>, String) {
    let e = Scenario::parse(text, "s.toml").expect_err("refused");
    (e.field.clone().unwrap_or_default(), e.line, e.to_string())
}

#[test]
fn a_wmm_without_an_io_table_gets_four_drives_that_reach_its_limits() {
    let s = Scenario::parse(&s5(), "s5.toml").unwrap();
    let plan = s.io_plan(IoMode::Hil);
    for spec in plan.iter().map(|p| p.as_ref().expect("every WMM has devices under --io hil")) {
        assert_eq!(spec.drives.node_ids(), &[1, 2, 3, 4]);
        // ±40 N·m (S5's limits) from simulated 20 N·m drives; real drives: their rating.
        assert_eq!((spec.drives.torque_limit(false), spec.drives.torque_limit(true)), (2000, 1000));
        assert!(spec.netft.is_some());
    }
    assert_eq!(s.io_buses(IoMode::Hil), vec![vec![0], vec![1]], "a bus each");
    assert!(s.io_plan(IoMode::Off).iter().all(Option::is_none));
    // A drives table that names none of them takes the same defaults.
    let s = Scenario::parse(&s5_with("[agents.io.drives]\nheartbeat_ms = 5", "[agents.io]\nstartup_timeout = 2.0"), "s.toml").unwrap();
    for spec in s.io_plan(IoMode::Hil).iter().flatten() {
        assert_eq!((spec.drives.node_ids(), spec.drives.torque_limit(false)), (&[1u8, 2, 3, 4][..], 2000));
    }
}

#[test]
fn robots_naming_one_bus_share_it_and_must_agree_on_it() {
    let on = |nodes: &str, extra: &str| format!("[agents.io.drives]\nbus = \"base\"\nnodes = {nodes}\n{extra}");
    let s = Scenario::parse(&s5_with(&on("[1, 2, 3, 4]", ""), &on("[5, 6, 7, 8]", "")), "s.toml").unwrap();
    assert_eq!(s.io_buses(IoMode::Hil), vec![vec![0, 1]]);
    let text = s5_with(&on("[1, 2, 3, 4]", ""), &on("[5, 6, 7, 8]", "heartbeat_ms = 5"));
    let (field, line, msg) = refusal(&text.replace("[plant]", "[io]\nmode = \"hil\"\n\n[plant]"));
    assert_eq!(field, "agents[1].io.drives.heartbeat_ms", "{msg}");
    assert!(line.is_some() && msg.contains("must agree"), "{msg}");
    let text = s5_with(&on("[1, 2, 3, 4]", ""), &on("[5, 6, 3, 8]", ""));
    let (field, _, msg) = refusal(&text.replace("[plant]", "[io]\nmode = \"hil\"\n\n[plant]"));
    assert_eq!(field, "agents[1].io.drives.nodes[2]", "{msg}");
    assert!(msg.contains("agent 0's too"), "{msg}");
    let (field, _, msg) = refusal(&s5_with("[agents.io.drives]\nbus = \"two words\"", ""));
    assert_eq!(field, "agents[0].io.drives.bus", "{msg}");
    // A file whose mode is off is checked as `--io hil` would run it.
    let (field, _, msg) = refusal(&s5_with(&on("[1, 2, 3, 4]", ""), &on("[4, 5, 6, 7]", "")));
    assert_eq!(field, "agents[1].io.drives.nodes[0]", "{msg}");
}

#[test]
fn in_hardware_mode_robots_on_one_interface_are_on_one_bus() {
    let can0 = |nodes: &str| {
        format!("[agents.io.drives]\ntransport = \"socketcan\"\ninterface = \"can0\"\nnodes = {nodes}\n[agents.io.netft]\naddress = \"192.168.1.1:49152\"")
    };
    let text = s5_with(&can0("[1, 2, 3, 4]"), &can0("[5, 6, 7, 8]")).replace("[plant]", "[io]\nmode = \"hardware\"\n\n[plant]");
    let s = Scenario::parse(&text, "s.toml").unwrap();
    assert_eq!(s.io_buses(IoMode::Hardware), vec![vec![0, 1]]);
    // The same node ids on one interface would be two drives answering as one: refused.
    let hw = |t: String| t.replace("[plant]", "[io]\nmode = \"hardware\"\n\n[plant]");
    let (field, _, msg) = refusal(&hw(s5_with(&can0("[1, 2, 3, 4]"), &can0("[1, 2, 3, 4]"))));
    assert_eq!(field, "agents[1].io.drives.nodes[0]", "{msg}");
    assert!(msg.contains("on the same interface can0"), "{msg}");
    // Two bus names on one wire would be two masters on it: refused, whatever the names say.
    let named =
        |name: &str, nodes: &str| can0(nodes).replacen("interface = \"can0\"", &format!("interface = \"can0\"\nbus = \"{name}\""), 1);
    let (field, _, msg) = refusal(&hw(s5_with(&named("a", "[1, 2, 3, 4]"), &named("b", "[5, 6, 7, 8]"))));
    assert_eq!(field, "agents[1].io.drives.bus", "{msg}");
    assert!(msg.contains("one wire is one bus"), "{msg}");
    // One name on two wires: refused too.
    let other = named("a", "[5, 6, 7, 8]").replace("can0", "can1");
    let (field, _, msg) = refusal(&hw(s5_with(&named("a", "[1, 2, 3, 4]"), &other)));
    assert_eq!(field, "agents[1].io.drives.bus", "{msg}");
    // Over cannelloni the gateway is the wire: one gateway from two local sockets would be
    // two masters; one local socket for two gateways cannot be.
    let gw = |local: &str, remote: &str, nodes: &str| {
        format!("[agents.io.drives]\nlocal = \"{local}\"\nremote = \"{remote}\"\nnodes = {nodes}\n[agents.io.netft]\naddress = \"192.168.1.1:49152\"")
    };
    let (field, _, msg) = refusal(&hw(s5_with(
        &gw("10.0.0.1:20000", "10.0.0.9:20000", "[1, 2, 3, 4]"),
        &gw("10.0.0.1:20001", "10.0.0.9:20000", "[5, 6, 7, 8]"),
    )));
    assert_eq!(field, "agents[1].io.drives.local", "{msg}");
    assert!(msg.contains("robots on gateway 10.0.0.9:20000 must agree"), "{msg}");
    let (field, _, msg) = refusal(&hw(s5_with(
        &gw("10.0.0.1:20000", "10.0.0.9:20000", "[1, 2, 3, 4]"),
        &gw("10.0.0.1:20000", "10.0.0.8:20000", "[5, 6, 7, 8]"),
    )));
    assert_eq!(field, "agents[1].io.drives.local", "{msg}");
    assert!(msg.contains("one socket is one master"), "{msg}");
    let (field, _, msg) = refusal(&hw(s5_with(
        &can0("[1, 2, 3, 4]"),
        &can0("[5, 6, 7, 8]").replace("[agents.io.drives]", "[agents.io.drives]\nheartbeat_ms = 5"),
    )));
    assert_eq!(field, "agents[1].io.drives.heartbeat_ms", "{msg}");
    assert!(msg.contains("robots on interface can0 must agree"), "{msg}");
    // A name and no name on one wire: one bus.
    let s = Scenario::parse(&hw(s5_with(&named("a", "[1, 2, 3, 4]"), &can0("[5, 6, 7, 8]"))), "s.toml").unwrap();
    assert_eq!(s.io_buses(IoMode::Hardware), vec![vec![0, 1]]);
}

#[test]
fn a_pose_input_is_for_a_wmm_and_its_keys_are_checked() {
    let s = Scenario::parse(&s5_with("[agents.io.pose]\nrate = 120.0\ntimeout = 0.05", ""), "s.toml").unwrap();
    let p = s.io_plan(IoMode::Hil)[0].as_ref().unwrap().pose.clone().expect("a pose input");
    assert_eq!((p.rate(), p.timeout, p.silence_at), (120.0, 0.05, None));
    for (keys, field) in [
        ("rate = 0.0", "agents[0].io.pose.rate"),
        ("rate = 1e9", "agents[0].io.pose.rate"),
        ("timeout = -1.0", "agents[0].io.pose.timeout"),
        ("address = \"not an address\"", "agents[0].io.pose.address"),
        ("silence_at = -2.0", "agents[0].io.pose.silence_at"),
    ] {
        let (got, line, msg) = refusal(&s5_with(&format!("[agents.io.pose]\n{keys}"), ""));
        assert_eq!(got, field, "{keys}: {msg}");
        assert!(line.is_some(), "{keys}: {msg}");
    }
    // Hardware mode needs the address to listen on.
    let hw = s5_with(
        "[agents.io.drives]\nlocal = \"127.0.0.1:20000\"\nremote = \"127.0.0.1:20001\"\n[agents.io.pose]\nrate = 100.0",
        "[agents.io.drives]\nlocal = \"127.0.0.1:20002\"\nremote = \"127.0.0.1:20003\"",
    )
    .replace("[plant]", "[io]\nmode = \"hardware\"\n\n[plant]");
    assert_eq!(refusal(&hw).0, "agents[0].io.pose.address");
}

#[test]
fn devices_on_a_unicycle_and_a_pose_input_on_an_arm_are_refused() {
    let uni = std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/s01_unicycle_circle.toml")).unwrap();
    let with_io = uni.replacen("[criteria]", "[agents.io]\nanswer_timeout = 0.001\n\n[criteria]", 1);
    assert_ne!(with_io, uni);
    let (field, _, msg) = refusal(&with_io);
    assert!(field.ends_with(".io") && msg.contains("unicycle"), "{field}: {msg}");
    let arm = std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/s12_force_control_hil.toml")).unwrap();
    let (field, _, msg) = refusal(&arm.replacen("[agents.io.netft]", "[agents.io.pose]\nrate = 100.0\n\n[agents.io.netft]", 1));
    assert_eq!(field, "agents[0].io.pose", "{msg}");
}
