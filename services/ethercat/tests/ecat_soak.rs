//! The long run of the ethercrab backend against the emulator (ignored by `cargo test`; run by
//! `tools/ecat-soak/run`): the stage under SCHED_FIFO (90, CPU 1, mlockall), the emulator under
//! SCHED_FIFO (95, CPU 0: it plays the hardware, nothing on a shared host may starve it; a
//! co-tenant's busy loop at the same priority would, FIFO does not share), this test as planner
//! under SCHED_FIFO (85, CPU 0), the issue's
//! topology with DC, 1 kHz, a reply held back `SOAK_LATE_US` (3000) every `SOAK_LATE_EVERY`
//! (1000) cycles, for `SOAK_SECONDS` (600). Then one unplug and replug.
//!
//! Prints: cycles run, missed exchanges, bus losses (goal 0), the largest gap between two
//! published joint states (their `t_produced_ns`, consecutive sequence numbers only; drops of
//! this consumer are counted apart), unplug-to-fault and replug-to-process-data times, and the
//! DC system time difference and SYNC0 phase the emulator measured.

mod support;

use std::time::{Duration, Instant};
use support::veth::{Harness, stage_ready};
use touchplan_ecat_emu::runner::{Control, RunOptions, apply_rt};
use touchplan_ethercat::cycle::BUS_LOST;
use touchplan_ethercat::errors;
use touchplan_ipc::{JointState, StageState, monotonic_ns};

fn env(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn dc_summary(stats: &serde_json::Value) -> Vec<serde_json::Value> {
    stats["subdevices"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter(|s| s["dc"]["sync0_running"] == true)
                .map(|s| {
                    serde_json::json!({
                        "name": s["name"],
                        "system_time_diff_ns": s["dc"]["system_time_diff_ns"],
                        "compensations": s["dc"]["compensations"],
                        "phase": s["dc"]["phase"],
                    })
                })
                .collect()
        })
        .unwrap_or_default()
}

