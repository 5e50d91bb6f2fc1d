//! The server over real TCP on 127.0.0.1, with tungstenite's client. Every wait polls against a
//! generous deadline (a loaded 2-vCPU machine), none is a fixed sleep that decides the result.

use super::*;
use serde_json::{json, Value};
use std::io::{Read, Write};
use tungstenite::client::IntoClientRequest;

const DEADLINE: Duration = Duration::from_secs(30);

type Ws = WebSocket<TcpStream>;

fn channels() -> Vec<LiveChannel> {
    let channel = |topic: &str, schema_name: &str, schema: &str| LiveChannel {
        topic: topic.into(),
        encoding: "cdr".into(),
        schema_name: schema_name.into(),
        schema_encoding: "ros2msg".into(),
        schema: schema.into(),
    };
    vec![
        channel("/cohort/state", "cohort_msgs/msg/State", "float64[] q\nfloat64[] dq"),
        channel("/cohort/tick", "std_msgs/msg/UInt64", "uint64 data"),
    ]
}

fn server() -> LiveServer {
    LiveServer::start("127.0.0.1:0", "cohort test", channels()).expect("server starts")
}

fn wait_until(what: &str, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < DEADLINE, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn watchers(server: &LiveServer, index: usize) -> usize {
    server.shared.watched[index].load(Relaxed)
}

/// A client that offers `subprotocols`; its reads then time out (so a test can poll).
fn try_connect(server: &LiveServer, subprotocols: Option<&str>) -> Result<(Ws, tungstenite::handshake::client::Response), String> {
    let stream = TcpStream::connect(server.local_addr()).map_err(|e| e.to_string())?;
    stream.set_read_timeout(Some(DEADLINE)).unwrap();
    let mut request = server.url().into_client_request().unwrap();
    if let Some(p) = subprotocols {
        request.headers_mut().insert(SEC_WEBSOCKET_PROTOCOL, HeaderValue::from_str(p).unwrap());
    }
    let (ws, response) = tungstenite::client(request, stream).map_err(|e| e.to_string())?;
    ws.get_ref().set_read_timeout(Some(Duration::from_millis(100))).unwrap();
    Ok((ws, response))
}

/// A client past the greeting (serverInfo and advertise read and returned).
fn connect(server: &LiveServer) -> (Ws, Value, Value) {
    let (mut ws, response) = try_connect(server, Some("foxglove.websocket.v1")).expect("handshake");
    assert_eq!(response.headers().get(SEC_WEBSOCKET_PROTOCOL).unwrap(), "foxglove.websocket.v1");
    let info = next_json(&mut ws);
    let advertise = next_json(&mut ws);
    (ws, info, advertise)
}

fn next(ws: &mut Ws) -> Message {
    let start = Instant::now();
    loop {
        match ws.read() {
            Ok(Message::Ping(_) | Message::Pong(_)) => {}
            Ok(m) => return m,
            Err(WsError::Io(e)) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                assert!(start.elapsed() < DEADLINE, "no message in {DEADLINE:?}")
            }
            Err(e) => panic!("client read failed: {e}"),
        }
    }
}

fn next_json(ws: &mut Ws) -> Value {
    match next(ws) {
        Message::Text(t) => serde_json::from_str(t.as_str()).unwrap(),
        other => panic!("expected a text message, got {other:?}"),
    }
}

/// The next Message Data frame, decoded: (subscription id, time, payload); status messages are skipped.
fn next_data(ws: &mut Ws) -> (u32, u64, Vec<u8>) {
    loop {
        match next(ws) {
            Message::Binary(b) => {
                assert!(b.len() >= 13 && b[0] == 0x01, "not a Message Data frame: {b:?}");
                let id = u32::from_le_bytes(b[1..5].try_into().unwrap());
                return (id, u64::from_le_bytes(b[5..13].try_into().unwrap()), b[13..].to_vec());
            }
            Message::Text(t) => assert!(t.as_str().contains("\"status\""), "unexpected {t}"),
            other => panic!("unexpected {other:?}"),
        }
    }
}

fn send(ws: &mut Ws, value: Value) {
    ws.send(Message::Text(value.to_string().into())).unwrap();
}

