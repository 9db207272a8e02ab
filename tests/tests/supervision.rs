//! Supervision: a stopped (SIGSTOP) stage is detected through its silent heartbeat, killed and
//! restarted, and the pipeline runs again; a stage that crashes at start every time is restarted
//! up to its limit, then the supervisor cuts power and gives up with a clear report.

use std::collections::HashMap;
use std::time::{Duration, Instant};
use touchplan_ipc::*;
use touchplan_runtime::testing::wait_for_running;
use touchplan_tests::{Pipeline, STAGES, Sandbox, alive, repo_root, until};

fn beats(node: &IoxNode, ns: &Namespace) -> Subscriber<Heartbeat> {
    topics::HEARTBEAT.subscriber(node, ns, 256).expect("hb")
}

fn running(last: &HashMap<String, Heartbeat>, stage: &str) -> Option<u32> {
    last.get(stage)
        .filter(|b| {
            matches!(
                StageState::from_code(b.state),
                Some(StageState::Running | StageState::Degraded)
            )
        })
        .map(|b| b.pid)
}

#[test]
fn a_stopped_stage_is_killed_and_restarted() {
    let p = Pipeline::up("sigstop");
    let hb = beats(&p.node, &p.sb.namespace);
    let mut last: HashMap<String, Heartbeat> = HashMap::new();
    let drain = |last: &mut HashMap<String, Heartbeat>| {
        hb.for_each(|b| {
            last.insert(b.stage_name().to_string(), *b);
        })
        .expect("rx");
    };
    let old = p.pid("filter");

    // SAFETY: stopping our grandchild (the filter stage).
    unsafe { libc::kill(old as i32, libc::SIGSTOP) };
    let t0 = Instant::now();
    let new = until(Duration::from_secs(20), || {
        drain(&mut last);
        running(&last, "filter").filter(|pid| *pid != old)
    })
    .expect("the stopped filter was not replaced");
    eprintln!(
        "SIGSTOP of filter (pid {old}) -> new filter (pid {new}) Running after {:?}",
        t0.elapsed()
    );
    assert!(
        until(Duration::from_secs(5), || (!alive(old)).then_some(())).is_some(),
        "the stopped instance was not killed"
    );
    // The pipeline runs again: the planner's commands reach the drives.
    let joints = topics::JOINT_STATE
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("js");
    let js = until(Duration::from_secs(10), || {
        joints
            .latest()
            .expect("rx")
            .filter(|js| js.flags & JointState::HOLDING == 0 && js.cmd_cycle + 3 >= js.header.cycle)
    });
    assert!(js.is_some(), "commands did not return after the restart");
    drop((joints, hb));
    eprintln!("{}", p.stop().summary());
}

#[test]
fn a_stage_that_always_crashes_is_given_up_and_power_is_cut() {
    let sb = Sandbox::new("crashloop");
    let launch = sb.dir.join("crash.toml");
    std::fs::write(
        &launch,
        format!("root = {:?}\n", repo_root().display().to_string())
            + r#"
[power]
timeout_ms = 50
refresh_ms = 10

[[stage]]
name = "sim"
command = "touchplan-sim"
args = ["--config", "config/sim/default.toml"]

[[stage]]
name = "broken"
command = "/bin/false"
max_restarts = 3
restart_window_s = 30.0
backoff_ms = 5
"#,
    )
    .expect("write launch");
    let node = sb.node("test");
    let relay = topics::RELAY_STATE
        .subscriber(&node, &sb.namespace, 16)
        .expect("relay");
    let mut up = sb.command("touchplan");
    up.arg("up").arg(&launch).current_dir(repo_root());
    up.stderr(std::process::Stdio::piped());
    let out = up.output().expect("run touchplan up");
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "touchplan up succeeded with a broken stage"
    );
    assert!(
        log.contains("stage broken failed again") && log.contains("after 3 restarts"),
        "no clear report:\n{log}"
    );
    assert_eq!(log.matches("restarting").count(), 3, "restarts:\n{log}");
    // The relay was never energized.
    let mut energized = false;
    relay
        .for_each(|r| energized |= r.energized != 0)
        .expect("rx");
    assert!(!energized, "power was on");
    drop(relay);
    drop(node);
    let left = sb.leftovers();
    assert!(left.is_empty(), "left behind: {left:#?}");
}