fn percentile(sorted: &[u64], p: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[test]
#[ignore = "the long soak: tools/ecat-soak/run"]
fn soak() {
    let seconds = env("SOAK_SECONDS", 600);
    let every = env("SOAK_LATE_EVERY", 1000);
    let late_us = env("SOAK_LATE_US", 3000);
    let with_rt = env("SOAK_RT", 1) == 1;
    let rt = if with_rt {
        "bus_lost_ms = 100\n[rt]\nfifo_priority = 90\ncpu_affinity = [1]\nmlockall = true\n"
    } else {
        "bus_lost_ms = 100\n"
    };
    let emu_opts = RunOptions {
        busy_poll: false,
        fifo_priority: with_rt.then_some(95),
        cpu: with_rt.then_some(0),
    };
    let Some(mut h) = Harness::up("ecat-soak", "csv", rt, emu_opts, "info") else {
        return;
    };
    if let Err(e) = apply_rt(&RunOptions {
        busy_poll: false,
        fifo_priority: with_rt.then_some(85),
        cpu: with_rt.then_some(0),
    }) {
        eprintln!("NOTICE: the test thread runs without real-time priority: {e}");
    }
    stage_ready(&mut h);
    // settle the DC (phase lock, drift compensation), then look at the emulator
    h.run(Duration::from_secs(2), |_, _, _| None::<()>);
    let start_stats = h.emu.stats();
    let dc_start = dc_summary(&start_stats);
    let delayed0 = start_stats["bus"]["delayed"].as_u64().unwrap_or(0);
    h.emu.send(Control::Delay { us: late_us, every });
    h.velocity = 0.05;
    let mut last_seq: Option<u64> = None;
    let mut last_t = 0u64;
    let mut last_cycle = 0u64;
    let mut gaps: Vec<u64> = Vec::with_capacity((seconds as usize + 10) * 1000);
    let (mut samples, mut seq_gaps, mut cycle_skips, mut stale, mut lost, mut faults) =
        (0u64, 0u64, 0u64, 0u64, 0u64, 0u64);
    let mut was_lost = false;
    let mut was_fault = false;
    let t0 = Instant::now();
    let end = Duration::from_secs(seconds);
    let mut next_report = Duration::from_secs(60);
    while t0.elapsed() < end {
        h.run(Duration::from_millis(500), |s: &JointState, st, _| {
            samples += 1;
            if let Some(p) = last_seq {
                if s.header.seq == p + 1 {
                    gaps.push(s.header.t_produced_ns.saturating_sub(last_t));
                    if s.header.cycle > last_cycle + 1 {
                        cycle_skips += s.header.cycle - last_cycle - 1;
                    }
                } else {
                    seq_gaps += s.header.seq.saturating_sub(p + 1);
                }
            }
            last_seq = Some(s.header.seq);
            last_t = s.header.t_produced_ns;
            last_cycle = s.header.cycle;
            if s.flags & JointState::INPUTS_STALE != 0 {
                stale += 1;
            }
            let l = s.flags & BUS_LOST != 0;
            if l && !was_lost {
                lost += 1;
            }
            was_lost = l;
            let f = st == StageState::Fault;
            if f && !was_fault {
                faults += 1;
            }
            was_fault = f;
            None::<()>
        });
        h.velocity = -h.velocity;
        if t0.elapsed() >= next_report {
            eprintln!(
                "soak: {:?} {samples} joint states, {stale} stale, {lost} bus lost",
                t0.elapsed()
            );
            next_report += Duration::from_secs(60);
        }
    }
    h.emu.send(Control::DelayOff);
    h.velocity = 0.0;
    let end_stats = h.emu.stats();
    let delayed = end_stats["bus"]["delayed"].as_u64().unwrap_or(0) - delayed0;
    let hb_cycles_misses = (h.code, h.state);
    let beat_end = h.beat;
    gaps.sort_unstable();
    // unplug and replug
    let t_unplug = monotonic_ns();
    h.emu.send(Control::Unplug(0));
    let fault = h
        .run(Duration::from_secs(5), |s, st, code| {
            (st == StageState::Fault && code == errors::BUS_LOST && s.flags & BUS_LOST != 0)
                .then(monotonic_ns)
        })
        .expect("Fault after the unplug");
    std::thread::sleep(Duration::from_millis(200));
    let t_replug = monotonic_ns();
    h.emu.send(Control::Replug);
    let back = h
        .run(Duration::from_secs(30), |s, _, _| {
            (s.flags & (BUS_LOST | JointState::INPUTS_STALE) == 0).then(monotonic_ns)
        })
        .expect("re-initialised");
    let op_after_replug = h.emu.stats()["subdevices"]
        .as_array()
        .and_then(|a| {
            a.iter()
                .map(|s| s["stats"]["op_since_ns"].as_u64())
                .min()
                .flatten()
        })
        .unwrap_or(0);
    let result = serde_json::json!({
        "seconds": seconds,
        "late_reply": { "every_cycles": every, "held_us": late_us, "held_replies": delayed },
        "joint_states": samples,
        "consumer_drops": seq_gaps,
        "stage_cycles_skipped": cycle_skips,
        "missed_exchanges_inputs_stale": stale,
        "bus_lost": lost,
        "faults": faults,
        "gap_ns": {
            "p50": percentile(&gaps, 0.5),
            "p99": percentile(&gaps, 0.99),
            "p999": percentile(&gaps, 0.999),
            "max": gaps.last().copied().unwrap_or(0),
        },
        "unplug_to_fault_ms": (fault - t_unplug) as f64 / 1e6,
        "replug_to_process_data_ms": (back - t_replug) as f64 / 1e6,
        "replug_to_op_in_emulator_ms": op_after_replug.saturating_sub(t_replug) as f64 / 1e6,
        "dc_after_startup": dc_start,
        "dc_at_end": dc_summary(&end_stats),
        "stage_heartbeat": {
            "cycles": beat_end.0,
            "deadline_misses": beat_end.1,
            "error_code": hb_cycles_misses.0,
            "state": format!("{:?}", hb_cycles_misses.1),
        },
    });
    println!("SOAK RESULT {result}");
    // SAFETY: signalling our own child (its counters go to the log at exit).
    unsafe { libc::kill(h.child.pid(), libc::SIGTERM) };
    let _ = h.child.wait_timeout(Duration::from_secs(10));
    assert_eq!(lost, 0, "bus lost during the soak");
}
