//! The server side of Foxglove's WebSocket protocol, version 1 (subprotocol
//! `foxglove.websocket.v1`): the JSON text messages the view sends (`serverInfo`, `advertise`,
//! `status`, `parameterValues`), the binary message-data frame (opcode 1, subscription id,
//! receive time, payload) and the client operations it understands (`subscribe`,
//! `unsubscribe`, `getParameters`). Everything else a client may send is answered with a
//! warning status naming the operation, never with a dropped connection.

use serde_json::{Value, json};

/// The WebSocket subprotocol a client must ask for.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Binary opcode of a message-data frame (server to client).
pub const OP_MESSAGE_DATA: u8 = 0x01;
/// The capabilities the view announces: `parameters` (the URDF as `/robot_description`).
pub const CAPABILITIES: &[&str] = &["parameters"];
/// The parameter holding the URDF (the name Foxglove's 3D panel looks for).
pub const ROBOT_DESCRIPTION: &str = "/robot_description";

/// A status message's level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// Information.
    Info = 0,
    /// Something the user should know.
    Warning = 1,
    /// Something failed.
    Error = 2,
}

/// One channel as advertised.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    /// The id messages of the channel carry (unique per server).
    pub id: u32,
    /// The topic.
    pub topic: String,
    /// Message encoding (`json`).
    pub encoding: &'static str,
    /// Schema name (a type name Foxglove may know: `foxglove.FrameTransforms`).
    pub schema_name: String,
    /// The schema itself (a JSON schema as text).
    pub schema: String,
    /// The schema's encoding (`jsonschema`).
    pub schema_encoding: &'static str,
}

/// `serverInfo`: the first message after the handshake.
pub fn server_info(name: &str, session_id: &str, metadata: &Value) -> String {
    json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": CAPABILITIES,
        "supportedEncodings": [],
        "metadata": metadata,
        "sessionId": session_id,
    })
    .to_string()
}

/// `advertise` of `channels`.
pub fn advertise(channels: &[Channel]) -> String {
    let list: Vec<Value> = channels
        .iter()
        .map(|c| {
            json!({
                "id": c.id,
                "topic": c.topic,
                "encoding": c.encoding,
                "schemaName": c.schema_name,
                "schema": c.schema,
                "schemaEncoding": c.schema_encoding,
            })
        })
        .collect();
    json!({"op": "advertise", "channels": list}).to_string()
}

/// `status` with `level` and `message`.
pub fn status(level: Level, message: &str) -> String {
    json!({"op": "status", "level": level as u8, "message": message}).to_string()
}

/// `parameterValues` answering a `getParameters` with request `id`.
pub fn parameter_values(params: &[(&str, Value)], id: Option<&str>) -> String {
    let list: Vec<Value> = params
        .iter()
        .map(|(name, value)| json!({"name": name, "value": value}))
        .collect();
    let mut v = json!({"op": "parameterValues", "parameters": list});
    if let Some(id) = id {
        v["id"] = json!(id);
    }
    v.to_string()
}

/// A message-data frame into `out` (cleared first): opcode, subscription id (u32 LE), receive
/// time (ns since 1970, u64 LE), payload.
pub fn message_data_into(out: &mut Vec<u8>, subscription: u32, time_ns: u64, payload: &[u8]) {
    out.clear();
    out.reserve(13 + payload.len());
    out.push(OP_MESSAGE_DATA);
    out.extend_from_slice(&subscription.to_le_bytes());
    out.extend_from_slice(&time_ns.to_le_bytes());
    out.extend_from_slice(payload);
}

/// A message-data frame split into its fields, `None` if it is not one (the test clients' side).
pub fn parse_message_data(frame: &[u8]) -> Option<(u32, u64, &[u8])> {
    if frame.len() < 13 || frame[0] != OP_MESSAGE_DATA {
        return None;
    }
    let sub = u32::from_le_bytes(frame[1..5].try_into().ok()?);
    let t = u64::from_le_bytes(frame[5..13].try_into().ok()?);
    Some((sub, t, &frame[13..]))
}

/// What a client asked for.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientOp {
    /// `(subscription id, channel id)` pairs.
    Subscribe(Vec<(u32, u32)>),
    /// Subscription ids.
    Unsubscribe(Vec<u32>),
    /// Parameter names (empty: all) and the request id.
    GetParameters {
        /// The names.
        names: Vec<String>,
        /// The request id to echo.
        id: Option<String>,
    },
    /// An operation the view does not offer (its `op`).
    Unsupported(String),
}

/// A client message that is not valid protocol.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("bad client message: {0}")]
pub struct BadMessage(pub String);

fn u32_field(v: &Value, key: &str) -> Result<u32, BadMessage> {
    v.get(key)
        .and_then(Value::as_u64)
        .and_then(|n| u32::try_from(n).ok())
        .ok_or_else(|| BadMessage(format!("{key}: not a 32-bit unsigned integer in {v}")))
}

