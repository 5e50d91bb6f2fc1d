//! The Foxglove WebSocket protocol v1, server side, as far as this server speaks it: the JSON
//! it sends (serverInfo, advertise, status), the client ops it reads (subscribe, unsubscribe)
//! and the binary Message Data frame. No sockets here, so all of it is tested as plain data.

use super::LiveChannel;
use serde_json::{json, Value};

/// The subprotocol a Foxglove client offers and this server must select in its handshake.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// Opcode of a server's binary Message Data frame.
pub const OP_MESSAGE_DATA: u8 = 0x01;

/// Bytes before the payload in a Message Data frame: opcode, u32 subscription id, u64 time.
pub const MESSAGE_DATA_HEADER: usize = 1 + 4 + 8;

/// Status levels a server may send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Warning = 1,
    Error = 2,
}

/// What a client asked for in one text message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ClientOp {
    /// `(subscription id, channel id)` pairs, and how many entries were malformed.
    Subscribe { subs: Vec<(u32, u32)>, malformed: usize },
    /// Subscription ids, and how many entries were malformed.
    Unsubscribe { ids: Vec<u32>, malformed: usize },
    /// A well-formed op this server does not offer (it declares no capabilities).
    Unsupported(String),
}

/// Whether a `Sec-WebSocket-Protocol` header list (each value comma separated) offers ours.
pub fn offers_subprotocol<'a>(values: impl IntoIterator<Item = &'a str>) -> bool {
    values.into_iter().flat_map(|v| v.split(',')).any(|p| p.trim() == SUBPROTOCOL)
}

/// The first message every client gets: no optional capabilities, no client-side encodings.
pub fn server_info(name: &str, session_id: &str) -> String {
    json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {},
        "sessionId": session_id,
    })
    .to_string()
}

/// Channel id of the channel at `index` in the server's list: ids start at 1.
pub fn channel_id(index: usize) -> u32 {
    u32::try_from(index + 1).unwrap_or(u32::MAX)
}

/// Index of the channel with `id`, if there is one among `count`.
pub fn channel_index(id: u32, count: usize) -> Option<usize> {
    let index = usize::try_from(id).ok()?.checked_sub(1)?;
    (index < count).then_some(index)
}

/// Every channel, in one advertise.
pub fn advertise(channels: &[LiveChannel]) -> String {
    let list: Vec<Value> = channels
        .iter()
        .enumerate()
        .map(|(i, c)| {
            json!({
                "id": channel_id(i),
                "topic": c.topic,
                "encoding": c.encoding,
                "schemaName": c.schema_name,
                "schema": c.schema,
                "schemaEncoding": c.schema_encoding,
            })
        })
        .collect();
    json!({ "op": "advertise", "channels": list }).to_string()
}

/// A status message the client may show its user (why a request was refused).
pub fn status(level: Level, message: &str) -> String {
    json!({ "op": "status", "level": level as u8, "message": message }).to_string()
}

/// One Message Data frame: opcode, subscription id and time (little endian), then the payload.
pub fn message_data(subscription: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut frame = Vec::with_capacity(MESSAGE_DATA_HEADER + payload.len());
    frame.push(OP_MESSAGE_DATA);
    frame.extend_from_slice(&subscription.to_le_bytes());
    frame.extend_from_slice(&log_time_ns.to_le_bytes());
    frame.extend_from_slice(payload);
    frame
}

/// Reads one client text message; `Err` says why it is not a message of the protocol.
pub fn parse_client(text: &str) -> Result<ClientOp, String> {
    let value: Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
    let op = value.get("op").and_then(Value::as_str).ok_or("not an object with a string \"op\"")?;
    let list = |field: &str| value.get(field).and_then(Value::as_array).ok_or(format!("{op}: no array \"{field}\""));
    match op {
        "subscribe" => {
            let entries = list("subscriptions")?;
            let subs: Vec<(u32, u32)> =
                entries.iter().filter_map(|e| Some((as_u32(e.get("id")?)?, as_u32(e.get("channelId")?)?))).collect();
            Ok(ClientOp::Subscribe { malformed: entries.len() - subs.len(), subs })
        }
        "unsubscribe" => {
            let entries = list("subscriptionIds")?;
            let ids: Vec<u32> = entries.iter().filter_map(as_u32).collect();
            Ok(ClientOp::Unsubscribe { malformed: entries.len() - ids.len(), ids })
        }
        other => Ok(ClientOp::Unsupported(other.to_string())),
    }
}

fn as_u32(v: &Value) -> Option<u32> {
    v.as_u64().and_then(|n| u32::try_from(n).ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_data_is_opcode_id_time_payload_little_endian() {
        let f = message_data(0x0403_0201, 0x0c0b_0a09_0807_0605, b"xy");
        assert_eq!(f, [1, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, b'x', b'y']);
    }

    #[test]
    fn channel_ids_start_at_one() {
        assert_eq!(channel_id(0), 1);
        assert_eq!(channel_index(1, 2), Some(0));
        assert_eq!(channel_index(2, 2), Some(1));
        assert_eq!(channel_index(0, 2), None);
        assert_eq!(channel_index(3, 2), None);
    }

    #[test]
    fn subprotocol_is_found_in_any_header_value() {
        assert!(offers_subprotocol(["foo, foxglove.websocket.v1"]));
        assert!(offers_subprotocol(["foo", "foxglove.websocket.v1"]));
        assert!(!offers_subprotocol(["foxglove.websocket.v2"]));
        assert!(!offers_subprotocol([]));
    }

    #[test]
    fn client_ops_are_read_leniently_and_garbage_is_refused() {
        let sub = parse_client(r#"{"op":"subscribe","subscriptions":[{"id":3,"channelId":1},{"id":-1,"channelId":1},{"id":"x"}]}"#);
        assert_eq!(sub, Ok(ClientOp::Subscribe { subs: vec![(3, 1)], malformed: 2 }));
        let unsub = parse_client(r#"{"op":"unsubscribe","subscriptionIds":[3,4294967296,"y"]}"#);
        assert_eq!(unsub, Ok(ClientOp::Unsubscribe { ids: vec![3], malformed: 2 }));
        assert_eq!(parse_client(r#"{"op":"getParameters"}"#), Ok(ClientOp::Unsupported("getParameters".into())));
        for bad in ["", "nope", "[1]", r#"{"op":7}"#, r#"{"op":"subscribe"}"#, r#"{"op":"unsubscribe","subscriptionIds":{}}"#] {
            assert!(parse_client(bad).is_err(), "{bad:?}");
        }
    }
}
