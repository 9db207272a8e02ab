//! The Zenoh bridge across a network (issue 18): the simulated pipeline and `touchplan-bridge`
//! in this network namespace, a remote peer in another joined by a veth pair
//! ([`touchplan_tests::netns::VethLink`], created and removed by the test). The peer is not
//! touchplan code: `tests/python/zenoh_peer.py` on PyPI's `eclipse-zenoh` (1.10, the wire
//! protocol of our zenoh crate) decodes the JSON with Python's json and the ROS 2 CDR with
//! PyPI's `rosbags` (its own deserializer and message definitions), finds the bridge's goal
//! subscription through rmw_zenoh's liveliness tokens, and sends a
//! `geometry_msgs/msg/PointStamped` goal that rosbags serialized.
//!
//! It shows: joint states (JSON at the full 1 kHz, and CDR), contact forces (JSON and
//! `WrenchStamped`) and the tip (`PointStamped`) arrive at their configured rates and decode;
//! the latency from the producer's stamp to the remote receipt at 1 kHz; the loop's rate,
//! period, deadline misses and cycle-start -> joint-command time without the bridge, with it
//! and its remote peer reading, and with the peer SIGSTOPped for 5 s (the loop unchanged, the
//! bridge's drops counted); a goal from the other namespace, acknowledged and followed.
//!
//! Needs root (namespaces), iproute2, and a Python with `zenoh` and `rosbags`
//! (`TOUCHPLAN_PYTHON`, as `.ci/run` sets it up); without them it says what is missing and
//! passes without checking anything.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::Duration;
use touchplan_ipc::*;
use touchplan_tests::bridge::{Figures, bridge_status, free_port_on, measure};
use touchplan_tests::netns::VethLink;
use touchplan_tests::{Pipeline, STAGES, Sandbox, repo_root, until};

