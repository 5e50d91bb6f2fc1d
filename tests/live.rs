//! The live view end to end: a real-time launch with `--live` serves its record over the
//! Foxglove WebSocket protocol while it runs; a WebSocket client (tungstenite's) connects with
//! the protocol's subprotocol, subscribes, and decodes the messages with the advertised schemas.

mod common;

use common::{bin, json, scenario, tmp};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::http::HeaderValue;
use tungstenite::Message;

/// `float64`s a message of `ty` holds, from a ros2msg definition (its `MSG:` sections).
fn float64s(schema: &str, ty: Option<&str>) -> usize {
    let section = match ty {
        None => schema.split("\n=").next().unwrap_or(""),
        Some(t) => schema.split(&format!("MSG: {t}\n")).nth(1).and_then(|s| s.split("\n=").next()).unwrap_or_else(|| panic!("no MSG: {t}")),
    };
    section
        .lines()
        .filter_map(|l| l.split('#').next()?.split_whitespace().next())
        .map(|t| match t {
            "float64" => 1,
            t if t.starts_with("float64[") => t[8..t.len() - 1].parse().unwrap(),
            t if t.starts_with("cohort_msgs/") => float64s(schema, Some(t)),
            t => panic!("unexpected field type {t}"),
        })
        .sum()
}

#[test]
fn a_websocket_client_subscribes_to_a_running_launch_and_decodes_it() {
    let dir = tmp("live", "client");
    let run = dir.join("run");
    let mut child = Command::new(bin())
        .args(["launch", &scenario("s05_two_wmm_bar.toml"), "--duration", "8", "--record", run.to_str().unwrap(), "--live", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let (tx, rx) = mpsc::channel();
    let stdout = child.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let url = loop {
        let line = rx.recv_timeout(Duration::from_secs(60)).expect("the launch printed no live URL");
        if let Some(rest) = line.strip_prefix("live: ") {
            break rest.split_whitespace().next().unwrap().to_string();
        }
    };
    assert!(url.starts_with("ws://127.0.0.1:"), "{url}");
    let mut request = url.as_str().into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", HeaderValue::from_static("foxglove.websocket.v1"));
    let stream = std::net::TcpStream::connect(url.trim_start_matches("ws://")).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    let (mut ws, response) = tungstenite::client(request, stream).expect("handshake");
    assert_eq!(response.headers()["sec-websocket-protocol"], "foxglove.websocket.v1");
    let mut next_json = || loop {
        if let Message::Text(t) = ws.read().unwrap() {
            break serde_json::from_str::<Value>(&t).unwrap();
        }
    };
    let info = next_json();
    assert_eq!(info["op"], "serverInfo", "{info}");
    let advertise = next_json();
    assert_eq!(advertise["op"], "advertise");
    let channels = advertise["channels"].as_array().unwrap().clone();
    let find = |topic: &str| channels.iter().find(|c| c["topic"] == topic).unwrap_or_else(|| panic!("no {topic} in {advertise}")).clone();
    let (agent0, scene) = (find("/agent0"), find("/scene"));
    assert_eq!((agent0["encoding"].as_str(), agent0["schemaEncoding"].as_str()), (Some("cdr"), Some("ros2msg")));
    assert_eq!(scene["schemaName"], "foxglove_msgs/msg/SceneUpdate");
    let width = float64s(agent0["schema"].as_str().unwrap(), None);
    let sub = serde_json::json!({"op": "subscribe", "subscriptions": [
        {"id": 7, "channelId": agent0["id"]}, {"id": 8, "channelId": scene["id"]}]});
    ws.send(Message::Text(sub.to_string().into())).unwrap();
    let (mut times, mut scenes) = (Vec::new(), 0);
    let t0 = Instant::now();
    while (times.len() < 30 || scenes < 5) && t0.elapsed() < Duration::from_secs(60) {
        let Message::Binary(frame) = ws.read().expect("the live view ended early") else { continue };
        assert_eq!(frame[0], 1, "message data opcode");
        let sub = u32::from_le_bytes(frame[1..5].try_into().unwrap());
        let stamp = u64::from_le_bytes(frame[5..13].try_into().unwrap());
        assert!(stamp > 1_600_000_000_000_000_000, "log time on the wall clock: {stamp}");
        match sub {
            7 => {
                let mut values = Vec::new();
                cohort_record::cdr::read_f64s(&frame[13..], &mut values).unwrap();
                assert_eq!(values.len(), width, "one float64 per schema field");
                assert!(values[1].is_finite() && values[2].is_finite(), "x, y");
                times.push(values[0]);
            }
            8 => scenes += 1,
            s => panic!("a message for subscription {s}"),
        }
    }
    assert!(times.len() >= 30 && scenes >= 5, "{} agent0 and {scenes} scene messages", times.len());
    assert!(times.windows(2).all(|w| w[1] > w[0]), "tick time increases");
    // Decimated to the default 30 Hz of tick time: about 33 ms apart.
    let step = (times[times.len() - 1] - times[0]) / (times.len() - 1) as f64;
    assert!((0.03..0.04).contains(&step), "{step} s between messages");
    drop(ws);
    let status = child.wait().unwrap();
    assert!(matches!(status.code(), Some(0 | 1)), "{status}");
    let live = &json(&run.join("criteria.json"))["record"]["live"];
    assert!(live["sent"].as_u64().unwrap() >= 30, "{live}");
}
