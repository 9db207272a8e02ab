//! Starts `touchplan-ethercat` (sim backend) against a tiny fake simulator written here: it
//! answers every ProcessDataOut with one ProcessDataIn (the protocol of `backend::sim`),
//! emulating CiA 402 drives that enable step by step and integrate the commanded velocity.
//!
//! Shows: JointState cycles increase by 1 (gaps counted and reported, a few allowed on this
//! noisy VM); without commands the stage holds; commands move the drives; a NaN command never
//! reaches the drive outputs (every ProcessDataOut is checked: finite by type, within the
//! velocity limits); after the commands stop the velocities ramp to zero (HOLDING, Degraded);
//! SIGTERM ends the stage with exit code 0 and no files left.

use std::path::Path;
use std::time::{Duration, Instant};
use touchplan_drive::Scaling;
use touchplan_ethercat::config::EthercatConfig;
use touchplan_ethercat::cycle::INPUTS_STALE;
use touchplan_ethercat::limits::JointLimits;
use touchplan_ipc::{
    DriveInputs, Heartbeat, JointCommand, JointState, ProcessDataIn, StageState, topics,
};
use touchplan_runtime::testing::{Guard, Sandbox};
use touchplan_runtime::{Waiter, Wake, create_node};

struct Drive {
    statusword: u16,
    position: i64,
    velocity: i32,
}

fn emulate(d: &mut Drive, cw: u16, target_velocity: i32) -> DriveInputs {
    d.statusword = match (d.statusword, cw & 0x8F) {
        (_, 0x0000) => 0x0250,
        (0x0250, 0x0006) => 0x0231,
        (0x0231, 0x0007) => 0x0233,
        (0x0233, 0x000F) | (0x0237, 0x000F) => 0x0237,
        (s, _) => s,
    };
    d.velocity = if d.statusword == 0x0237 {
        target_velocity
    } else {
        0
    };
    d.position += i64::from(d.velocity) / 1000;
    DriveInputs {
        statusword: d.statusword,
        mode_display: 9,
        position_actual: d.position as i32,
        velocity_actual: d.velocity,
        ..Default::default()
    }
}

#[derive(Default)]
struct Seen {
    states: Vec<JointState>,
    gaps: u64,
    outs: u64,
    max_abs_velocity_ratio: f64,
    heartbeats: Vec<u32>,
}