/// The output topic that shows a stage's new instance at work: its sequence numbers start again.
fn first_new_output(
    node: &IoxNode,
    ns: &Namespace,
    stage: &str,
) -> Box<dyn FnMut() -> Option<u64>> {
    macro_rules! watcher {
        ($topic:expr) => {{
            let sub = $topic.subscriber(node, ns, 64).expect("sub");
            // The old instance's newest sequence number (wait until the new subscriber is
            // connected and has seen one).
            let mut last = 0u64;
            until(Duration::from_secs(10), || {
                sub.for_each(|s| last = s.header.seq).expect("rx");
                (last > 0).then_some(())
            })
            .expect("no output of the running stage");
            Box::new(move || {
                let mut restarted = None;
                sub.for_each(|s| {
                    if s.header.seq < last && restarted.is_none() {
                        restarted = Some(s.header.t_produced_ns);
                    }
                    last = s.header.seq;
                })
                .expect("rx");
                restarted
            })
        }};
    }
    match stage {
        "tactile" => watcher!(topics::TACTILE),
        "filter" => watcher!(topics::CONTACT_FORCE),
        "planner" => watcher!(topics::JOINT_COMMAND),
        other => panic!("no output topic for {other}"),
    }
}

#[test]
fn kill_9_of_each_non_critical_stage_restarts_it_while_the_robot_is_held() {
    let mut p = Pipeline::up("kill9");
    let joints = topics::JOINT_STATE
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("js");
    // A random order and random moments; the seed prints, so a failure reproduces.
    let seed = std::env::var("TOUCHPLAN_TEST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| monotonic_ns() % 1_000_000);
    eprintln!("seed {seed} (TOUCHPLAN_TEST_SEED={seed} repeats this run)");
    let mut rng = seed;
    let mut next = move |n: u64| {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (rng >> 33) % n
    };
    // TOUCHPLAN_FAULT_ROUNDS=N runs N rounds (the long version: see docs/testing.md); each
    // round hits every non-critical stage once, in random order, with kill -9 or (from the
    // second round on, at random) SIGSTOP.
    let rounds: u64 = std::env::var("TOUCHPLAN_FAULT_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let peak = |joints: &Subscriber<JointState>| {
        let mut p: f64 = 0.0;
        joints
            .for_each(|js| {
                for v in &js.velocity[..js.count as usize] {
                    p = p.max(v.abs());
                }
            })
            .expect("rx");
        p
    };
    let mut results: Vec<(&str, &str, f64)> = Vec::new();
    // The restart intensity of sim.toml (3 restarts within 10 s, then the supervisor gives up by
    // design): a stage is hit again only when its third-last hit is more than 10 s ago.
    let window = Duration::from_millis(10_500);
    let mut hits: HashMap<&str, Vec<Instant>> = HashMap::new();
    for round in 0..rounds {
        let mut order = vec!["tactile", "filter", "planner"];
        for i in (1..order.len()).rev() {
            order.swap(i, next(i as u64 + 1) as usize);
        }
        for stage in order {
            std::thread::sleep(Duration::from_millis(100 + next(500)));
            let (kind, sig) = if round > 0 && next(2) == 1 {
                ("SIGSTOP", libc::SIGSTOP)
            } else {
                ("kill -9", libc::SIGKILL)
            };
            let h = hits.entry(stage).or_default();
            if h.len() >= 3 {
                let third_last = h[h.len() - 3];
                std::thread::sleep(window.saturating_sub(third_last.elapsed()));
            }
            h.push(Instant::now());
            let old = p.pid(stage);
            let mut watch = first_new_output(&p.node, &p.sb.namespace, stage);
            let peak_before = peak(&joints);
            let t_kill = monotonic_ns();
            // SAFETY: signalling our grandchild (a stage).
            unsafe { libc::kill(old as i32, sig) };
            let mut peak_during: f64 = 0.0;
            let first = until(Duration::from_secs(20), || {
                peak_during = peak_during.max(peak(&joints));
                watch()
            })
            .unwrap_or_else(|| panic!("round {round}: no output from a new {stage} after {kind}"));
            let ms = first.saturating_sub(t_kill) as f64 / 1e6;
            eprintln!(
                "round {round}: {kind} {stage} -> first sample of the new {stage} after {ms:.1} ms; peak joint speed before {peak_before:.4}, while away {peak_during:.4}"
            );
            results.push((kind, stage, ms));
            // A spike is a jump, not the encoder's quantization and the drives' lag (the long
            // run once saw 0.0011759 after 0.0011742 rad/s: 2e-6, a tenth of a count per ms).
            assert!(
                peak_during <= peak_before * 1.05 + 1e-4,
                "velocity spike while {stage} was away: {peak_during} > {peak_before}"
            );
            let gone = until(Duration::from_secs(5), || (!alive(old)).then_some(()));
            assert!(gone.is_some(), "old {stage} alive after {kind}");
            p.wait_running(&STAGES, Duration::from_secs(20));
            assert_ne!(p.pid(stage), old);
        }
    }
    for kind in ["kill -9", "SIGSTOP"] {
        let mut v: Vec<f64> = results
            .iter()
            .filter(|r| r.0 == kind)
            .map(|r| r.2)
            .collect();
        if v.is_empty() {
            continue;
        }
        v.sort_by(f64::total_cmp);
        eprintln!(
            "{kind}: {} faults, all survived; time to the new instance's first sample p50 {:.1} ms, max {:.1} ms",
            v.len(),
            v[v.len() / 2],
            v[v.len() - 1]
        );
        eprintln!(
            "FAULT kind={} injected={} survived={} lost=nothing",
            kind.replace(' ', ""),
            v.len(),
            v.len()
        );
    }
    // Power stayed on throughout: non-critical stages do not cut it.
    let inv = p.invariants();
    let (on, _) = inv
        .relay_change_after(0, true)
        .expect("power never came on");
    assert!(
        inv.relay_change_after(on, false).is_none(),
        "power was cut by a non-critical stage: {:?}",
        inv.relay
    );
    drop(joints);
    eprintln!("{}", p.stop().summary());
}

#[test]
fn kill_9_of_the_ethercat_stage_cuts_power() {
    let p = Pipeline::up("kill9ec");
    let (on, _) = p
        .wait_relay(0, true, Duration::from_secs(10))
        .expect("power never came on");
    let old = p.pid("ethercat");
    let t_kill = monotonic_ns();
    // SAFETY: killing our grandchild (the ethercat stage).
    unsafe { libc::kill(old as i32, libc::SIGKILL) };
    let (off, reason) = p
        .wait_relay(on, false, Duration::from_secs(5))
        .expect("power was not cut");
    eprintln!(
        "kill -9 ethercat -> relay off after {:.1} ms (reason {reason})",
        off.saturating_sub(t_kill) as f64 / 1e6,
    );
    // Power stays off (latched) although the ethercat stage is restarted.
    let mut last = HashMap::new();
    let hb = beats(&p.node, &p.sb.namespace);
    let back = until(Duration::from_secs(20), || {
        hb.for_each(|b| {
            last.insert(b.stage_name().to_string(), *b);
        })
        .expect("rx");
        running(&last, "ethercat").filter(|pid| *pid != old)
    });
    assert!(back.is_some(), "the ethercat stage was not restarted");
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        p.invariants().relay_change_after(off + 1, true).is_none(),
        "power came back after a critical failure"
    );
    drop(hb);
    eprintln!("{}", p.stop().summary());
}