/// Parses a client's text message.
pub fn parse_client(text: &str) -> Result<ClientOp, BadMessage> {
    let v: Value = serde_json::from_str(text).map_err(|e| BadMessage(format!("not JSON: {e}")))?;
    let op = v
        .get("op")
        .and_then(Value::as_str)
        .ok_or_else(|| BadMessage("no \"op\"".into()))?;
    let array = |key: &str| {
        v.get(key)
            .and_then(Value::as_array)
            .ok_or_else(|| BadMessage(format!("{op}: no array {key:?}")))
    };
    match op {
        "subscribe" => array("subscriptions")?
            .iter()
            .map(|s| Ok((u32_field(s, "id")?, u32_field(s, "channelId")?)))
            .collect::<Result<_, _>>()
            .map(ClientOp::Subscribe),
        "unsubscribe" => array("subscriptionIds")?
            .iter()
            .map(|s| {
                s.as_u64()
                    .and_then(|n| u32::try_from(n).ok())
                    .ok_or_else(|| BadMessage(format!("unsubscribe: bad id {s}")))
            })
            .collect::<Result<_, _>>()
            .map(ClientOp::Unsubscribe),
        "getParameters" => {
            let names = array("parameterNames")?
                .iter()
                .map(|n| {
                    n.as_str()
                        .map(str::to_string)
                        .ok_or_else(|| BadMessage(format!("getParameters: bad name {n}")))
                })
                .collect::<Result<_, _>>()?;
            let id = v.get("id").and_then(Value::as_str).map(str::to_string);
            Ok(ClientOp::GetParameters { names, id })
        }
        other => Ok(ClientOp::Unsupported(other.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn client_operations_parse_as_the_spec_writes_them() {
        assert_eq!(
            parse_client(
                r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3},{"id":7,"channelId":1}]}"#
            ),
            Ok(ClientOp::Subscribe(vec![(0, 3), (7, 1)]))
        );
        assert_eq!(
            parse_client(r#"{"op":"unsubscribe","subscriptionIds":[0,7]}"#),
            Ok(ClientOp::Unsubscribe(vec![0, 7]))
        );
        assert_eq!(
            parse_client(r#"{"op":"getParameters","parameterNames":["/a"],"id":"r1"}"#),
            Ok(ClientOp::GetParameters {
                names: vec!["/a".into()],
                id: Some("r1".into())
            })
        );
        assert_eq!(
            parse_client(r#"{"op":"advertise","channels":[]}"#),
            Ok(ClientOp::Unsupported("advertise".into()))
        );
        for bad in [
            "nope",
            r#"{"subscriptions":[]}"#,
            r#"{"op":"subscribe"}"#,
            r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":3}]}"#,
            r#"{"op":"subscribe","subscriptions":[{"id":4294967296,"channelId":3}]}"#,
            r#"{"op":"unsubscribe","subscriptionIds":["x"]}"#,
        ] {
            assert!(parse_client(bad).is_err(), "{bad} accepted");
        }
    }

    #[test]
    fn message_data_frames_are_little_endian_with_a_13_byte_header() {
        let mut out = vec![9; 3];
        message_data_into(&mut out, 0x0102_0304, 0x1122_3344_5566_7788, b"{}");
        // The layout written out by hand from the specification.
        let want = [
            1u8, 0x04, 0x03, 0x02, 0x01, 0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11, b'{', b'}',
        ];
        assert_eq!(out, want);
        assert_eq!(
            parse_message_data(&out),
            Some((0x0102_0304, 0x1122_3344_5566_7788, &b"{}"[..]))
        );
        assert_eq!(parse_message_data(&out[..12]), None);
    }

    #[test]
    fn server_messages_carry_the_spec_field_names() {
        let info: Value =
            serde_json::from_str(&server_info("s", "id", &json!({"k": "v"}))).expect("json");
        assert_eq!(info["op"], "serverInfo");
        assert_eq!(info["capabilities"], json!(["parameters"]));
        assert_eq!(info["sessionId"], "id");
        let ch = Channel {
            id: 4,
            topic: "/tf".into(),
            encoding: "json",
            schema_name: "foxglove.FrameTransforms".into(),
            schema: "{}".into(),
            schema_encoding: "jsonschema",
        };
        let adv: Value = serde_json::from_str(&advertise(&[ch])).expect("json");
        assert_eq!(adv["op"], "advertise");
        let c = &adv["channels"][0];
        assert_eq!(
            (
                c["id"].as_u64(),
                c["topic"].as_str(),
                c["schemaEncoding"].as_str()
            ),
            (Some(4), Some("/tf"), Some("jsonschema"))
        );
        assert_eq!(c["schemaName"], "foxglove.FrameTransforms");
        let st: Value = serde_json::from_str(&status(Level::Warning, "m")).expect("json");
        assert_eq!(
            (st["level"].as_u64(), st["message"].as_str()),
            (Some(1), Some("m"))
        );
        let pv: Value = serde_json::from_str(&parameter_values(&[("/p", json!("x"))], Some("r")))
            .expect("json");
        assert_eq!(pv["parameters"][0]["value"], "x");
        assert_eq!(pv["id"], "r");
    }
}