#[test]
fn greets_with_server_info_and_advertise_then_streams_what_is_subscribed() {
    let server = server();
    assert!(server.url().starts_with("ws://127.0.0.1:") && server.local_addr().port() != 0, "{}", server.url());
    let (mut ws, info, advertise) = connect(&server);

    assert_eq!(info["op"], "serverInfo");
    assert_eq!(info["name"], "cohort test");
    assert_eq!(info["capabilities"], json!([]));
    assert_eq!(info["supportedEncodings"], json!([]));
    assert_eq!(info["metadata"], json!({}));
    assert!(!info["sessionId"].as_str().unwrap().is_empty());

    assert_eq!(advertise["op"], "advertise");
    let advertised = advertise["channels"].as_array().unwrap();
    assert_eq!(advertised.len(), 2);
    for (i, (a, c)) in advertised.iter().zip(channels()).enumerate() {
        assert_eq!(a["id"], i + 1);
        assert_eq!(a["topic"], c.topic);
        assert_eq!(a["encoding"], "cdr");
        assert_eq!(a["schemaName"], c.schema_name);
        assert_eq!(a["schema"], c.schema);
        assert_eq!(a["schemaEncoding"], "ros2msg");
    }
    wait_until("the client to count", || server.stats().clients == 1);

    send(&mut ws, json!({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": 2}]}));
    wait_until("the subscription", || watchers(&server, 1) == 1);
    for i in 0..10u64 {
        server.publish(0, 1, b"nobody watches channel 1");
        server.publish(1, 1_700_000_000_000_000_000 + i, &[i as u8; 5][..=i as usize % 5]);
    }
    for i in 0..10u64 {
        assert_eq!(next_data(&mut ws), (7, 1_700_000_000_000_000_000 + i, vec![i as u8; i as usize % 5 + 1]));
    }
    assert_eq!(server.stats().sent, 10);

    // Unsubscribed, channel 2 sends nothing: the next frame is channel 1's marker.
    send(&mut ws, json!({"op": "unsubscribe", "subscriptionIds": [7]}));
    wait_until("the unsubscription", || watchers(&server, 1) == 0);
    for _ in 0..5 {
        server.publish(1, 2, b"after unsubscribe");
    }
    send(&mut ws, json!({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": 1}]}));
    wait_until("the second subscription", || watchers(&server, 0) == 1);
    server.publish(0, 3, b"marker");
    assert_eq!(next_data(&mut ws), (7, 3, b"marker".to_vec()));

    let before = server.stats().dropped;
    server.publish(2, 4, b"no such channel");
    assert_eq!(server.stats().dropped, before + 1);
}

#[test]
fn refuses_a_client_without_the_subprotocol() {
    let server = server();
    for offered in [None, Some("foxglove.websocket.v2")] {
        let err = try_connect(&server, offered).expect_err("refused");
        assert!(err.contains("400"), "{err}");
    }
    let (_ws, info, _) = connect(&server);
    assert_eq!(info["op"], "serverInfo");
}

#[test]
fn a_client_that_never_reads_stops_neither_publish_nor_the_others() {
    let server = server();
    let (mut stalled, _, _) = connect(&server);
    let (mut reader, _, _) = connect(&server);
    send(&mut stalled, json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 1}]}));
    send(&mut reader, json!({"op": "subscribe", "subscriptions": [{"id": 2, "channelId": 1}]}));
    wait_until("both subscriptions", || watchers(&server, 0) == 2);

    let got_marker = Arc::new(AtomicBool::new(false));
    let reading = {
        let got_marker = got_marker.clone();
        std::thread::spawn(move || loop {
            let (id, time, _) = next_data(&mut reader);
            assert_eq!(id, 2);
            if time == u64::MAX {
                got_marker.store(true, Relaxed);
                return reader;
            }
        })
    };
    // 64 MiB at once: far past what the stalled client's buffer and its socket hold.
    let payload = vec![0xa5; 64 << 10];
    for i in 0..1024 {
        server.publish(0, i, &payload);
    }
    // The flood may still fill the queue: markers go until the reader has one.
    wait_until("the reading client to get a later message", || {
        server.publish(0, u64::MAX, b"marker");
        got_marker.load(Relaxed)
    });
    let _reader = reading.join().expect("reader");
    let stats = server.stats();
    assert!(stats.dropped > 0, "{stats:?}");
    assert_eq!(stats.clients, 2, "{stats:?}");
}

#[test]
fn garbage_from_clients_does_not_kill_the_server() {
    let server = server();
    // Connections that never finish a handshake, or send no HTTP at all.
    let silent = TcpStream::connect(server.local_addr()).unwrap();
    let mut junk = TcpStream::connect(server.local_addr()).unwrap();
    junk.write_all(b"\x16\x03\x01\x00\xa5 not http at all\r\n\r\n").unwrap();

    let (mut rude, _, _) = connect(&server);
    for text in [
        "not json",
        "[1,2]",
        r#"{"op":42}"#,
        r#"{"op":"nope"}"#,
        r#"{"op":"subscribe","subscriptions":"x"}"#,
        r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":1},{"id":1}]}"#,
        r#"{"op":"unsubscribe","subscriptionIds":[12345]}"#,
        r#"{"op":"subscribe","subscriptions":[{"id":1,"channelId":1}]}"#,
        r#"{"op":"subscribe","subscriptions":[{"id":1,"channelId":2}]}"#,
        r#"{"op":"subscribe","subscriptions":[{"id":2,"channelId":1}]}"#,
        r#"{"op":"subscribe","subscriptions":[{"id":3,"channelId":99}]}"#,
    ] {
        rude.send(Message::Text(text.into())).unwrap();
    }
    rude.send(Message::Binary(vec![1, 2, 3].into())).unwrap();
    rude.send(Message::Binary(Vec::new().into())).unwrap();
    let unknown_channel = loop {
        let status = next_json(&mut rude);
        assert_eq!(status["op"], "status");
        if status["message"].as_str().unwrap().contains("no channel 99") {
            break status;
        }
    };
    assert_eq!(unknown_channel["level"], 2);
    assert_eq!(watchers(&server, 0), 1, "only the first subscription to channel 1 holds");
    assert_eq!(watchers(&server, 1), 0);

    let (mut good, _, _) = connect(&server);
    send(&mut good, json!({"op": "subscribe", "subscriptions": [{"id": 5, "channelId": 1}]}));
    wait_until("the good subscription", || watchers(&server, 0) == 2);
    server.publish(0, 9, b"still here");
    assert_eq!(next_data(&mut good), (5, 9, b"still here".to_vec()));
    assert_eq!(next_data(&mut rude), (1, 9, b"still here".to_vec()));

    // The junk connection is closed (its handshake failed); the silent one held a slot meanwhile.
    junk.set_read_timeout(Some(DEADLINE)).unwrap();
    _ = junk.read_to_end(&mut Vec::new());
    drop(silent);
}

#[test]
fn a_silent_connection_is_closed_after_the_handshake_timeout() {
    let limits = Limits { handshake_timeout: Duration::from_millis(200), ..Limits::default() };
    let server = LiveServer::start_with("127.0.0.1:0", "t", channels(), limits).unwrap();
    let mut silent = TcpStream::connect(server.local_addr()).unwrap();
    silent.set_read_timeout(Some(DEADLINE)).unwrap();
    let start = Instant::now();
    // EOF (or a reset) well before the read timeout: the server closed it.
    match silent.read(&mut [0; 16]) {
        Ok(n) => assert_eq!(n, 0),
        Err(e) => assert!(e.kind() != std::io::ErrorKind::WouldBlock && e.kind() != std::io::ErrorKind::TimedOut, "{e}"),
    }
    assert!(start.elapsed() < DEADLINE);
}

#[test]
fn clients_beyond_the_cap_are_refused_until_one_leaves() {
    let limits = Limits { max_clients: 2, ..Limits::default() };
    let server = LiveServer::start_with("127.0.0.1:0", "t", channels(), limits).unwrap();
    let (first, _, _) = connect(&server);
    let (_second, _, _) = connect(&server);
    assert!(try_connect(&server, Some("foxglove.websocket.v1")).is_err());
    drop(first);
    wait_until("the first client to leave", || server.stats().clients == 1);
    let (_third, info, _) = connect(&server);
    assert_eq!(info["op"], "serverInfo");
}

#[test]
fn drop_stops_the_server_and_closes_its_clients() {
    let server = server();
    let (mut ws, _, _) = connect(&server);
    drop(server);
    let start = Instant::now();
    loop {
        match ws.read() {
            Ok(Message::Close(_)) | Err(WsError::ConnectionClosed | WsError::AlreadyClosed) => break,
            Err(WsError::Io(e)) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                assert!(start.elapsed() < DEADLINE, "the client was not closed")
            }
            Err(_) => break,
            Ok(_) => {}
        }
    }
}

#[test]
fn start_names_a_bad_or_taken_address() {
    let err = LiveServer::start("no port here", "t", channels()).err().unwrap();
    assert!(matches!(err, LiveError::BadAddress { .. }) && err.to_string().contains("no port here"), "{err}");
    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let err = LiveServer::start(&addr, "t", channels()).err().unwrap();
    assert!(matches!(err, LiveError::Bind { .. }) && err.to_string().contains(&addr), "{err}");
}