#[test]
fn kill_9_of_the_supervisor_drops_the_relay_and_no_stage_survives() {
    let mut sb = Sandbox::new("kill9sup");
    // The relay outside the supervisor (as on the robot: a hardware relay): the sim runs on its
    // own, the supervisor launches the rest.
    let mut sim = sb.command("touchplan-sim");
    sim.args(["--config", "config/sim/default.toml"]);
    sb.spawn("sim", sim);
    let launch = sb.dir.join("nosim.toml");
    let text = touchplan_tests::shipped_launch("config/launch/sim.toml")
        .replace(
            "[[stage]]\nname = \"sim\"\ncommand = \"touchplan-sim\"\nargs = [\"--config\", \"config/sim/default.toml\"]\ncritical = true\n",
            "",
        );
    assert!(!text.contains("name = \"sim\""), "sim stage not removed");
    std::fs::write(&launch, text).expect("write launch");
    let mut up = sb.command("touchplan");
    up.arg("up").arg(&launch);
    let sup = sb.spawn("supervisor", up);
    let node = sb.node("test");
    let all = wait_for_running(&node, &sb.namespace, &STAGES, Duration::from_secs(120))
        .expect("the pipeline did not reach Running");
    let relay = topics::RELAY_STATE
        .subscriber(&node, &sb.namespace, 64)
        .expect("relay");
    until(Duration::from_secs(10), || {
        relay.latest().expect("rx").filter(|r| r.energized != 0)
    })
    .expect("power never came on");
    let t_kill = monotonic_ns();
    // SAFETY: killing our child (the supervisor).
    unsafe { libc::kill(sup as i32, libc::SIGKILL) };
    let off = until(Duration::from_secs(5), || {
        relay.latest().expect("rx").filter(|r| r.energized == 0)
    })
    .expect("the relay did not drop");
    let after_ms = off.header.t_produced_ns.saturating_sub(t_kill) as f64 / 1e6;
    eprintln!(
        "kill -9 supervisor -> relay dropped after {after_ms:.1} ms (sim.toml: timeout 100 ms; reason {})",
        off.reason
    );
    assert_eq!(off.reason, RelayState::CUT_TIMEOUT, "{off:?}");
    for stage in ["ethercat", "tactile", "filter", "planner"] {
        let pid = running(&all, stage).expect("pid");
        let gone = until(Duration::from_secs(2), || {
            // SAFETY: signal 0 checks existence only.
            (unsafe { libc::kill(pid as i32, 0) } != 0).then_some(())
        });
        assert!(
            gone.is_some(),
            "{stage} (pid {pid}) outlived the supervisor"
        );
    }
    // The killed processes left their iceoryx2 files; the next `touchplan up` removes them and
    // starts.
    assert!(!sb.leftovers().is_empty(), "kill -9 left no files?");
    let mut up = sb.command("touchplan");
    up.arg("up").arg(&launch);
    sb.spawn("supervisor2", up);
    wait_for_running(&node, &sb.namespace, &STAGES, Duration::from_secs(60))
        .expect("the next touchplan up did not reach Running");
    let st = sb
        .terminate("supervisor2", Duration::from_secs(10))
        .expect("second supervisor did not stop");
    assert!(st.success(), "{st}");
    drop((relay, node));
    sb.terminate("sim", Duration::from_secs(5));
    let left = sb.leftovers();
    assert!(left.is_empty(), "left behind: {left:#?}");
}

