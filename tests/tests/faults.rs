//! The fault-injection suite: the real pipeline against the simulator, one fault per test, the
//! invariants checked through every run ([`touchplan_tests::Invariants`]: no non-finite value
//! and no velocity beyond a joint's limit reaches a drive, no stale command is applied, nothing
//! is left after `touchplan stop`).
//!
//! - stalls: the CAN bus goes silent; a stage stays alive and beating but stops working
//!   (filter, planner); EtherCAT exchanges are lost (shorter and longer than the drives'
//!   watchdog);
//! - bad values: garbage on the CAN bus (random frames, wrong lengths, replayed and skipped
//!   counters, bad checksums); NaN and infinities in every sample type whose QoS admits a second
//!   publisher (goals, heartbeats, sim control); a joint state far out of its limits; a force
//!   far past the sensor range.
//!
//! Each test prints a `FAULT` line (kind, injected, survived); `tools/faults/run` runs the
//! suite many times and sums them. `TOUCHPLAN_FAULT_ROUNDS=N` repeats the injection of each test
//! N times in one pipeline.

use std::collections::HashMap;
use std::time::{Duration, Instant};
use touchplan_ipc::*;
use touchplan_tests::{Pipeline, STAGES, Sandbox, until};

fn rounds() -> u64 {
    std::env::var("TOUCHPLAN_FAULT_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
        .max(1)
}

fn seed() -> u64 {
    let seed = std::env::var("TOUCHPLAN_TEST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| monotonic_ns() % 1_000_000);
    eprintln!("seed {seed} (TOUCHPLAN_TEST_SEED={seed} repeats this run)");
    seed
}

/// A small deterministic generator (the tests need no rand dependency).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn fault_line(kind: &str, injected: u64, survived: u64, lost: &str) {
    eprintln!("FAULT kind={kind} injected={injected} survived={survived} lost={lost}");
}

/// Every stage still runs the instance it ran at start.
fn same_pids(p: &mut Pipeline, before: &HashMap<String, Heartbeat>) {
    p.wait_running(&STAGES, Duration::from_secs(20));
    for s in STAGES {
        assert_eq!(
            p.running[s].pid, before[s].pid,
            "{s} was restarted by a fault it should have survived"
        );
    }
}

fn power_on(p: &Pipeline) {
    assert!(
        p.wait_relay(0, true, Duration::from_secs(10)).is_some(),
        "power never came on"
    );
}

/// `Pipeline::up(tag)` with power on; the instances running then.
fn up_powered(tag: &str) -> (Pipeline, HashMap<String, Heartbeat>) {
    let p = Pipeline::up(tag);
    power_on(&p);
    let before = p.running.clone();
    (p, before)
}

/// The end of every test whose fault is to be survived: the same instances as at the start,
/// power on throughout, a clean stop with the invariants held, and the FAULT line.
fn survived(mut p: Pipeline, before: &HashMap<String, Heartbeat>, kind: &str, injected: u64) {
    same_pids(&mut p, before);
    power_stayed_on(&p);
    let inv = p.stop();
    eprintln!("{}", inv.summary());
    fault_line(kind, injected, injected, "nothing");
}

fn power_stayed_on(p: &Pipeline) {
    let inv = p.invariants();
    let on = inv
        .relay_change_after(0, true)
        .expect("power never came on")
        .0;
    assert!(
        inv.relay_change_after(on, false).is_none(),
        "power was cut: {:?}",
        inv.relay
    );
}

#[test]
fn a_silent_can_bus_makes_the_contact_stale_and_nothing_else() {
    let (p, before) = up_powered("can-silent");
    let tactile = topics::TACTILE
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("tactile");
    let status = topics::PLANNER_STATUS
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("status");
    let mut control = p.sim_control();
    let flagged = |sub: &Subscriber<TactileSample>, flag: u32| {
        let mut hit = None;
        sub.for_each(|s| {
            if s.flags & flag != 0 {
                hit = Some(*s);
            }
        })
        .expect("rx");
        hit
    };
    assert!(
        until(Duration::from_secs(10), || flagged(
            &tactile,
            TactileSample::VALID
        ))
        .is_some(),
        "no valid tactile sample before the fault"
    );
    let n = rounds();
    for round in 0..n {
        p.control(&mut control, SimControl::CAN_STALL, 0, &[1.0]);
        let t0 = Instant::now();
        let stale = until(Duration::from_secs(5), || {
            flagged(&tactile, TactileSample::STALE)
        })
        .unwrap_or_else(|| panic!("round {round}: a silent bus was not flagged stale"));
        let after = t0.elapsed();
        assert!(
            stale.force.iter().chain(&stale.torque).all(|x| *x == 0.0),
            "a stale sample carries a wrench: {stale:?}"
        );
        let planner_saw = until(Duration::from_secs(5), || {
            let mut hit = false;
            status
                .for_each(|s| hit |= s.flags & PlannerStatus::CONTACT_STALE != 0)
                .expect("rx");
            hit.then_some(())
        });
        assert!(
            planner_saw.is_some(),
            "the planner did not see the stale contact"
        );
        std::thread::sleep(Duration::from_millis(300));
        p.control(&mut control, SimControl::CAN_STALL, 0, &[0.0]);
        let back = until(Duration::from_secs(5), || {
            // drain, then wait for a valid one
            flagged(&tactile, TactileSample::VALID).filter(|s| s.flags & TactileSample::STALE == 0)
        });
        assert!(
            back.is_some(),
            "round {round}: valid samples did not return"
        );
        eprintln!("round {round}: CAN silent -> stale after {after:?}, valid again after resume");
    }
    drop((tactile, status, control));
    survived(p, &before, "can-silent", n);
}

#[test]
fn garbage_on_the_can_bus_is_counted_and_dropped() {
    let (p, before) = up_powered("can-garbage");
    let mut rng = Lcg(seed());
    let tactile = topics::TACTILE
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("tactile");
    let bus = topics::CAN_BUS
        .subscriber(&p.node, &p.sb.namespace, 64)
        .expect("can rx");
    let mut inject = topics::CAN_BUS
        .publisher(&p.node, &p.sb.namespace)
        .expect("a second sender on the CAN bus (the QoS admits 4)");
    let event = topics::CAN_BUS_EVENT
        .notifier(&p.node, &p.sb.namespace)
        .expect("can event");
    // Baseline: the newest valid samples' force (no contact: noise around zero) and a real
    // frame pair of the module to replay and mutilate.
    let mut base_max: f64 = 0.0;
    let mut bad0 = 0;
    let mut real: Vec<CanFrame> = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(1) || real.len() < 2 {
        assert!(t0.elapsed() < Duration::from_secs(10), "no module frames");
        tactile
            .for_each(|s| {
                if s.flags & TactileSample::VALID != 0 {
                    let f = s.force.iter().map(|x| x * x).sum::<f64>().sqrt();
                    base_max = base_max.max(f);
                }
                bad0 = s.bad_frames;
            })
            .expect("rx");
        bus.for_each(|f| {
            if real.len() < 2 && (real.is_empty() || real[0].id != f.id) {
                real.push(*f);
            }
        })
        .expect("rx");
        std::thread::sleep(Duration::from_millis(2));
    }
    let ids = [real[0].id, real[1].id];
    let mut sent = [0u64; 5];
    let kinds = [
        "random id",
        "module id, random length",
        "module id, bad checksum",
        "replayed counter",
        "length field past 64",
    ];
    let n = rounds();
    for _ in 0..n {
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(2) {
            for _ in 0..4 {
                let k = rng.below(5) as usize;
                let mut f = CanFrame::default();
                match k {
                    0 => {
                        f.id = loop {
                            let id = rng.below(0x800) as u32;
                            if !ids.contains(&id) {
                                break id;
                            }
                        };
                        f.len = rng.below(9) as u8;
                        for b in &mut f.data[..usize::from(f.len)] {
                            *b = rng.below(256) as u8;
                        }
                    }
                    1 => {
                        f = real[rng.below(2) as usize];
                        f.len = loop {
                            let l = rng.below(65) as u8;
                            if l != real[0].len {
                                break l;
                            }
                        };
                    }
                    2 => {
                        f = real[rng.below(2) as usize];
                        let at = rng.below(u64::from(f.len.max(1))) as usize;
                        f.data[at] ^= 1 + rng.below(255) as u8;
                    }
                    3 => f = real[rng.below(2) as usize],
                    _ => {
                        f = real[rng.below(2) as usize];
                        f.len = 65 + rng.below(191) as u8;
                    }
                }
                f.flags |= (rng.below(16) as u8) & (CanFrame::EXTENDED | CanFrame::FD);
                inject.send(f).expect("send");
                sent[k] += 1;
            }
            event.notify().expect("notify");
            // The valid samples stay what they were (the garbage never makes a wrench).
            tactile
                .for_each(|s| {
                    assert!(
                        s.force.iter().chain(&s.torque).all(|x| x.is_finite()),
                        "non-finite wrench: {s:?}"
                    );
                    if s.flags & TactileSample::VALID != 0 {
                        let f = s.force.iter().map(|x| x * x).sum::<f64>().sqrt();
                        assert!(
                            f <= base_max + 2.0,
                            "garbage made a force of {f} N (baseline {base_max} N): {s:?}"
                        );
                    }
                })
                .expect("rx");
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let total: u64 = sent.iter().sum();
    // The real frames go on; valid samples return, and the stage counted what it dropped.
    let mut bad1 = bad0;
    let valid = until(Duration::from_secs(5), || {
        let mut v = None;
        tactile
            .for_each(|s| {
                bad1 = bad1.max(s.bad_frames);
                if s.flags & TactileSample::VALID != 0 {
                    v = Some(*s);
                }
            })
            .expect("rx");
        v
    });
    assert!(valid.is_some(), "no valid sample after the garbage");
    let counted = bad1 - bad0;
    eprintln!(
        "sent {total} garbage frames ({}), the tactile stage counted {counted} bad frames",
        kinds
            .iter()
            .zip(sent)
            .map(|(k, n)| format!("{k}: {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    // Frames with a foreign id are not the module's business (not counted); every other kind
    // is, and the subscriber's buffer of 64 held every burst of 4.
    assert!(
        counted >= (total - sent[0]) / 2,
        "only {counted} of {} bad module frames counted",
        total - sent[0]
    );
    drop((tactile, bus, inject, event));
    survived(p, &before, "can-garbage", total);
}

#[test]
fn lost_ethercat_exchanges_within_the_watchdog_are_ridden_out() {
    let (p, before) = up_powered("ec-short-stall");
    let mut control = p.sim_control();
    let n = rounds();
    for round in 0..n {
        let stale0 = p.invariants().inputs_stale;
        p.control(&mut control, SimControl::EXCHANGE_STALL, 0, &[20.0]);
        let seen = until(Duration::from_secs(5), || {
            (p.invariants().inputs_stale >= stale0 + 10).then_some(())
        });
        assert!(
            seen.is_some(),
            "round {round}: lost exchanges were not flagged INPUTS_STALE"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    drop(control);
    let inv = p.invariants();
    assert_eq!(inv.fault, 0, "a drive faulted: {}", inv.summary());
    survived(p, &before, "ethercat-stall-20ms", n);
}

#[test]
fn lost_ethercat_exchanges_past_the_watchdog_fault_the_drives_and_cut_power() {
    let p = Pipeline::up("ec-long-stall");
    power_on(&p);
    let mut control = p.sim_control();
    let t0 = monotonic_ns();
    p.control(&mut control, SimControl::EXCHANGE_STALL, 0, &[300.0]);
    let (off, reason) = p
        .wait_relay(t0, false, Duration::from_secs(10))
        .expect("power was not cut");
    let inv = p.invariants();
    let fault = inv
        .faults
        .iter()
        .find(|f| f.0 == "ethercat")
        .map(|f| f.2)
        .expect("the ethercat stage did not report Fault");
    eprintln!(
        "300 lost exchanges (watchdog 100 ms): ethercat Fault after {:.1} ms, relay off {:.1} ms \
         after the Fault (reason {reason})",
        fault.saturating_sub(t0) as f64 / 1e6,
        off.saturating_sub(fault) as f64 / 1e6
    );
    assert_eq!(reason, RelayState::CUT_COMMANDED);
    // Latched: power stays off.
    std::thread::sleep(Duration::from_millis(500));
    let inv = p.invariants();
    assert!(
        inv.relay_change_after(off + 1, true).is_none(),
        "power came back: {:?}",
        inv.relay
    );
    drop(control);
    let inv = p.stop_with(false);
    eprintln!("{}", inv.summary());
    fault_line("ethercat-stall-300ms", 1, 1, "power (by policy)");
}

/// A launch file: sim.toml with `stage` replaced by the muting stand-in.
fn mute_launch(sb: &Sandbox, role: &str) -> std::path::PathBuf {
    let text = touchplan_tests::shipped_launch("config/launch/sim.toml");
    // The stand-in has no standby mode: its `standby = true` goes too.
    let old = format!(
        "name = \"{role}\"\ncommand = \"touchplan-{role}\"\nargs = [\"--config\", \"config/{role}/default.toml\"]\n"
    );
    let start = text.find(&old).expect("sim.toml changed: update the test");
    let end = text[start..]
        .find("\n\n")
        .map_or(text.len(), |e| start + e + 1);
    let block = &text[start..end];
    let once = sb.dir.join(format!("{role}.muted"));
    let new = format!(
        "name = \"{role}\"\ncommand = \"touchplan-test-mute\"\nargs = [\"--role\", \"{role}\", \"--mute-after-ms\", \"1500\", \"--once-file\", \"{}\"]\nstall_timeout_ms = 300\n",
        once.display()
    );
    let path = sb.dir.join(format!("mute-{role}.toml"));
    std::fs::write(&path, text.replace(block, &new)).expect("write launch");
    path
}

fn a_stalled_stage_is_restarted(role: &str) {
    let sb = Sandbox::new(&format!("mute-{role}"));
    let launch = mute_launch(&sb, role);
    let mut p = Pipeline::launch(sb, &launch, &STAGES);
    power_on(&p);
    let old = p.pid(role);
    let t0 = Instant::now();
    let mut holding_seen = false;
    let new = until(Duration::from_secs(20), || {
        holding_seen |= p.invariants().holding > 0;
        p.wait_running(&STAGES, Duration::from_secs(20));
        let pid = p.pid(role);
        (pid != old).then_some(pid)
    })
    .unwrap_or_else(|| panic!("the stalled {role} was not restarted"));
    eprintln!(
        "{role} stalls 1.5 s after start (beating Running): new {role} (pid {new}) Running after {:?} from start",
        t0.elapsed()
    );
    assert!(
        !touchplan_tests::alive(old),
        "the stalled {role} was left alive"
    );
    if role == "planner" {
        // Without commands the ethercat stage held the robot.
        assert!(
            holding_seen || p.invariants().holding > 0,
            "no hold while the planner was stalled"
        );
    }
    // The new instance works: commands are applied again.
    let joints = topics::JOINT_STATE
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("js");
    let back = until(Duration::from_secs(10), || {
        joints
            .latest()
            .expect("rx")
            .filter(|js| js.flags & JointState::HOLDING == 0 && js.cmd_cycle + 1 == js.header.cycle)
    });
    assert!(back.is_some(), "commands did not return after the restart");
    drop(joints);
    power_stayed_on(&p);
    let inv = p.stop();
    eprintln!("{}", inv.summary());
    fault_line(&format!("stall-{role}"), 1, 1, "nothing");
}

#[test]
fn a_filter_that_stalls_alive_is_restarted() {
    a_stalled_stage_is_restarted("filter");
}

#[test]
fn a_planner_that_stalls_alive_is_restarted_and_the_robot_held_meanwhile() {
    a_stalled_stage_is_restarted("planner");
}

#[test]
fn impostors_publishing_nan_and_infinities_change_nothing() {
    let (p, before) = up_powered("nan-impostor");
    let ns = p.sb.namespace.clone();
    let mut goals = topics::TASK_GOAL.publisher(&p.node, &ns).expect("goal");
    let mut beats = topics::HEARTBEAT.publisher(&p.node, &ns).expect("hb");
    let mut control = p.sim_control();
    let tactile = topics::TACTILE
        .subscriber(&p.node, &ns, 16)
        .expect("tactile");
    let status = topics::PLANNER_STATUS
        .subscriber(&p.node, &ns, 16)
        .expect("status");
    // The planner holds its start (no way-points configured): w_d stands still until a goal
    // is taken.
    let w_d0 = until(Duration::from_secs(5), || {
        let mut w = None;
        status.for_each(|s| w = Some(s.w_d)).expect("rx");
        w
    })
    .expect("no planner status");
    // Per field, values a goal must be refused for: non-finite, out of reach, negative, faster
    // than the chain can move (the planner's goal policy, touchplan_planner::goal).
    let nan = f64::NAN;
    let inf = f64::INFINITY;
    let waypoint = [nan, inf, -inf, 1e308, 1e6];
    let speed = [nan, inf, -inf, 1e308, -1.0];
    let duration = [nan, inf, -inf, -1.0, 1e-9];
    let non_finite = [nan, inf, -inf, nan, -inf];
    let mut injected = 0u64;
    for round in 0..rounds() {
        for i in 0..5 {
            let mut g = TaskGoal {
                goal_id: 1000 * round + i as u64,
                count: 2,
                ..Default::default()
            };
            g.waypoints[0] = [0.5, -0.3, 0.8];
            g.waypoints[1] = [waypoint[i], 0.0, 0.8];
            goals.send(g).expect("goal");
            let mut g2 = g;
            g2.waypoints[1] = [0.5, -0.2, 0.8];
            g2.max_speed = speed[i];
            goals.send(g2).expect("goal");
            let mut g3 = g2;
            g3.max_speed = 0.0;
            g3.durations[..2].copy_from_slice(&[duration[i], duration[i]]);
            goals.send(g3).expect("goal");
            let mut g4 = g3;
            g4.durations = [0.0; MAX_WAYPOINTS];
            g4.count = if i % 2 == 0 {
                u32::MAX
            } else {
                MAX_WAYPOINTS as u32 + 1
            };
            goals.send(g4).expect("goal");
            let x = non_finite[i];
            // Heartbeats claiming to be the planner and the ethercat stage, in Fault, from
            // pids the supervisor did not start: ignored (matched by pid).
            for stage in ["planner", "ethercat"] {
                let mut b = Heartbeat {
                    pid: 1 + i as u32,
                    state: StageState::Fault as u32,
                    error_code: u32::MAX,
                    ..Default::default()
                };
                write_name(&mut b.stage, stage);
                b.last_compute_ns = u64::MAX;
                beats.send(b).expect("hb");
            }
            // Sim control: a non-finite cover force and fault probabilities.
            p.control(
                &mut control,
                SimControl::COVER_FORCE,
                0,
                &[x, 0.0, 0.0, 0.0, 0.0, 0.0],
            );
            p.control(&mut control, SimControl::CAN_DROP, 0, &[x]);
            p.control(&mut control, SimControl::EXCHANGE_STALL, 0, &[x]);
            p.control(&mut control, SimControl::ENCODER_OFFSET, 0, &[x]);
            p.control(&mut control, u32::MAX, u32::MAX, &[x; 6]);
            injected += 13;
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    // Nothing took: no force on the cover, samples still valid, the planner on its own path.
    let mut last = None;
    tactile.for_each(|s| last = Some(*s)).expect("rx");
    let s = last.expect("no tactile sample");
    assert_ne!(s.flags & TactileSample::VALID, 0, "{s:?}");
    assert!(
        s.force.iter().map(|x| x * x).sum::<f64>().sqrt() < 2.0,
        "a non-finite cover force took: {s:?}"
    );
    let mut st = None;
    status.for_each(|s| st = Some(*s)).expect("rx");
    let st = st.expect("no planner status");
    assert!(
        st.w.iter().chain(&st.w_d).all(|x| x.is_finite()),
        "non-finite planner state: {st:?}"
    );
    assert!(
        st.w_d.iter().zip(&w_d0).all(|(a, b)| (a - b).abs() < 1e-9),
        "a bad goal was taken: w_d {:?} -> {:?}",
        w_d0,
        st.w_d
    );
    // And a good goal after all of it is taken.
    let target = [st.w[0], st.w[1] + 0.05, st.w[2]];
    let mut g = TaskGoal {
        goal_id: 7,
        count: 1,
        ..Default::default()
    };
    g.waypoints[0] = target;
    goals.send(g).expect("goal");
    let reached = until(Duration::from_secs(20), || {
        let mut ok = None;
        status
            .for_each(|s| {
                let d: f64 = s
                    .w_d
                    .iter()
                    .zip(&target)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum();
                if d.sqrt() < 1e-6 {
                    ok = Some(());
                }
            })
            .expect("rx");
        ok
    });
    assert!(
        reached.is_some(),
        "a good goal after the bad ones was not taken"
    );
    drop((goals, beats, control, tactile, status));
    survived(p, &before, "nan-impostor", injected);
}

#[test]
fn a_joint_state_far_out_of_its_limits_moves_nothing_outward() {
    let (p, before) = up_powered("out-of-limits");
    let joints = topics::JOINT_STATE
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("js");
    let mut control = p.sim_control();
    let n = rounds();
    for round in 0..n {
        // The encoder of drive 3 (a revolute joint) reads 10 rad off: far past any limit.
        p.control(&mut control, SimControl::ENCODER_OFFSET, 3, &[10.0]);
        let first = until(Duration::from_secs(5), || {
            joints
                .latest()
                .expect("rx")
                .filter(|js| js.position[3] > 5.0)
        })
        .expect("the encoder offset did not show");
        let clamped0 = p.invariants().clamped;
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(1) {
            joints
                .for_each(|js| {
                    assert!(
                        js.position[3] <= first.position[3] + 1e-3,
                        "round {round}: joint 3 moved further out: {} > {}",
                        js.position[3],
                        first.position[3]
                    );
                })
                .expect("rx");
            std::thread::sleep(Duration::from_millis(5));
        }
        let clamped = p.invariants().clamped - clamped0;
        eprintln!(
            "round {round}: joint 3 reads {:.3} rad (10 rad off): {clamped} cycles clamped, never further out",
            first.position[3]
        );
        assert!(clamped > 0, "no clamp while the joint is out of its limits");
        p.control(&mut control, SimControl::ENCODER_OFFSET, 3, &[0.0]);
        until(Duration::from_secs(5), || {
            joints
                .latest()
                .expect("rx")
                .filter(|js| js.position[3] < 5.0)
        })
        .expect("the encoder offset did not clear");
    }
    drop((joints, control));
    survived(p, &before, "joint-out-of-limits", n);
}

#[test]
fn a_force_far_past_the_sensor_range_is_flagged_and_stays_finite() {
    let (p, before) = up_powered("overforce");
    let tactile = topics::TACTILE
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("tactile");
    let status = topics::PLANNER_STATUS
        .subscriber(&p.node, &p.sb.namespace, 16)
        .expect("status");
    let mut control = p.sim_control();
    let n = rounds();
    for round in 0..n {
        // 500 N on the cover (each sensor's range is 20 N).
        p.control(
            &mut control,
            SimControl::COVER_FORCE,
            0,
            &[0.0, -500.0, 0.0, 0.0, 0.05, 0.0],
        );
        let sat = until(Duration::from_secs(5), || {
            let mut hit = None;
            tactile
                .for_each(|s| {
                    if s.flags & TactileSample::SATURATED != 0 {
                        hit = Some(*s);
                    }
                })
                .expect("rx");
            hit
        })
        .unwrap_or_else(|| panic!("round {round}: 500 N was not flagged saturated"));
        assert_ne!(sat.saturated_mask, 0);
        assert!(
            sat.sensor_forces
                .iter()
                .chain(&sat.force)
                .all(|x| x.is_finite()),
            "{sat:?}"
        );
        std::thread::sleep(Duration::from_millis(500));
        let mut last = None;
        status.for_each(|s| last = Some(*s)).expect("rx");
        let st = last.expect("planner status");
        assert!(
            st.force
                .iter()
                .chain(&st.u_n)
                .chain(&st.k_n)
                .all(|x| x.is_finite()),
            "{st:?}"
        );
        eprintln!(
            "round {round}: 500 N -> saturated mask {:#010b}, measured {:.1} N (a lower bound), planner |F_p| {:.1} N",
            sat.saturated_mask,
            sat.force.iter().map(|x| x * x).sum::<f64>().sqrt(),
            st.force[0]
        );
        p.control(&mut control, SimControl::CLEAR_COVER_FORCE, 0, &[]);
        std::thread::sleep(Duration::from_millis(300));
    }
    drop((tactile, status, control));
    survived(p, &before, "overforce", n);
}
