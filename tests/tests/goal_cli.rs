//! `touchplan goal` against the running pipeline: a good goal prints `accepted` with its id
//! (exit 0), a refused one prints the reason (exit 1), `--wait` prints the progress and returns
//! once the goal is done (exit 0, the tip at the end point), and without a planner it fails at
//! once naming what to check (exit 2). `touchplan up --demo` moves the arm by itself, and with
//! `--view` serves the live view until it stops.

use std::process::Output;
use std::time::{Duration, Instant};
use touchplan_ipc::*;
use touchplan_tests::{Pipeline, STAGES, Sandbox, until};

fn goal(p: &Pipeline, args: &[&str]) -> (i32, String, String) {
    let out: Output =
        p.sb.command("touchplan")
            .arg("goal")
            .args(args)
            .output()
            .expect("touchplan goal");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The goal id of an `accepted` / `refused` line.
fn id_of(line: &str) -> u64 {
    line.split_whitespace()
        .nth(1)
        .and_then(|t| t.trim_end_matches(':').parse().ok())
        .unwrap_or_else(|| panic!("no goal id in {line:?}"))
}

fn fmt(v: f64) -> String {
    format!("{v:.4}")
}

#[test]
fn goal_prints_the_acknowledgement_and_waits_until_done() {
    let p = Pipeline::up("goal-cli");
    let status = topics::PLANNER_STATUS
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("status");
    let w0 = until(Duration::from_secs(10), || status.latest().expect("rx"))
        .expect("no planner status")
        .w_d;

    // Refused: below the mounting plane.
    let (code, out, err) = goal(&p, &["0.8", "0.0", "-0.2"]);
    assert_eq!(code, 1, "stdout {out:?} stderr {err:?}");
    let line = out.lines().next().expect("an answer");
    assert!(
        line.starts_with("goal ") && line.contains("refused: outside_workspace"),
        "{out}"
    );
    let refused = id_of(line);
    let s = status.latest().expect("rx").expect("status");
    assert_eq!(
        s.refused_goal_id, refused,
        "the printed id is the refused one"
    );

    // Accepted, not waited for.
    let (x, y, z) = (fmt(w0[0]), fmt(w0[1]), fmt(w0[2] + 0.02));
    let (code, out, err) = goal(&p, &[&x, &y, &z, "--speed", "0.05"]);
    assert_eq!(code, 0, "stdout {out:?} stderr {err:?}");
    let line = out.lines().next().expect("an answer");
    assert!(line.contains("accepted"), "{out}");
    let accepted = id_of(line);
    assert_ne!(accepted, refused);
    let s = until(Duration::from_secs(2), || {
        status
            .latest()
            .expect("rx")
            .filter(|s| s.goal_id == accepted)
    })
    .expect("the planner follows the printed id");
    assert_ne!(s.goal_state, GoalState::None as u32);

    // Accepted with a via point, waited for until done.
    let via = format!("{},{},{}", fmt(w0[0]), fmt(w0[1] - 0.03), fmt(w0[2] + 0.02));
    let (x, y, z) = (fmt(w0[0]), fmt(w0[1] - 0.03), fmt(w0[2]));
    let t0 = Instant::now();
    let (code, out, err) = goal(
        &p,
        &[&x, &y, &z, "--via", &via, "--speed", "0.08", "--wait"],
    );
    let took = t0.elapsed();
    assert_eq!(code, 0, "stdout {out:?} stderr {err:?}");
    let lines: Vec<&str> = out.lines().collect();
    assert!(lines[0].contains("accepted: 2 way-point(s)"), "{out}");
    let waited = id_of(lines[0]);
    assert!(
        lines.iter().any(|l| l.contains('%')),
        "no progress lines: {out}"
    );
    let last = lines.last().expect("lines");
    assert!(
        last.starts_with(&format!("goal {waited} done")) && last.contains("2 way-point(s) reached"),
        "{out}"
    );
    // Returned when done: the planner reports the goal done, the tip at its end point.
    let s = status.latest().expect("rx").expect("status");
    assert_eq!(s.goal_id, waited);
    assert_eq!(s.goal_state, GoalState::Done as u32, "{out}");
    let end = [w0[0], w0[1] - 0.03, w0[2]];
    let d = (0..3)
        .map(|i| (s.w[i] - end[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(d < 5e-3, "the tip is {d} m from the end point after --wait");
    eprintln!("--wait returned after {:.2} s:\n{out}", took.as_secs_f64());
    drop(status);
    p.stop().assert_clean();
}

#[test]
fn goal_without_a_planner_fails_at_once_naming_what_to_check() {
    let sb = Sandbox::new("goal-none");
    // Built (on first use) before the clock starts.
    let mut cmd = sb.command("touchplan");
    let t0 = Instant::now();
    let out = cmd
        .args(["goal", "0.5", "0", "1", "--timeout", "60"])
        .output()
        .expect("touchplan goal");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("no planner answered")
            && err.contains(sb.namespace.as_str())
            && err.contains("TOUCHPLAN_IOX2_ROOT")
            && err.contains("planner/status"),
        "{err}"
    );
    // It does not wait for the acknowledgement timeout when there is no planner at all.
    let took = t0.elapsed();
    assert!(
        took < Duration::from_secs(60),
        "waited {took:?}, the whole acknowledgement timeout"
    );
    // A goal that cannot be sent at all is refused before any connection.
    let out = sb
        .command("touchplan")
        .args(["goal", "0.5", "0", "1", "--speed", "-1"])
        .output()
        .expect("touchplan goal");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("speed -1"));
}

/// The port of the `ws://host:PORT` the live view printed into `log`.
fn view_port(log: &std::path::Path) -> Option<u16> {
    let text = std::fs::read_to_string(log).ok()?;
    let rest = &text[text.find("ws://")? + 5..];
    rest.split_whitespace()
        .next()?
        .rsplit(':')
        .next()?
        .parse()
        .ok()
}

/// Whether a WebSocket handshake with the Foxglove subprotocol succeeds on `port`.
fn foxglove_handshake(port: u16) -> bool {
    use std::io::{Read, Write};
    let Ok(mut s) = std::net::TcpStream::connect(("127.0.0.1", port)) else {
        return false;
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
    let req = "GET / HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\n\
               Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
               Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n";
    if s.write_all(req.as_bytes()).is_err() {
        return false;
    }
    let mut buf = [0u8; 512];
    let n = s.read(&mut buf).unwrap_or(0);
    let head = String::from_utf8_lossy(&buf[..n]).to_lowercase();
    head.starts_with("http/1.1 101")
        && head.contains("sec-websocket-protocol: foxglove.websocket.v1")
}

#[test]
fn up_with_demo_moves_the_arm() {
    // With --view too: the live view runs beside the pipeline and ends with it.
    let sb = Sandbox::new("goal-demo");
    let out = sb.dir.join("up.out");
    let file = std::fs::File::create(&out).expect("stdout file");
    let p = Pipeline::launch_with(sb, "config/launch/sim.toml", &STAGES, |c| {
        c.args(["--demo", "--view", "--view-port", "0"])
            .stdout(file);
    });
    let port =
        until(Duration::from_secs(20), || view_port(&out)).expect("the view printed no port");
    assert!(
        foxglove_handshake(port),
        "no Foxglove WebSocket on port {port}"
    );
    let status = topics::PLANNER_STATUS
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("status");
    let first = until(Duration::from_secs(20), || {
        status
            .latest()
            .expect("rx")
            .filter(|s| s.goal_state == GoalState::Active as u32)
    })
    .expect("the demo goal was not accepted");
    let moved = until(Duration::from_secs(20), || {
        status.latest().expect("rx").filter(|s| {
            let d = (0..3).map(|i| (s.w[i] - first.w[i]).powi(2)).sum::<f64>();
            s.goal_id == first.goal_id && d.sqrt() > 0.03
        })
    });
    assert!(
        moved.is_some(),
        "the arm did not move 3 cm along the demo goal"
    );
    drop(status);
    p.stop().assert_clean();
    let closed = until(Duration::from_secs(5), || {
        std::net::TcpStream::connect(("127.0.0.1", port))
            .is_err()
            .then_some(())
    });
    assert!(closed.is_some(), "the live view outlived touchplan up");
}