#[test]
fn a_drive_fault_cuts_power_and_the_ethercat_stage_keeps_running() {
    let p = Pipeline::up("drivefault");
    let ethercat = p.pid("ethercat");
    let (on, _) = p
        .wait_relay(0, true, Duration::from_secs(10))
        .expect("power never came on");
    let mut control = p.sim_control();
    let t0 = monotonic_ns();
    p.control(&mut control, SimControl::DRIVE_FAULT, 3, &[]);
    let (off, reason) = p
        .wait_relay(on, false, Duration::from_secs(5))
        .expect("a drive fault did not cut power");
    eprintln!(
        "drive fault -> relay off after {:.1} ms (reason {reason})",
        off.saturating_sub(t0) as f64 / 1e6,
    );
    // The ethercat stage was not killed (it holds the bus), power stays off.
    std::thread::sleep(Duration::from_millis(300));
    assert!(alive(ethercat), "ethercat was killed");
    assert!(
        p.invariants().relay_change_after(off + 1, true).is_none(),
        "power came back after a drive fault"
    );
    // An operator cannot power on over a stage in Fault: refused, with the stage named.
    let on_cmd =
        p.sb.command("touchplan")
            .args(["power", "on"])
            .output()
            .expect("touchplan power on");
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&on_cmd.stdout),
        String::from_utf8_lossy(&on_cmd.stderr)
    );
    assert!(
        !on_cmd.status.success() && said.contains("ethercat reports Fault"),
        "touchplan power on over a drive fault: {said}"
    );
    assert!(
        p.invariants().relay_change_after(off + 1, true).is_none(),
        "power came back after a refused power-on"
    );
    drop(control);
    eprintln!("{}", p.stop().summary());
}