#[test]
fn stage_against_a_fake_sim() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cfg = EthercatConfig::load_with_base(root.join("config/ethercat/sim.toml"), &root)
        .expect("config");
    let limits: Vec<JointLimits> = cfg.joint_limits().expect("limits");
    let scaling: Vec<Scaling> = cfg.drives.iter().map(|d| d.scaling()).collect();
    let n = cfg.drives.len();

    let sb = Sandbox::new("ecat");
    let node = create_node("fakesim", &sb.settings).expect("node");
    let ns = &sb.namespace;
    let pd_out = topics::PROCESS_DATA_OUT
        .subscriber(&node, ns, 2)
        .expect("sub");
    let pd_out_ev = topics::PROCESS_DATA_OUT_EVENT
        .listener(&node, ns)
        .expect("listener");
    let mut pd_in = topics::PROCESS_DATA_IN.publisher(&node, ns).expect("pub");
    let pd_in_ev = topics::PROCESS_DATA_IN_EVENT
        .notifier(&node, ns)
        .expect("notifier");
    let js_sub = topics::JOINT_STATE.subscriber(&node, ns, 16).expect("js");
    let hb_sub = topics::HEARTBEAT.subscriber(&node, ns, 256).expect("hb");
    let mut cmd_pub = topics::JOINT_COMMAND.publisher(&node, ns).expect("cmd");
    let mut waiter = Waiter::without_signals().expect("waiter");
    let token = waiter.attach(&pd_out_ev).expect("attach");
    let cycle_ev = topics::CYCLE.listener(&node, ns).expect("cycle listener");
    let cycle_token = waiter.attach(&cycle_ev).expect("attach");

    let mut cmd = sb.command(env!("CARGO_BIN_EXE_touchplan-ethercat"));
    cmd.current_dir(&root)
        .args(["--config", "config/ethercat/sim.toml"]);
    let mut child = Guard::spawn(cmd);

    let mut drives: Vec<Drive> = (0..n)
        .map(|_| Drive {
            statusword: 0x0250,
            position: 0,
            velocity: 0,
        })
        .collect();
    let mut seen = Seen::default();
    let mut last_cycle: Option<u64> = None;
    let mut nan_sent = 0u32;
    // phase 0: no commands; 1: commands (some NaN); 2: commands stopped
    let phase_len = [600usize, 1000, 600];
    let mut phase = 0;
    let mut phase_start = 0usize;
    let mut phase_first_state = [0usize; 3];
    let start = Instant::now();
    while phase < 3 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "test took too long"
        );
        let deadline = touchplan_ipc::monotonic_ns() + 2_000_000;
        if let Wake::Ready(r) = waiter.wait(Some(deadline)).expect("wait") {
            if r.contains(token) {
                pd_out_ev.try_wait(|_| {}).expect("drain");
            }
            if r.contains(cycle_token) {
                cycle_ev.try_wait(|_| {}).expect("drain");
            }
        }
        while let Some(out) = pd_out.next().expect("pd out") {
            seen.outs += 1;
            assert_eq!(out.count as usize, n);
            let mut answer = ProcessDataIn {
                header: out.header,
                count: out.count,
                working_counter: (3 * n) as u16,
                flags: ProcessDataIn::POWERED,
                ..Default::default()
            };
            for i in 0..n {
                let o = out.drives[i];
                let v = scaling[i].velocity_from_counts(o.target_velocity);
                assert!(v.is_finite());
                let ratio = v.abs() / limits[i].max_velocity;
                assert!(
                    ratio <= 1.0 + 1e-6,
                    "drive {i} velocity {v} beyond its limit"
                );
                seen.max_abs_velocity_ratio = seen.max_abs_velocity_ratio.max(ratio);
                let p = scaling[i].position_from_counts(drives[i].position as i32);
                assert!(p >= limits[i].lower - 1e-3 && p <= limits[i].upper + 1e-3);
                answer.drives[i] = emulate(&mut drives[i], o.controlword, o.target_velocity);
            }
            pd_in.send(answer).expect("answer");
            pd_in_ev.notify().expect("notify");
        }
        while let Some(js) = js_sub.next().expect("js") {
            if let Some(prev) = last_cycle {
                assert!(js.header.cycle > prev, "cycles go forward");
                seen.gaps += js.header.cycle - prev - 1;
            }
            last_cycle = Some(js.header.cycle);
            seen.states.push(js);
            if phase == 1 {
                let mut c = JointCommand {
                    count: n as u32,
                    mode: JointCommand::VELOCITY,
                    ..Default::default()
                };
                c.header.cycle = js.header.cycle;
                for (i, v) in c.velocity[..n].iter_mut().enumerate() {
                    // joint 1 (index 0) runs past its velocity limit: must be clamped
                    *v = if i == 0 { 0.8 } else { 0.3 };
                }
                if seen.states.len().is_multiple_of(50) {
                    c.velocity[3] = f64::NAN;
                    nan_sent += 1;
                }
                cmd_pub.send(c).expect("command");
            }
            if seen.states.len() - phase_start >= phase_len[phase] {
                phase += 1;
                phase_start = seen.states.len();
                if phase < 3 {
                    phase_first_state[phase] = phase_start;
                }
                if phase == 3 {
                    break;
                }
            }
        }
        while let Some(hb) = hb_sub.next().expect("hb") {
            let hb: Heartbeat = hb;
            if hb.stage_name() == "ethercat" {
                seen.heartbeats.push(hb.state);
            }
        }
    }

    // stop the stage: SIGTERM, exit 0
    // SAFETY: plain kill(2) on our child.
    unsafe { libc::kill(child.pid(), libc::SIGTERM) };
    let (status, _) = child
        .wait_timeout(Duration::from_secs(10))
        .expect("the stage ends on SIGTERM");
    assert!(status.success(), "exit status {status:?}");

    let states = &seen.states;
    let total = states.len() as u64;
    eprintln!(
        "joint states: {total}, cycle gaps: {}, exchanges answered: {}, NaN commands sent: {nan_sent}",
        seen.gaps, seen.outs
    );
    // Gaps are timer overruns of the stage (no SCHED_FIFO in tests, a loaded 2-core VM): a
    // few are expected; a systematic gap (every other cycle) would be a bug.
    // On this VM under a load of ~13 we saw 9-22% of the ticks overrun; assert the gaps are
    // not systematic: at most half, and long gap-free runs exist.
    assert!(
        seen.gaps * 2 <= total,
        "too many gaps: {} in {total}",
        seen.gaps
    );
    let mut run = 0usize;
    let mut longest = 0usize;
    for w in seen.states.windows(2) {
        run = if w[1].header.cycle == w[0].header.cycle + 1 {
            run + 1
        } else {
            0
        };
        longest = longest.max(run);
    }
    eprintln!("longest gap-free run: {longest} cycles");
    assert!(
        longest >= 50,
        "no run of 50 gap-free cycles (longest {longest})"
    );

    // phase 0: enabled, holding zero, stage ready
    let p0 = &states[phase_len[0] - 50..phase_len[0]];
    assert!(p0.iter().all(|s| s.flags & JointState::HOLDING != 0));
    assert!(p0.iter().any(|s| s.flags & JointState::ENABLED != 0));
    assert!(p0.iter().all(|s| s.velocity[..n].iter().all(|v| *v == 0.0)));
    assert!(seen.heartbeats.contains(&(StageState::Ready as u32)));

    // phase 1: the drives move; joint 1 is clamped to its 0.5 m/s
    let p1_end = phase_first_state[2];
    let p1 = &states[phase_first_state[1]..p1_end];
    let moving = p1
        .iter()
        .filter(|s| s.flags & JointState::HOLDING == 0)
        .count();
    assert!(
        moving * 2 > p1.len(),
        "following in {moving} of {} cycles",
        p1.len()
    );
    let last_p1 = states[p1_end - 1];
    assert!(
        last_p1.position[2] > 0.05,
        "joint 3 moved: {}",
        last_p1.position[2]
    );
    assert!(p1.iter().any(|s| s.flags & JointState::CLAMPED != 0));
    assert!((seen.max_abs_velocity_ratio - 1.0).abs() < 1e-3);
    assert!(seen.heartbeats.contains(&(StageState::Running as u32)));
    assert!(nan_sent >= 10);

    // phase 2: holding, velocities ramped to zero, Degraded
    let tail = &states[states.len() - 100..];
    assert!(tail.iter().all(|s| s.flags & JointState::HOLDING != 0));
    assert!(
        tail.iter()
            .filter(|s| s.flags & INPUTS_STALE == 0)
            .all(|s| s.velocity[..n].iter().all(|v| *v == 0.0))
    );
    assert!(tail.last().map(|s| s.deadline_misses).unwrap_or(0) > 100);
    assert!(seen.heartbeats.contains(&(StageState::Degraded as u32)));

    // no files of the stage left (ours are dropped first)
    drop((
        pd_out, pd_out_ev, pd_in, pd_in_ev, js_sub, hb_sub, cmd_pub, waiter, cycle_ev, node,
    ));
    let left = sb.leftovers();
    assert!(left.is_empty(), "left over: {left:?}");
}
