//! The bridge's network side alone (no iceoryx2): a second Zenoh session on localhost writes
//! to the bridge's namespace. With goals off every write is refused, counted and answered; with
//! goals on a valid TaskGoal reaches the stage thread's queue and a malformed one is refused
//! with its reason; a write to any other key stays refused.

use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};
use touchplan_bridge::config::{GoalsConfig, Ros2Config, ZenohConfig};
use touchplan_bridge::counters::Counters;
use touchplan_bridge::network::{self, GoalIn, NetSetup};
use touchplan_bridge::{outbound, session};
use zenoh::Wait;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

fn until<T>(d: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let t0 = Instant::now();
    while t0.elapsed() < d {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

struct Bridge {
    counters: Arc<Counters>,
    goals: mpsc::Receiver<GoalIn>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    endpoint: String,
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn bridge(ns: &str, goals: GoalsConfig) -> Bridge {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let zc = ZenohConfig {
        listen: vec![endpoint.clone()],
        ..Default::default()
    };
    let counters = Arc::new(Counters::new(Vec::new()));
    let (queue, rx) = outbound::out_queue(Vec::new(), Vec::new(), counters.clone());
    let (goal_tx, goal_rx) = mpsc::sync_channel(goals.queue);
    let stop = Arc::new(AtomicBool::new(false));
    let thread = network::spawn(NetSetup {
        zenoh: session::zenoh_config(&zc).expect("config"),
        express: true,
        congestion: zenoh::qos::CongestionControl::Block,
        namespace: ns.into(),
        outputs: Vec::new(),
        ros2: Ros2Config::default(),
        joint_names: Vec::new(),
        goals,
        counters: counters.clone(),
        rx,
        queue,
        goal_tx,
        stop: stop.clone(),
    })
    .expect("network thread");
    until(Duration::from_secs(10), || {
        counters.session_open.load(Relaxed).then_some(())
    })
    .expect("the bridge's session did not open");
    Bridge {
        counters,
        goals: goal_rx,
        stop,
        thread: Some(thread),
        endpoint,
    }
}

fn peer(endpoint: &str) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
        ("listen/endpoints", "[]".into()),
        ("scouting/multicast/enabled", "false".into()),
    ] {
        c.insert_json5(k, &v).expect("config");
    }
    zenoh::open(c).wait().expect("peer session")
}

fn acks(
    s: &zenoh::Session,
    ns: &str,
) -> (
    Arc<Mutex<Vec<serde_json::Value>>>,
    zenoh::pubsub::Subscriber<()>,
) {
    let got = Arc::new(Mutex::new(Vec::new()));
    let g = got.clone();
    let sub = s
        .declare_subscriber(format!("touchplan/{ns}/planner/goal_ack/**"))
        .callback(move |smp| {
            let v = serde_json::from_slice(&smp.payload().to_bytes()).expect("ack JSON");
            g.lock().expect("lock").push(v);
        })
        .wait()
        .expect("ack subscriber");
    (got, sub)
}

/// Puts until the bridge has seen `n` remote writes (the peers need a moment to meet).
fn put_until_seen(s: &zenoh::Session, b: &Bridge, key: &str, payload: &str, n: u64) {
    until(Duration::from_secs(10), || {
        if b.counters.remote_writes.load(Relaxed) >= n {
            return Some(());
        }
        s.put(key, payload).wait().expect("put");
        std::thread::sleep(Duration::from_millis(100));
        (b.counters.remote_writes.load(Relaxed) >= n).then_some(())
    })
    .unwrap_or_else(|| panic!("the bridge never saw the write on {key}"));
}

/// A TaskGoal in the registry's JSON form (what `touchplan topic echo task_goal` prints).
fn goal_json() -> String {
    use touchplan_ipc::{TaskGoal, registry, topics};
    let mut g = TaskGoal {
        goal_id: 42,
        count: 1,
        max_speed: 0.05,
        ..Default::default()
    };
    g.waypoints[0] = [0.1, 0.2, 0.3];
    let t = registry::info(&topics::TASK_GOAL).expect("registry");
    registry::RawSample::new(t, &g)
        .expect("sample")
        .to_json()
        .to_string()
}

#[test]
fn with_goals_off_every_remote_write_is_refused_counted_and_answered() {
    let b = bridge("rw-off", GoalsConfig::default());
    let s = peer(&b.endpoint);
    let (got, _sub) = acks(&s, "rw-off");
    put_until_seen(
        &s,
        &b,
        "touchplan/rw-off/planner/goal",
        r#"{"goal_id": 9}"#,
        1,
    );
    let ack = until(Duration::from_secs(5), || {
        got.lock()
            .expect("lock")
            .iter()
            .find(|a| a["goal_id"] == 9)
            .cloned()
    })
    .expect("no answer to the refused goal");
    assert_eq!(ack["status"], "rejected");
    assert!(
        ack["reason"]
            .as_str()
            .is_some_and(|r| r.contains("not enabled")),
        "{ack}"
    );
    put_until_seen(&s, &b, "touchplan/rw-off/ethercat/joint_command", "{}", 2);
    assert!(b.counters.rejected_not_writable.load(Relaxed) >= 2);
    assert_eq!(
        b.counters.rejected(),
        b.counters.remote_writes.load(Relaxed)
    );
    assert!(
        b.goals.try_recv().is_err(),
        "a refused goal reached the stage"
    );
    let _ = s.close().wait();
}

#[test]
fn with_goals_on_a_valid_goal_is_relayed_and_a_bad_one_refused() {
    let goals = GoalsConfig {
        enabled: true,
        ..Default::default()
    };
    let b = bridge("rw-on", goals);
    let s = peer(&b.endpoint);
    let (got, _sub) = acks(&s, "rw-on");
    // Malformed: a string where a number goes.
    put_until_seen(
        &s,
        &b,
        "touchplan/rw-on/planner/goal",
        r#"{"goal_id": 5, "count": "one"}"#,
        1,
    );
    let ack = until(Duration::from_secs(5), || {
        got.lock()
            .expect("lock")
            .iter()
            .find(|a| a["goal_id"] == 5)
            .cloned()
    })
    .expect("no answer to the malformed goal");
    assert_eq!(ack["status"], "rejected", "{ack}");
    assert_eq!(b.counters.rejected_malformed.load(Relaxed), 1);
    // Valid: handed to the stage thread as is.
    let n = b.counters.remote_writes.load(Relaxed) + 1;
    put_until_seen(&s, &b, "touchplan/rw-on/planner/goal", &goal_json(), n);
    let g = b
        .goals
        .recv_timeout(Duration::from_secs(5))
        .expect("the goal did not reach the stage thread");
    assert_eq!(g.goal.goal_id, 42);
    assert_eq!(g.goal.count, 1);
    assert_eq!(g.goal.waypoints[0], [0.1, 0.2, 0.3]);
    // Any other key stays read-only.
    let n = b.counters.remote_writes.load(Relaxed) + 1;
    put_until_seen(&s, &b, "touchplan/rw-on/planner/status", "{}", n);
    assert!(b.counters.rejected_not_writable.load(Relaxed) >= 1);
    let _ = s.close().wait();
}