#[test]
fn power_lost_while_the_supervisor_stalled_does_not_come_back_by_itself() {
    // Found by the fault suite on an overloaded machine: the supervisor was late with its
    // refresh, the relay dropped by its dead-man, and the next refresh energized it again - a
    // restart after a power loss. Now a lapsed refresh latches the cut.
    let p = Pipeline::up("sup-stall");
    let (on, _) = p
        .wait_relay(0, true, Duration::from_secs(10))
        .expect("power never came on");
    let sup = p.sb.pid_of("supervisor").expect("supervisor pid");
    // SAFETY: stopping and continuing our own child (the supervisor).
    unsafe { libc::kill(sup as i32, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(150));
    // SAFETY: as above.
    unsafe { libc::kill(sup as i32, libc::SIGCONT) };
    let (off, reason) = p
        .wait_relay(on, false, Duration::from_secs(5))
        .expect("the relay did not drop while the supervisor was stopped");
    assert_eq!(reason, RelayState::CUT_TIMEOUT);
    std::thread::sleep(Duration::from_millis(500));
    let inv = p.invariants();
    assert!(
        inv.relay_change_after(off + 1, true).is_none(),
        "power came back after the lapse: {:?}",
        inv.relay
    );
    let st =
        p.sb.command("touchplan")
            .args(["status", "--json"])
            .output()
            .expect("touchplan status");
    let status = String::from_utf8_lossy(&st.stdout);
    assert!(
        status.contains("refresh lapsed") && status.contains("relay dropped, stays off"),
        "no reason in the status: {status}"
    );
    // The operator's explicit power-on clears the latch: the relay comes back.
    let on_cmd =
        p.sb.command("touchplan")
            .args(["power", "on"])
            .output()
            .expect("touchplan power on");
    assert!(
        on_cmd.status.success(),
        "touchplan power on: {}{}",
        String::from_utf8_lossy(&on_cmd.stdout),
        String::from_utf8_lossy(&on_cmd.stderr)
    );
    let said = String::from_utf8_lossy(&on_cmd.stdout);
    assert!(
        said.contains("the cut was: ") && said.contains("energized after"),
        "touchplan power on said: {said}"
    );
    p.wait_relay(off, true, Duration::from_secs(5))
        .expect("the relay did not come back after touchplan power on");
    eprintln!("{}", p.stop().summary());
}

/// The scheduling policy of a process (`/proc/<pid>/stat` field 41: 0 normal, 1 FIFO).
fn policy(pid: u32) -> u32 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("stat");
    let (_, rest) = stat.rsplit_once(')').expect("comm");
    rest.split_whitespace()
        .nth(41 - 3)
        .and_then(|f| f.parse().ok())
        .expect("policy field")
}

#[test]
fn the_supervisors_real_time_priority_is_not_inherited_by_the_stages() {
    // SAFETY: geteuid has no failure mode.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("NOTICE: not root: SCHED_FIFO needs CAP_SYS_NICE, test skipped");
        return;
    }
    let sb = Sandbox::new("sup-rt");
    let launch = sb.dir.join("rt.toml");
    let text = touchplan_tests::shipped_launch("config/launch/sim.toml");
    std::fs::write(&launch, format!("rt = {{ fifo_priority = 5 }}\n{text}")).expect("write");
    let p = Pipeline::launch(sb, &launch, &STAGES);
    let sup = p.sb.pid_of("supervisor").expect("supervisor pid");
    // The launch file's `rt` is the dead-man thread's (the relay refresh); the watch thread
    // runs under the normal scheduler.
    let deadman = std::fs::read_dir(format!("/proc/{sup}/task"))
        .expect("tasks")
        .flatten()
        .find(|t| {
            std::fs::read_to_string(t.path().join("comm")).is_ok_and(|c| c.trim() == "deadman")
        })
        .and_then(|t| t.file_name().to_str().and_then(|n| n.parse::<u32>().ok()))
        .expect("the supervisor's dead-man thread");
    assert_eq!(
        policy(deadman),
        1,
        "the dead-man thread is not under SCHED_FIFO"
    );
    assert_eq!(
        policy(sup),
        0,
        "the watch thread should run under the normal scheduler"
    );
    for s in STAGES {
        assert_eq!(
            policy(p.pid(s)),
            0,
            "{s} inherited the supervisor's SCHED_FIFO"
        );
    }
    eprintln!("{}", p.stop().summary());
}
