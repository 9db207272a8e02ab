//! The Zenoh bridge (issue 18) end to end, on localhost: the simulated pipeline in a sandbox,
//! its figures measured first without the bridge, then with `touchplan-bridge` running and the
//! test's own Zenoh peer (peer mode, explicit endpoint, no multicast scouting) stalled: the loop
//! keeps its rate and period while the bridge drops what the peer cannot take. Then the peer
//! reads JSON joint states (at the configured rate) and contact forces, the ROS 2 CDR joint
//! states on rmw_zenoh's key with the bridge's liveliness tokens, sends a task goal as JSON and
//! receives its acknowledgement (accepted, then done) while the arm follows it; a write to a
//! key that is not writable and a malformed goal are refused and counted in `bridge/status`.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use touchplan_ipc::registry::{self, RawSample};
use touchplan_ipc::*;
use touchplan_tests::bridge::{bridge_status, free_port, measure, percentile};
use touchplan_tests::{Pipeline, STAGES, Sandbox, repo_root, until};
use zenoh::Wait;

/// `RIHS01` hash of `sensor_msgs/msg/JointState` as ROS 2 generates it (rosidl).
const JOINT_STATE_HASH: &str =
    "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e";

/// What the test's peer received, per key.
#[derive(Default)]
struct Received {
    json: BTreeMap<String, Vec<serde_json::Value>>,
    /// Joint state stamp (CLOCK_MONOTONIC, the producer's) to receipt here, ns.
    latency: Vec<u64>,
    cdr: Vec<(String, Vec<u8>, Option<Vec<u8>>)>,
    acks: Vec<serde_json::Value>,
}