fn python() -> Option<String> {
    let py = std::env::var("TOUCHPLAN_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = std::process::Command::new(&py)
        .args(["-c", "import zenoh, rosbags.typesys"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    ok.then_some(py)
}

/// The remote peer: its stdin, its stdout lines, the process.
struct Peer {
    child: Child,
    stdin: ChildStdin,
    lines: Receiver<String>,
}

impl Peer {
    fn expect(&self, prefix: &str, timeout: Duration) -> String {
        let end = std::time::Instant::now() + timeout;
        loop {
            let left = end.saturating_duration_since(std::time::Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) if l.starts_with(prefix) => return l[prefix.len()..].trim().to_string(),
                Ok(l) if l.starts_with("TIMEOUT") => panic!("the remote peer got no data: {l}"),
                Ok(_) => {}
                Err(e) => panic!("no {prefix:?} from the remote peer within {timeout:?}: {e}"),
            }
        }
    }

    fn ask(&mut self, cmd: &str, answer: &str, timeout: Duration) -> serde_json::Value {
        writeln!(self.stdin, "{cmd}").expect("to the peer");
        let text = self.expect(answer, timeout);
        serde_json::from_str(&text).unwrap_or(serde_json::Value::String(text))
    }

    fn signal(&self, sig: i32) {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.child.id() as i32, sig) };
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        self.signal(libc::SIGCONT);
        let _ = writeln!(self.stdin, "quit");
        std::thread::sleep(Duration::from_millis(200));
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn hz(report: &serde_json::Value, part: &str, key_part: &str) -> f64 {
    report[part]
        .as_object()
        .and_then(|m| m.iter().find(|(k, _)| k.contains(key_part)))
        .and_then(|(_, v)| v["hz"].as_f64())
        .unwrap_or(0.0)
}

#[test]
fn a_remote_peer_in_another_namespace_reads_decodes_and_sends_a_goal() {
    // SAFETY: geteuid has no failure mode.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("SKIP: not root: no network namespaces");
        return;
    }
    let Some(py) = python() else {
        eprintln!(
            "SKIP: no Python with `zenoh` and `rosbags` (pip install eclipse-zenoh==1.10.2 \
             rosbags; set TOUCHPLAN_PYTHON)"
        );
        return;
    };
    let link = match VethLink::create() {
        Ok(l) => l,
        Err(e) => {
            eprintln!("SKIP: no veth pair between namespaces here ({e})");
            return;
        }
    };
    let sb = Sandbox::new("bridgeveth");
    let ns = sb.namespace.clone();
    let port = free_port_on(link.here_addr());
    let endpoint = format!("tcp/{}:{port}", link.here_addr());
    let root = repo_root();
    // A slow link: small socket buffers on both sides, so that a stopped peer backs the
    // bridge's Zenoh queue up within seconds (the default buffers take megabytes).
    let zenoh_file = sb.dir.join("zenoh.json5");
    std::fs::write(
        &zenoh_file,
        "{ transport: { link: { tcp: { so_sndbuf: 16384, so_rcvbuf: 16384 } } } }",
    )
    .expect("zenoh config");
    let config = sb.dir.join("bridge.toml");
    std::fs::write(
        &config,
        format!(
            r#"poll_us = 200
[zenoh]
listen = ["{endpoint}"]
config = "{zenoh_file}"
[ros2]
urdf = "{urdf}"
[[publish]]
topic = "joint_state"
ros2 = "/joint_states"
rate_hz = 0
queue = 64
[[publish]]
topic = "contact_force"
ros2 = "/contact_force"
rate_hz = 100
[[publish]]
topic = "planner_status"
ros2 = "/tip"
rate_hz = 50
[goals]
enabled = true
ros2 = "/goal_point"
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

    // 1. Without the bridge.
    let without = measure(&js, &cmds, Duration::from_secs(3));

    // 2. The bridge, and the remote peer reading everything.
    let mut cmd = p.sb.command("touchplan-bridge");
    cmd.arg("--config").arg(&config);
    p.sb.spawn("bridge", cmd);
    let prefix = format!("touchplan/{}", ns.as_str());
    let mut c = link.command(&py);
    c.arg(root.join("tests/python/zenoh_peer.py"))
        .args([
            "--connect",
            &endpoint,
            "--prefix",
            &prefix,
            "--rcvbuf",
            "16384",
        ])
        .args([
            "--expect",
            "/ethercat/joint_state",
            "--expect",
            "/filter/contact_force",
        ])
        .args(["--expect", "JointState_", "--expect", "WrenchStamped_"])
        .args(["--expect", "PointStamped_"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped());
    let mut child = c.spawn().expect("the remote peer");
    let (tx, rx) = channel();
    let out = child.stdout.take().expect("stdout");
    std::thread::spawn(move || {
        for l in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(l).is_err() {
                break;
            }
        }
    });
    let stdin = child.stdin.take().expect("stdin");
    let mut peer = Peer {
        child,
        stdin,
        lines: rx,
    };
    peer.expect("READY", Duration::from_secs(90));
    peer.ask("reset", "OK", Duration::from_secs(5));
    let with = measure(&js, &cmds, Duration::from_secs(4));
    let remote = peer.ask("report", "REPORT", Duration::from_secs(5));

    // 3. The peer stopped for 5 s.
    let before = bridge_status(&p.node, &ns).expect("bridge/status");
    peer.signal(libc::SIGSTOP);
    let stopped = measure(&js, &cmds, Duration::from_secs(5));
    let during = bridge_status(&p.node, &ns).expect("bridge/status");
    peer.signal(libc::SIGCONT);

    let lat = &remote["latency_us"];
    eprintln!("loop without the bridge: {without}");
    eprintln!("loop with the bridge and its remote peer: {with}");
    eprintln!(
        "loop with the remote peer SIGSTOPped: {stopped}; the bridge meanwhile: {} published, {} \
         dropped",
        during.published - before.published,
        during.dropped - before.dropped
    );
    eprintln!(
        "remote peer over the veth: JSON joint states {:.0} Hz (all, configured full rate), \
         contact forces {:.0} Hz (100), CDR JointState {:.0} Hz, WrenchStamped {:.0} Hz, \
         PointStamped {:.0} Hz (50); stamp -> remote receipt p50 {} us p99 {} us max {} us \
         ({} samples)",
        hz(&remote, "json", "/ethercat/joint_state"),
        hz(&remote, "json", "/filter/contact_force"),
        hz(&remote, "cdr", "JointState_"),
        hz(&remote, "cdr", "WrenchStamped_"),
        hz(&remote, "cdr", "PointStamped_"),
        lat["p50"],
        lat["p99"],
        lat["max"],
        lat["n"]
    );
    let check_loop = |f: &Figures, what: &str| {
        assert!(
            f.rate() > 0.95 * without.rate(),
            "the loop slowed down {what}: {f} vs {without}"
        );
        assert!(
            (f.p50_us - without.p50_us).abs() < 0.1 * without.p50_us,
            "the loop's period changed {what}: {f} vs {without}"
        );
    };
    check_loop(&with, "with the bridge");
    check_loop(&stopped, "with the remote peer stopped");
    assert!(
        during.dropped > before.dropped,
        "the stopped peer caused no counted drop: {during:?}"
    );

    // Rates: the JSON joint states at the loop's own rate (every one), the others at theirs.
    let js_hz = hz(&remote, "json", "/ethercat/joint_state");
    assert!(
        js_hz > 0.8 * with.rate(),
        "JSON joint states at {js_hz:.0} Hz over the veth; the loop ran at {:.0} Hz: {remote:#}",
        with.rate()
    );
    let cf_hz = hz(&remote, "json", "/filter/contact_force");
    assert!(
        (60.0..=110.0).contains(&cf_hz),
        "contact forces at {cf_hz:.0} Hz, configured 100"
    );
    let tip_hz = hz(&remote, "cdr", "PointStamped_");
    assert!(
        (30.0..=55.0).contains(&tip_hz),
        "tip points at {tip_hz:.0} Hz, configured 50"
    );
    assert!(
        hz(&remote, "cdr", "JointState_") > 0.8 * with.rate(),
        "CDR joint states: {remote:#}"
    );
    assert!(lat["n"].as_u64().unwrap_or(0) > 1000, "{remote:#}");
    assert_eq!(
        remote["errors"].as_array().map_or(0, Vec::len),
        0,
        "the remote peer could not decode: {:#}",
        remote["errors"]
    );

    // Decoded by rosbags: the JointState has the URDF's joints by name, finite values, the
    // base frame; it matches the JSON's count.
    let jsm = &remote["examples"]["sensor_msgs/msg/JointState"];
    let json_js = &remote["examples"]["json_joint_state"];
    let n = json_js["count"].as_u64().expect("count") as usize;
    let names: Vec<&str> = jsm["name"]
        .as_array()
        .expect("name")
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    assert_eq!(names.len(), n, "{jsm:#}");
    let urdf = std::fs::read_to_string(root.join("config/robot/crops9.urdf")).expect("urdf");
    for name in &names {
        assert!(
            urdf.contains(&format!("joint name=\"{name}\"")),
            "{name} is no joint of the URDF"
        );
    }
    for field in ["position", "velocity"] {
        let v = jsm[field].as_array().expect(field);
        assert_eq!(v.len(), n, "{field}: {jsm:#}");
        assert!(v.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)));
    }
    assert_eq!(jsm["frame_id"], "base_link");
    assert!(jsm["stamp_ns"].as_u64().unwrap_or(0) > 0, "{jsm:#}");
    let wrench = &remote["examples"]["geometry_msgs/msg/WrenchStamped"];
    assert!(
        wrench["force"].as_array().is_some_and(
            |f| f.len() == 3 && f.iter().all(|x| x.as_f64().is_some_and(f64::is_finite))
        ),
        "{wrench:#}"
    );

    // 4. A goal from the other namespace (rosbags' PointStamped on the key the liveliness
    // token names): accepted, done, and the tip there.
    let status = topics::PLANNER_STATUS
        .subscriber(&p.node, &ns, 16)
        .expect("planner status");
    let w0 = until(Duration::from_secs(5), || status.latest().ok().flatten())
        .expect("planner status")
        .w;
    let end = [w0[0], w0[1], w0[2] + 0.03];
    let goal = peer.ask(
        &format!("goal {} {} {}", end[0], end[1], end[2]),
        "GOAL",
        Duration::from_secs(40),
    );
    eprintln!("remote goal: {goal}");
    if let Some(b) = bridge_status(&p.node, &ns) {
        eprintln!(
            "bridge: {} remote writes ({} rejected), {} goals relayed, {} acks",
            b.remote_writes, b.rejected, b.goals_relayed, b.acks
        );
    }
    assert!(goal["acks_s"]["accepted"].is_number(), "{goal:#}");
    assert!(goal["acks_s"]["done"].is_number(), "{goal:#}");
    let done = until(Duration::from_secs(5), || {
        status
            .latest()
            .ok()
            .flatten()
            .filter(|s| s.goal_id == goal["goal_id"].as_u64().unwrap_or(0))
    })
    .expect("the planner's status of the remote goal");
    let err = (0..3)
        .map(|i| (done.w[i] - end[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(err < 5e-3, "the tip is {err} m from the remote goal");

    drop(peer);
    drop((status, js, cmds));
    let st = p.sb.terminate("bridge", Duration::from_secs(5));
    assert!(st.is_some_and(|s| s.success()), "bridge exit: {st:?}");
    eprintln!("{}", p.stop().summary());
    drop(link);
}
