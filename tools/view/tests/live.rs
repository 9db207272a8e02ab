//! `touchplan view` against the running pipeline, with a WebSocket client speaking
//! `foxglove.websocket.v1` as Foxglove does: the handshake needs the subprotocol; `serverInfo`
//! and `advertise` come first and list every registry topic plus `/tf`, `/joint_states` and
//! `/robot_description`; the subscribed channels deliver decodable messages at the thinned
//! rate; the frame transforms composed from the base give the tip position the planner reports
//! (an independent computation: the planner's own forward kinematics); the URDF arrives on
//! subscription and as the `/robot_description` parameter.

use serde_json::{Value, json};
use std::collections::HashMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use touchplan_ipc::topics;
use touchplan_tests::{Pipeline, until};
use touchplan_view::protocol::{SUBPROTOCOL, parse_message_data};
use tungstenite::client::IntoClientRequest;
use tungstenite::http::HeaderValue;
use tungstenite::{Message, WebSocket};

type Ws = WebSocket<TcpStream>;

fn connect(port: u16, subprotocol: Option<&str>) -> Result<Ws, String> {
    let stream = TcpStream::connect(("127.0.0.1", port)).map_err(|e| e.to_string())?;
    stream
        .set_read_timeout(Some(Duration::from_millis(200)))
        .map_err(|e| e.to_string())?;
    let mut req = format!("ws://127.0.0.1:{port}/")
        .into_client_request()
        .map_err(|e| e.to_string())?;
    if let Some(p) = subprotocol {
        req.headers_mut().insert(
            "sec-websocket-protocol",
            HeaderValue::from_str(p).map_err(|e| e.to_string())?,
        );
    }
    let (ws, resp) = tungstenite::client(req, stream).map_err(|e| e.to_string())?;
    assert_eq!(
        resp.headers()
            .get("sec-websocket-protocol")
            .and_then(|v| v.to_str().ok()),
        Some(SUBPROTOCOL),
        "the server must select the subprotocol"
    );
    Ok(ws)
}

fn is_timeout(e: &tungstenite::Error) -> bool {
    matches!(e, tungstenite::Error::Io(io)
        if matches!(io.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut))
}

/// The next text message (skipping nothing else: the server sends text first).
fn next_text(ws: &mut Ws) -> Value {
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < Duration::from_secs(10), "no text message");
        match ws.read() {
            Ok(Message::Text(t)) => return serde_json::from_str(t.as_str()).expect("text is JSON"),
            Ok(_) => {}
            Err(e) if is_timeout(&e) => {}
            Err(e) => panic!("read: {e}"),
        }
    }
}

/// The port `touchplan view --port 0` prints on stdout.
fn port_from(log: &std::path::Path) -> Option<u16> {
    let text = std::fs::read_to_string(log).ok()?;
    let at = text.find("ws://")?;
    let rest = &text[at + 5..];
    let host_port = rest.split_whitespace().next()?;
    host_port.rsplit(':').next()?.parse().ok()
}

fn iso(t: &Value) -> nalgebra::Isometry3<f64> {
    let v = |k: &str| t["translation"][k].as_f64().expect("translation");
    let q = |k: &str| t["rotation"][k].as_f64().expect("rotation");
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(v("x"), v("y"), v("z")),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q("w"),
            q("x"),
            q("y"),
            q("z"),
        )),
    )
}

/// `base_link -> tool0` composed from one FrameTransforms message.
fn tip_from_tf(msg: &Value) -> nalgebra::Vector3<f64> {
    let list = msg["transforms"].as_array().expect("transforms");
    let parent_of: HashMap<&str, &Value> = list
        .iter()
        .map(|t| (t["child_frame_id"].as_str().expect("child"), t))
        .collect();
    let mut frame = "tool0";
    let mut pose = nalgebra::Isometry3::identity();
    while frame != "base_link" {
        let t = parent_of
            .get(frame)
            .unwrap_or_else(|| panic!("{frame} has no parent in /tf"));
        pose = iso(t) * pose;
        frame = t["parent_frame_id"].as_str().expect("parent");
    }
    pose.translation.vector
}