#[test]
fn the_bridge_publishes_on_zenoh_takes_a_goal_and_never_slows_the_loop() {
    let sb = Sandbox::new("bridge");
    let ns = sb.namespace.clone();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let root = repo_root();
    // A slow link: small socket buffers on both sides, so that a stalled peer backs the
    // bridge's Zenoh queue up within the test's seconds (the default buffers take megabytes).
    let zenoh_file = sb.dir.join("zenoh.json5");
    std::fs::write(
        &zenoh_file,
        "{ transport: { link: { tcp: { so_sndbuf: 4096, so_rcvbuf: 4096 } } } }",
    )
    .expect("zenoh config");
    let config = sb.dir.join("bridge.toml");
    std::fs::write(
        &config,
        format!(
            r#"poll_us = 1000
[zenoh]
listen = ["{endpoint}"]
config = "{zenoh_file}"
[ros2]
urdf = "{urdf}"
[[publish]]
topic = "joint_state"
ros2 = "/joint_states"
rate_hz = 100
queue = 8
[[publish]]
topic = "contact_force"
rate_hz = 50
[[publish]]
topic = "planner_status"
rate_hz = 20
[goals]
enabled = true
"#,
            urdf = root.join("config/robot/crops9.urdf").display(),
            zenoh_file = zenoh_file.display()
        ),
    )
    .expect("bridge config");
    let mut p = Pipeline::launch(sb, "config/launch/sim.toml", &STAGES);
    let js = topics::JOINT_STATE
        .subscriber(&p.node, &ns, 64)
        .expect("joint states");
    let cmds = topics::JOINT_COMMAND
        .subscriber(&p.node, &ns, 64)
        .expect("joint commands");

    // Without the bridge.
    let without = measure(&js, &cmds, Duration::from_secs(3));

    // The bridge, and a peer that subscribes to everything and then stalls.
    let mut cmd = p.sb.command("touchplan-bridge");
    cmd.arg("--config").arg(&config);
    p.sb.spawn("bridge", cmd);
    let mut zc = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
        ("listen/endpoints", "[]".into()),
        ("scouting/multicast/enabled", "false".into()),
        ("transport/link/tcp/so_rcvbuf", "4096".into()),
    ] {
        zc.insert_json5(k, &v).expect("zenoh config");
    }
    let session = zenoh::open(zc).wait().expect("zenoh session");
    let got = Arc::new(Mutex::new(Received::default()));
    let stall = Arc::new(AtomicBool::new(false));
    let prefix = format!("touchplan/{}", ns.as_str());
    let _json = {
        let (got, stall) = (got.clone(), stall.clone());
        session
            .declare_subscriber(format!("{prefix}/**"))
            .callback(move |s| {
                while stall.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(5));
                }
                let now = monotonic_ns();
                let key = s.key_expr().as_str().to_string();
                let v: serde_json::Value =
                    serde_json::from_slice(&s.payload().to_bytes()).expect("JSON payload");
                let mut g = got.lock().expect("lock");
                if key.ends_with("/ethercat/joint_state")
                    && let Some(t) = v["header"]["t_produced_ns"].as_u64()
                {
                    g.latency.push(now.saturating_sub(t));
                }
                if key.contains("/planner/goal_ack/") {
                    g.acks.push(v);
                } else {
                    g.json.entry(key).or_default().push(v);
                }
            })
            .wait()
            .expect("subscriber")
    };
    let _cdr = {
        let got = got.clone();
        session
            .declare_subscriber("0/joint_states/sensor_msgs::msg::dds_::JointState_/*")
            .callback(move |s| {
                let att = s.attachment().map(|a| a.to_bytes().to_vec());
                got.lock().expect("lock").cdr.push((
                    s.key_expr().as_str().to_string(),
                    s.payload().to_bytes().to_vec(),
                    att,
                ));
            })
            .wait()
            .expect("subscriber")
    };
    let js_key = format!("{prefix}/ethercat/joint_state");
    until(Duration::from_secs(30), || {
        got.lock()
            .expect("lock")
            .json
            .get(&js_key)
            .is_some_and(|v| v.len() > 5)
            .then_some(())
    })
    .expect("no JSON joint state from the bridge on Zenoh");

    // With the bridge, its peer stalled.
    stall.store(true, Ordering::Relaxed);
    let before = bridge_status(&p.node, &ns).expect("bridge/status");
    let with = measure(&js, &cmds, Duration::from_secs(4));
    let during = bridge_status(&p.node, &ns).expect("bridge/status");
    stall.store(false, Ordering::Relaxed);
    eprintln!("loop without the bridge: {without}");
    eprintln!(
        "loop with the bridge, its peer stalled: {with}; the bridge meanwhile: {} published, {} \
         dropped",
        during.published - before.published,
        during.dropped - before.dropped
    );
    // The loop kept its rate and its period (relative to the same run without the bridge).
    assert!(
        with.rate() > 0.95 * without.rate(),
        "the loop slowed down with the bridge: {with:?} vs {without:?}"
    );
    assert!(
        (with.p50_us - without.p50_us).abs() < 0.1 * without.p50_us,
        "the loop's period changed with the bridge: {with:?} vs {without:?}"
    );
    // ... while the bridge dropped (and counted) what its stalled peer could not take.
    assert!(
        during.dropped > before.dropped,
        "the stalled peer caused no drop: {during:?}"
    );

    // JSON joint states at the configured rate, decoded.
    std::thread::sleep(Duration::from_secs(1));
    {
        let mut g = got.lock().expect("lock");
        g.json.clear();
        g.latency.clear();
    }
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs(2));
    let (states, forces, cdr, mut latency) = {
        let g = got.lock().expect("lock");
        (
            g.json.get(&js_key).cloned().unwrap_or_default(),
            g.json
                .get(&format!("{prefix}/filter/contact_force"))
                .map_or(0, Vec::len),
            g.cdr.clone(),
            g.latency.clone(),
        )
    };
    latency.sort_unstable();
    let secs = t0.elapsed().as_secs_f64();
    let rate = states.len() as f64 / secs;
    eprintln!(
        "peer: {} JSON joint states in {secs:.2} s ({rate:.1} Hz, configured 100), {forces} \
         contact forces, {} CDR joint states",
        states.len(),
        cdr.len()
    );
    if !latency.is_empty() {
        eprintln!(
            "JSON joint state, stamp to receipt by the peer (localhost): p50 {:.0} us, p99 {:.0} \
             us ({} samples)",
            percentile(&latency, 0.5),
            percentile(&latency, 0.99),
            latency.len()
        );
    }
    assert!(
        (60.0..=110.0).contains(&rate),
        "JSON joint states at {rate:.1} Hz, configured 100"
    );
    assert!(forces > 0, "no contact force on Zenoh");
    let seqs: Vec<u64> = states
        .iter()
        .map(|v| v["header"]["seq"].as_u64().expect("header.seq"))
        .collect();
    assert!(
        seqs.windows(2).all(|w| w[1] > w[0]),
        "out of order: {seqs:?}"
    );
    let first = &states[0];
    let n = first["count"].as_u64().expect("count") as usize;
    assert!(n > 0 && n <= MAX_JOINTS);
    assert!(
        first["position"]
            .as_array()
            .expect("position")
            .iter()
            .take(n)
            .all(|x| x.as_f64().is_some_and(f64::is_finite))
    );

    // ROS 2: CDR on rmw_zenoh's key with the type hash ROS 2 computes, the attachment, and the
    // liveliness tokens of the node and the publisher.
    let (key, payload, att) = cdr.last().cloned().expect("no CDR joint state");
    assert_eq!(
        key,
        format!("0/joint_states/sensor_msgs::msg::dds_::JointState_/{JOINT_STATE_HASH}")
    );
    assert_eq!(&payload[..4], &[0, 1, 0, 0], "CDR little-endian header");
    // header: stamp (8), frame_id "base_link" (4 + 10), pad to 4, then the names' count.
    let frame_len = u32::from_le_bytes(payload[12..16].try_into().expect("4")) as usize;
    assert_eq!(&payload[16..16 + frame_len], b"base_link\0");
    let at = (16 + frame_len).div_ceil(4) * 4;
    let names = u32::from_le_bytes(payload[at..at + 4].try_into().expect("4")) as usize;
    assert_eq!(names, n, "one name per joint");
    let att = att.expect("rmw_zenoh attachment");
    assert_eq!(att.len(), 33, "seq, timestamp, 16-byte GID: {att:?}");
    let tokens: Vec<String> = session
        .liveliness()
        .get("@ros2_lv/0/**")
        .timeout(Duration::from_secs(2))
        .wait()
        .expect("liveliness query")
        .iter()
        .filter_map(|r| r.result().ok().map(|s| s.key_expr().as_str().to_string()))
        .collect();
    assert!(
        tokens
            .iter()
            .any(|t| t.contains("/NN/%/%/touchplan_bridge")),
        "{tokens:#?}"
    );
    assert!(
        tokens.iter().any(|t| t.contains(&format!(
            "/MP/%/%/touchplan_bridge/%joint_states/sensor_msgs::msg::dds_::JointState_/{JOINT_STATE_HASH}/"
        ))),
        "{tokens:#?}"
    );

    // Refused: a write to a key that is not writable, and a malformed goal.
    let st0 = bridge_status(&p.node, &ns).expect("bridge/status");
    session
        .put(&js_key, "{}")
        .wait()
        .expect("put on a read-only key");
    session
        .put(
            format!("{prefix}/planner/goal"),
            r#"{"goal_id": 77, "count": "x"}"#,
        )
        .wait()
        .expect("put a malformed goal");
    let st1 = until(Duration::from_secs(5), || {
        bridge_status(&p.node, &ns).filter(|s| s.rejected >= st0.rejected + 2)
    })
    .expect("the bridge did not count the refused writes");
    assert_eq!(
        st1.goals_relayed, st0.goals_relayed,
        "a refused write was relayed"
    );
    until(Duration::from_secs(5), || {
        got.lock()
            .expect("lock")
            .acks
            .iter()
            .any(|a| a["goal_id"] == 77 && a["status"] == "rejected")
            .then_some(())
    })
    .expect("no rejection for the malformed goal");

    // A goal over Zenoh, through the planner's validation, acknowledged and followed.
    let status = topics::PLANNER_STATUS
        .subscriber(&p.node, &ns, 16)
        .expect("planner status");
    let w0 = until(Duration::from_secs(5), || status.latest().ok().flatten())
        .expect("planner status")
        .w;
    let end = [w0[0], w0[1], w0[2] + 0.03];
    let mut g = TaskGoal {
        goal_id: 31,
        count: 1,
        max_speed: 0.05,
        ..Default::default()
    };
    g.waypoints[0] = end;
    let t = registry::info(&topics::TASK_GOAL).expect("registry");
    let json = RawSample::new(t, &g).expect("sample").to_json().to_string();
    session
        .put(format!("{prefix}/planner/goal"), json)
        .wait()
        .expect("put the goal");
    let ack = |state: &str| {
        let state = state.to_string();
        let got = got.clone();
        until(Duration::from_secs(15), move || {
            got.lock()
                .expect("lock")
                .acks
                .iter()
                .find(|a| a["goal_id"] == 31 && a["status"] == state.as_str())
                .cloned()
        })
    };
    ack("accepted").expect("the goal was not acknowledged as accepted over Zenoh");
    ack("done").expect("the goal was not acknowledged as done over Zenoh");
    let done = status.latest().expect("rx").expect("status");
    let err = (0..3)
        .map(|i| (done.w[i] - end[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(err < 5e-3, "the tip is {err} m from the goal's end");
    let last = bridge_status(&p.node, &ns).expect("bridge/status");
    eprintln!(
        "bridge: {} published, {} dropped, {} remote writes ({} rejected), {} goals relayed, {} \
         acks; keys: {:?}",
        last.published,
        last.dropped,
        last.remote_writes,
        last.rejected,
        last.goals_relayed,
        last.acks,
        last.keys()
            .iter()
            .map(|k| (k.key_name().to_string(), k.published, k.dropped, k.skipped))
            .collect::<Vec<_>>()
    );
    assert!(last.goals_relayed > st1.goals_relayed);

    drop((_json, _cdr, status, js, cmds));
    let _ = session.close().wait();
    let st = p.sb.terminate("bridge", Duration::from_secs(5));
    assert!(st.is_some_and(|s| s.success()), "bridge exit: {st:?}");
    eprintln!("{}", p.stop().summary());
}
