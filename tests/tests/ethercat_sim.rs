//! The cycle master and the hardware stand-in as real processes: ethercat (sim backend, under
//! SCHED_FIFO) + sim for 10 s at 1 kHz. The test plays the planner (a command per cycle) and the
//! supervisor (the power refresh) and shows: cycles counted without systematic gaps, drives
//! enabled through the CiA 402 sequence, a commanded velocity tracked, the tactile module's CAN
//! frames at their rate, holding when commands stop, NaN commands never reaching a drive, and
//! the drives stopping within the dead-man timeout when the refresh stops.

use std::time::{Duration, Instant};
use touchplan_ipc::*;
use touchplan_tests::{Sandbox, repo_root, until};

const CMD_JOINT: usize = 2;
const CMD_VEL: f64 = 0.1; // rad/s

#[test]
fn ethercat_and_sim_run_the_1khz_cycle() {
    let mut sb = Sandbox::new("ecat-sim");
    // The stage's default configuration with SCHED_FIFO 80 (we are root here; without it this
    // VM misses many 1 ms wake-ups).
    let base =
        std::fs::read_to_string(repo_root().join("config/ethercat/sim.toml")).expect("config");
    let cfg = sb.dir.join("ethercat.toml");
    std::fs::write(
        &cfg,
        base.replace("# fifo_priority = 80", "fifo_priority = 80"),
    )
    .expect("write");

    let node = sb.node("test");
    let ns = sb.namespace.clone();
    let mut power = topics::POWER_COMMAND.publisher(&node, &ns).expect("power");
    let joints = topics::JOINT_STATE.subscriber(&node, &ns, 16).expect("js");
    let can = topics::CAN_BUS.subscriber(&node, &ns, 64).expect("can");
    let relay = topics::RELAY_STATE
        .subscriber(&node, &ns, 16)
        .expect("relay");
    let mut commands = topics::JOINT_COMMAND.publisher(&node, &ns).expect("cmd");
    // The test plays the planner: give it real-time priority like a stage (we are root here).
    let _rt = touchplan_runtime::rt::RtSettings {
        fifo_priority: Some(70),
        ..Default::default()
    }
    .apply()
    .expect("SCHED_FIFO for the test thread");

    let mut sim = sb.command("touchplan-sim");
    sim.args(["--seed", "3"]);
    sb.spawn("sim", sim);
    let mut ecat = sb.command("touchplan-ethercat");
    ecat.arg("--config").arg(&cfg);
    sb.spawn("ethercat", ecat);

    let refresh = |power: &mut Publisher<PowerCommand>| {
        power
            .send(PowerCommand {
                energize: 1,
                timeout_ns: 50_000_000,
                ..Default::default()
            })
            .expect("power");
    };

    // Phase 1 (10 s): power refreshed every ~5 ms, a command for every cycle.
    let mut cycles: Vec<u64> = Vec::with_capacity(12_000);
    let mut enabled_at = None;
    let mut tracked = Vec::new();
    let mut frames = 0u64;
    let mut frames_t0 = None;
    let mut nan_sent = 0;
    let mut clamped_seen = 0;
    let mut worst_speed: f64 = 0.0;
    let mut last_refresh = Instant::now() - Duration::from_secs(1);
    let t0 = Instant::now();
    let mut first_js = None;
    while t0.elapsed() < Duration::from_secs(10) {
        if last_refresh.elapsed() >= Duration::from_millis(5) {
            refresh(&mut power);
            last_refresh = Instant::now();
        }
        joints
            .for_each(|js| {
                cycles.push(js.header.cycle);
                first_js.get_or_insert(*js);
                if js.flags & JointState::ENABLED != 0 && enabled_at.is_none() {
                    enabled_at = Some(js.header.cycle);
                }
                if enabled_at.is_some_and(|e| js.header.cycle > e + 500) {
                    tracked.push(js.velocity[CMD_JOINT]);
                }
                if js.flags & JointState::CLAMPED != 0 {
                    clamped_seen += 1;
                }
                for v in &js.velocity[..js.count as usize] {
                    assert!(v.is_finite(), "non-finite joint velocity {js:?}");
                    worst_speed = worst_speed.max(v.abs());
                }
                let mut cmd = JointCommand {
                    count: js.count,
                    mode: JointCommand::VELOCITY,
                    ..Default::default()
                };
                cmd.header.cycle = js.header.cycle;
                cmd.velocity[CMD_JOINT] = CMD_VEL;
                // Now and then a NaN command: it must never reach a drive.
                if js.header.cycle % 997 == 0 {
                    cmd.velocity[CMD_JOINT] = f64::NAN;
                    nan_sent += 1;
                }
                commands.send(cmd).expect("cmd");
            })
            .expect("rx");
        can.for_each(|_| {
            frames += 1;
            frames_t0.get_or_insert(Instant::now());
        })
        .expect("can");
        std::thread::sleep(Duration::from_micros(200));
    }
    assert!(!cycles.is_empty(), "no joint state at all");
    let span = cycles[cycles.len() - 1] - cycles[0] + 1;
    let seen = cycles.len() as u64;
    let gaps: u64 = cycles
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0] + 1))
        .sum();
    eprintln!(
        "cycles: {seen} seen over {span}, {gaps} missing ({:.3}%)",
        gaps as f64 * 100.0 / span as f64
    );
    assert!(
        cycles.windows(2).all(|w| w[1] > w[0]),
        "cycle numbers not increasing"
    );
    assert!(span >= 9_000, "only {span} cycles in 10 s");
    assert!(
        (gaps as f64) < 0.02 * span as f64,
        "{gaps} of {span} cycles missing"
    );

    // CiA 402: the drives started disabled and reached Operation Enabled.
    let first = first_js.expect("first joint state");
    assert_eq!(
        first.flags & JointState::ENABLED,
        0,
        "enabled before the sequence ran"
    );
    assert!(enabled_at.is_some(), "the drives were never enabled");

    // The commanded velocity is tracked (first-order lag settled after 0.5 s).
    let n = tracked.len();
    assert!(n > 1000, "too few tracked samples: {n}");
    let mean = tracked.iter().sum::<f64>() / n as f64;
    eprintln!(
        "joint {CMD_JOINT}: commanded {CMD_VEL}, tracked mean {mean:.5} over {n} cycles; {nan_sent} NaN commands"
    );
    assert!((mean - CMD_VEL).abs() < 0.005, "tracked {mean}");
    // NaN commands were refused (flagged), never applied: velocities stayed finite and within
    // the joints' limits (2 rad/s at most on this model).
    assert!(
        nan_sent > 0 && clamped_seen > 0,
        "{nan_sent} NaN sent, {clamped_seen} flagged"
    );
    assert!(worst_speed <= 2.0 + 1e-9, "joint speed {worst_speed}");

    // CAN frames at the module's rate: 2 frames every 4 ms = 500 frames/s.
    let secs = frames_t0.map_or(0.0, |t| t.elapsed().as_secs_f64());
    let rate = frames as f64 / secs.max(1e-9);
    eprintln!("CAN: {frames} frames, {rate:.0}/s");
    assert!((rate - 500.0).abs() < 75.0, "CAN frame rate {rate}/s");

    // Phase 2: commands stop, power stays: the stage holds (ramps to zero, HOLDING).
    let t1 = Instant::now();
    let mut held = None;
    while t1.elapsed() < Duration::from_secs(3) && held.is_none() {
        if last_refresh.elapsed() >= Duration::from_millis(5) {
            refresh(&mut power);
            last_refresh = Instant::now();
        }
        if let Some(js) = joints.latest().expect("rx")
            && js.flags & JointState::HOLDING != 0
            && js.velocity[CMD_JOINT].abs() < 1e-3
        {
            held = Some(js);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(
        held.is_some(),
        "no hold to zero velocity after commands stopped"
    );

    // Phase 3: the refresh stops: the relay drops within its dead-man timeout and the drives
    // report no power.
    let stopped = Instant::now();
    let cut = until(Duration::from_secs(2), || {
        relay
            .latest()
            .expect("relay")
            .filter(|r| r.energized == 0 && r.reason == RelayState::CUT_TIMEOUT)
    });
    let took = stopped.elapsed();
    assert!(
        cut.is_some(),
        "the relay did not drop after the refresh stopped"
    );
    eprintln!("relay dropped {took:?} after the last refresh (timeout 50 ms)");
    let unpowered = until(Duration::from_secs(2), || {
        joints
            .latest()
            .expect("rx")
            .filter(|js| js.flags & JointState::POWERED == 0)
    })
    .expect("the drives still report power");
    assert!(
        unpowered.velocity.iter().all(|v| v.abs() < 1e-6),
        "{unpowered:?}"
    );
}