#[test]
fn foxglove_client_sees_the_channels_and_receives_the_arm() {
    let mut p = Pipeline::up("view-live");
    let log = p.sb.dir.join("view.out");
    let mut view = p.sb.command("touchplan");
    view.args(["view", "--port", "0", "--rate", "20"])
        .stdout(std::fs::File::create(&log).expect("log file"));
    p.sb.spawn("view", view);
    let port = until(Duration::from_secs(20), || port_from(&log)).expect("view printed no port");

    // Without the subprotocol the handshake is refused.
    let refused = connect(port, None);
    assert!(
        refused.is_err(),
        "a client without the subprotocol was accepted"
    );

    let mut ws = connect(port, Some(SUBPROTOCOL)).expect("connect");
    let info = next_text(&mut ws);
    assert_eq!(info["op"], "serverInfo", "{info}");
    assert_eq!(info["metadata"]["namespace"], p.sb.namespace.as_str());
    let adv = next_text(&mut ws);
    assert_eq!(adv["op"], "advertise", "{adv}");
    let channels: HashMap<String, Value> = adv["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .map(|c| (c["topic"].as_str().expect("topic").to_string(), c.clone()))
        .collect();
    for t in touchplan_ipc::registry::TOPICS.iter() {
        let c = channels
            .get(t.suffix)
            .unwrap_or_else(|| panic!("{} not advertised", t.suffix));
        assert_eq!(c["schemaName"], t.type_name);
        assert_eq!(c["encoding"], "json");
        let _: Value = serde_json::from_str(c["schema"].as_str().expect("schema text"))
            .expect("schema is JSON");
    }
    assert_eq!(channels["/tf"]["schemaName"], "foxglove.FrameTransforms");
    assert_eq!(channels["/scene"]["schemaName"], "foxglove.SceneUpdate");
    for extra in ["/joint_states", "/robot_description"] {
        assert!(channels.contains_key(extra), "{extra} not advertised");
    }

    let want = [
        "ethercat/joint_state",
        "filter/contact_force",
        "planner/status",
        "/tf",
        "/joint_states",
        "/robot_description",
        "/scene",
    ];
    let subs: Vec<Value> = want
        .iter()
        .enumerate()
        .map(|(i, t)| json!({"id": 100 + i, "channelId": channels[*t]["id"]}))
        .collect();
    let sub_topic: HashMap<u32, &str> = want
        .iter()
        .enumerate()
        .map(|(i, t)| (100 + i as u32, *t))
        .collect();
    ws.send(Message::text(
        json!({"op": "subscribe", "subscriptions": subs}).to_string(),
    ))
    .expect("subscribe");
    ws.send(Message::text(
        json!({"op": "getParameters", "parameterNames": ["/robot_description"], "id": "p1"})
            .to_string(),
    ))
    .expect("getParameters");

    let status = topics::PLANNER_STATUS
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("status");
    let mut got: HashMap<&str, Vec<(u64, Value)>> = HashMap::new();
    let mut params = None;
    let window = Duration::from_secs(3);
    let t0 = Instant::now();
    while t0.elapsed() < window {
        match ws.read() {
            Ok(Message::Binary(b)) => {
                let (sub, t, payload) = parse_message_data(&b).expect("a message-data frame");
                let topic = sub_topic
                    .get(&sub)
                    .unwrap_or_else(|| panic!("message for unknown subscription {sub}"));
                let v: Value = serde_json::from_slice(payload)
                    .unwrap_or_else(|e| panic!("{topic}: not JSON: {e}"));
                got.entry(topic).or_default().push((t, v));
            }
            Ok(Message::Text(t)) => {
                let v: Value = serde_json::from_str(t.as_str()).expect("json");
                assert_eq!(v["op"], "parameterValues", "unexpected {v}");
                params = Some(v);
            }
            Ok(_) => {}
            Err(e) if is_timeout(&e) => {}
            Err(e) => panic!("read: {e}"),
        }
    }
    let elapsed = t0.elapsed().as_secs_f64();
    let now_wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("clock")
        .as_nanos() as u64;
    for t in want {
        let n = got.get(t).map_or(0, Vec::len);
        eprintln!(
            "{t}: {n} messages in {elapsed:.1} s ({:.1}/s)",
            n as f64 / elapsed
        );
    }
    // The cyclic topics at the thinned rate: many messages, never more than the rate allows
    // (the newest one on subscription comes on top).
    for t in [
        "ethercat/joint_state",
        "filter/contact_force",
        "planner/status",
        "/tf",
        "/joint_states",
    ] {
        let n = got.get(t).map_or(0, Vec::len);
        assert!(n >= 10, "{t}: only {n} messages in {elapsed:.1} s");
        assert!(
            n as f64 <= 20.0 * elapsed + 2.0,
            "{t}: {n} messages in {elapsed:.1} s at --rate 20"
        );
    }
    // Wall-clock stamps (Foxglove's time line), within the window.
    for (t, _) in &got["ethercat/joint_state"] {
        assert!(
            *t <= now_wall && now_wall - *t < 60_000_000_000,
            "stamp {t} is not the wall clock (now {now_wall})"
        );
    }
    let js = &got["ethercat/joint_state"].last().expect("js").1;
    let named = &got["/joint_states"].last().expect("named").1;
    assert_eq!(named["name"][0], "joint1", "{named}");
    assert_eq!(
        named["position"].as_array().map(Vec::len),
        js["position"].as_array().map(Vec::len)
    );
    let contact = &got.get("filter/contact_force").expect("contact force")[0].1;
    assert!(contact["contacts"].is_array(), "{contact}");
    let urdf = &got
        .get("/robot_description")
        .expect("the URDF on subscription")[0]
        .1;
    assert!(urdf["data"].as_str().is_some_and(|d| d.contains("<robot")));
    let params = params.expect("parameterValues");
    assert_eq!(params["id"], "p1");
    assert_eq!(params["parameters"][0]["name"], "/robot_description");
    assert_eq!(params["parameters"][0]["value"], urdf["data"]);

    // The transforms put the tip where the planner's forward kinematics does (the arm is
    // still without a goal).
    let tip = tip_from_tf(&got["/tf"].last().expect("tf").1);
    let s = status.latest().expect("rx").expect("planner status");
    let w = nalgebra::Vector3::from(s.w);
    assert!(
        (tip - w).norm() < 1e-3,
        "/tf puts the tip at {tip:?}, the planner at {w:?}"
    );

    // A goal sent now is drawn: its way-point in /scene, at the point sent.
    let target = [w.x, w.y + 0.02, w.z];
    let out =
        p.sb.command("touchplan")
            .args(["goal", "--speed", "0.05"])
            .args(target.map(|v| format!("{v:.4}")))
            .output()
            .expect("touchplan goal");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let scene_sub = sub_topic
        .iter()
        .find(|(_, t)| **t == "/scene")
        .map(|(s, _)| *s)
        .expect("scene subscription");
    let t1 = Instant::now();
    let mut drawn = None;
    while drawn.is_none() && t1.elapsed() < Duration::from_secs(10) {
        match ws.read() {
            Ok(Message::Binary(b)) => {
                let (sub, _, payload) = parse_message_data(&b).expect("frame");
                if sub != scene_sub {
                    continue;
                }
                let v: Value = serde_json::from_slice(payload).expect("scene JSON");
                drawn = v["entities"]
                    .as_array()
                    .and_then(|e| e.iter().find(|e| e["id"] == "goal").cloned());
            }
            Ok(_) => {}
            Err(e) if is_timeout(&e) => {}
            Err(e) => panic!("read: {e}"),
        }
    }
    let goal = drawn.expect("the goal never appeared in /scene");
    let sphere = &goal["spheres"][0]["pose"]["position"];
    let at = [
        sphere["x"].as_f64(),
        sphere["y"].as_f64(),
        sphere["z"].as_f64(),
    ]
    .map(|v| v.expect("position"));
    for i in 0..3 {
        assert!(
            (at[i] - target[i]).abs() < 1e-3,
            "way-point {at:?}, sent {target:?}"
        );
    }

    drop(ws);
    let st =
        p.sb.terminate("view", Duration::from_secs(5))
            .expect("view ends on SIGTERM");
    assert!(st.success(), "view exit {st:?}");
    drop(status);
    p.stop().assert_clean();
}
