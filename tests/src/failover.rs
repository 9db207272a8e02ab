//! Repeated failovers of the planner with a goal in progress: the support of the failover
//! tests (`tests/tests/failover.rs`, `tests/tests/load.rs`) and of their long version
//! (`tools/faults/run`).
//!
//! [`Failovers::run`] sends a goal (a closed path of way-points around the tip's start, long
//! enough to outlast every kill), lets the client that sent it go away (or keeps it), kills the
//! planner's instance with SIGKILL `rounds` times at random intervals of 1-3 s, waits for the
//! goal to complete, and measures from its own subscriptions:
//!
//! - per kill: the time to the first joint command of the next instance (`t_produced_ns` of the
//!   first command from another process, iceoryx2's sample origin) and the commands lost
//!   (cycles without a command in between);
//! - the goal: its acknowledgement, the way-points reached (never fewer than before: a new
//!   instance continues, it does not start over), its end (Done, the tip at the end point);
//! - power: every relay change (it must never drop), the supervisor's largest refresh gap, and
//!   the refresh gaps seen on `power/command`.

use crate::Sandbox;
use crate::pipeline::Pipeline;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use touchplan_ipc::*;
use touchplan_runtime::create_node;

/// The id of the goal the scenario sends.
pub const GOAL_ID: u64 = 4242;

/// What one run measured.
#[derive(Debug, Clone, Default)]
pub struct FailoverReport {
    /// Per kill: the killed pid, kill time (ns), first command of the next instance (ns after
    /// the kill; None: none came), commands lost.
    pub kills: Vec<(u32, u64, Option<u64>, u64)>,
    /// The goal's final status.
    pub final_status: PlannerStatus,
    /// The fewest way-points reached after having reached more (0 = never went back).
    pub went_back: u32,
    /// Whether the goal ended Done with our id.
    pub done: bool,
    /// Distance of the tip from the goal's end point at the end (m).
    pub end_error: f64,
    /// Relay changes seen: (ns, energized).
    pub relay: Vec<(u64, bool)>,
    /// The largest gap between two energizing `power/command` refreshes seen (ns).
    pub refresh_gap_seen_ns: u64,
    /// The supervisor's own largest refresh gap (ns).
    pub refresh_gap_reported_ns: u64,
    /// Whether a GOAL_RESUMED status was seen (a new instance took the goal over).
    pub resumed_seen: bool,
    /// The supervisor's message at the end (why power is latched off, if it is).
    pub supervisor_message: String,
    /// Every stage at the end as `touchplan status` has it (name, pid, state, standby, notes).
    pub stages_at_end: String,
    /// The pid that sent the final status and its age at the end (s).
    pub final_status_from: (u32, f64),
    /// The goal's way-points.
    pub corners: [[f64; 3]; 4],
}

impl FailoverReport {
    /// Restart gaps (ms) of the kills that got a new command.
    pub fn gaps_ms(&self) -> Vec<f64> {
        let mut g: Vec<f64> = self
            .kills
            .iter()
            .filter_map(|k| k.2.map(|ns| ns as f64 / 1e6))
            .collect();
        g.sort_by(f64::total_cmp);
        g
    }

    /// min / median / p95 / max of [`Self::gaps_ms`].
    pub fn gap_stats(&self) -> [f64; 4] {
        let g = self.gaps_ms();
        if g.is_empty() {
            return [f64::NAN; 4];
        }
        let q = |p: f64| g[((g.len() - 1) as f64 * p).round() as usize];
        [g[0], q(0.5), q(0.95), g[g.len() - 1]]
    }

    /// Whether the relay dropped after it was first energized.
    pub fn power_lapsed(&self) -> bool {
        let first_on = self.relay.iter().position(|(_, e)| *e);
        first_on.is_some_and(|i| self.relay[i..].iter().any(|(_, e)| !e))
    }

    /// One paragraph for the test output and the long tool.
    pub fn summary(&self, label: &str) -> String {
        let [min, med, p95, max] = self.gap_stats();
        let lost: Vec<u64> = self.kills.iter().map(|k| k.3).collect();
        let lost_max = lost.iter().max().copied().unwrap_or(0);
        let lost_mean = lost.iter().sum::<u64>() as f64 / lost.len().max(1) as f64;
        format!(
            "FAILOVER {label}: {} kills; kill -> first command of the new instance: min {min:.1} / median {med:.1} / p95 {p95:.1} / max {max:.1} ms; \
             commands lost per failover: mean {lost_mean:.1}, max {lost_max}; goal done: {} (end error {:.2} mm, reached {} of {}, state {}, progress {:.3}, w {:?}, w_d {:?}, corners {:?}, task error {:.2} mm, flags {:#x}, from pid {} {:.1} s before the end, went back: {}, resumed: {}); \
             power lapsed: {} ({:?}); largest refresh gap: {:.1} ms seen on power/command, {:.1} ms by the supervisor; stages at the end: {}",
            self.kills.len(),
            self.done,
            self.end_error * 1e3,
            self.final_status.goal_reached,
            self.final_status.goal_id,
            self.final_status.goal_state,
            self.final_status.goal_progress,
            self.final_status.w,
            self.final_status.w_d,
            self.corners,
            self.final_status.task_error * 1e3,
            self.final_status.flags,
            self.final_status_from.0,
            self.final_status_from.1,
            self.went_back,
            self.resumed_seen,
            self.power_lapsed(),
            self.supervisor_message,
            self.refresh_gap_seen_ns as f64 / 1e6,
            self.refresh_gap_reported_ns as f64 / 1e6,
            self.stages_at_end,
        )
    }
}

#[derive(Default)]
struct Seen {
    /// (t_produced_ns, cycle, origin pid) of every joint command.
    commands: Vec<(u64, u64, u32)>,
    status: Option<PlannerStatus>,
    /// The pid that sent the newest status, and when it came (monotonic ns).
    status_from: (u32, u64),
    max_reached: u32,
    went_back: u32,
    resumed: bool,
    relay: Vec<(u64, bool)>,
    last_on_refresh: Option<u64>,
    refresh_gap: u64,
}

/// The failover scenario's settings.
#[derive(Debug, Clone)]
pub struct Failovers {
    /// Kills of the planner.
    pub rounds: usize,
    /// Whether the goal's client stays (its goal in the service's history) or goes away.
    pub client_stays: bool,
    /// Seed of the kill intervals.
    pub seed: u64,
}

fn xorshift(s: &mut u64) -> f64 {
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    (*s >> 11) as f64 / (1u64 << 53) as f64
}

/// `text` (a launch file) with `extra` inserted after the `name = "<stage>"` line of every stage.
pub fn with_stage_lines(text: &str, extra: impl Fn(&str) -> String) -> String {
    let mut out = String::new();
    for line in text.lines() {
        out.push_str(line);
        out.push('\n');
        if let Some(name) = line
            .strip_prefix("name = \"")
            .and_then(|r| r.strip_suffix('"'))
        {
            out.push_str(&extra(name));
        }
    }
    out
}

/// The default launch with a restart budget for repeated kills and the given dead-man timing
/// (`power_ms`: timeout, refresh) and per-stage real-time settings (`rt`: FIFO priority, CPU).
///
/// `supervisor_rt`: the supervisor's dead-man thread at SCHED_FIFO 85 and its watch at 60 (as in
/// `target.toml`), on the CPU the stages do not use (CPU 0 unless the stages' `rt` names it).
/// A dead-man whose timeout is tighter than the host's scheduling outliers needs it: that is
/// the deployment such a timeout is for.
pub fn failover_launch(
    sb: &Sandbox,
    power_ms: Option<(u64, u64)>,
    rt: Option<(u8, usize)>,
    supervisor_rt: bool,
) -> std::path::PathBuf {
    let mut text = crate::shipped_launch("config/launch/sim.toml");
    if let Some((timeout, refresh)) = power_ms {
        text = text
            .replace("timeout_ms = 100", &format!("timeout_ms = {timeout}"))
            .replace("refresh_ms = 10", &format!("refresh_ms = {refresh}"));
    }
    if supervisor_rt {
        let other = match rt {
            Some((_, 0)) => 1,
            _ => 0,
        };
        text = text.replacen(
            "\n[power]",
            &format!(
                "\nrt = {{ fifo_priority = 85, cpu_affinity = [{other}] }}\n\
                 watch_rt = {{ fifo_priority = 60, cpu_affinity = [{other}] }}\n\n[power]"
            ),
            1,
        );
    }
    // A failover never waits for the cold-start backoff: make waiting for it obvious (1 s).
    let text = with_stage_lines(&text, |_| {
        let mut s = "max_restarts = 1000\nbackoff_ms = 1000\n".to_string();
        if let Some((prio, cpu)) = rt {
            s.push_str(&format!(
                "rt = {{ fifo_priority = {prio}, cpu_affinity = [{cpu}] }}\n"
            ));
        }
        s
    });
    let path = sb.dir.join("failover.toml");
    std::fs::write(&path, text).expect("write launch");
    path
}

impl Failovers {
    /// Runs the scenario on a running pipeline `p` (see the module docs).
    pub fn run(&self, p: &mut Pipeline) -> FailoverReport {
        let ns = p.sb.namespace.clone();
        let settings = p.sb.settings.clone();
        let seen = Arc::new(Mutex::new(Seen::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let watcher = {
            let (seen, stop, ns, settings) =
                (seen.clone(), stop.clone(), ns.clone(), settings.clone());
            std::thread::spawn(move || {
                let node = create_node("failover-watch", &settings).expect("node");
                let cmds = topics::JOINT_COMMAND
                    .subscriber(&node, &ns, 16)
                    .expect("cmd");
                let status = topics::PLANNER_STATUS
                    .subscriber(&node, &ns, 16)
                    .expect("st");
                let relay = topics::RELAY_STATE
                    .subscriber(&node, &ns, 16)
                    .expect("relay");
                let power = topics::POWER_COMMAND
                    .subscriber(&node, &ns, 16)
                    .expect("power");
                ready_tx.send(()).expect("ready");
                while !stop.load(Ordering::Relaxed) {
                    let mut s = seen.lock().expect("seen");
                    while let Ok(Some((c, o))) = cmds.next_with_origin() {
                        s.commands
                            .push((c.header.t_produced_ns, c.header.cycle, o.pid));
                    }
                    while let Ok(Some((st, o))) = status.next_with_origin() {
                        s.status_from = (o.pid, monotonic_ns());
                        if st.goal_reached < s.max_reached && st.goal_state != 0 {
                            s.went_back = s.went_back.max(s.max_reached - st.goal_reached);
                        }
                        s.max_reached = s.max_reached.max(st.goal_reached);
                        s.resumed |= st.flags & PlannerStatus::GOAL_RESUMED != 0;
                        s.status = Some(st);
                    }
                    while let Ok(Some(r)) = relay.next() {
                        let on = r.energized != 0;
                        if s.relay.last().is_none_or(|(_, e)| *e != on) {
                            s.relay.push((r.header.t_produced_ns, on));
                        }
                    }
                    while let Ok(Some(c)) = power.next() {
                        let t = c.header.t_produced_ns;
                        if c.energize != 0 {
                            if let Some(prev) = s.last_on_refresh {
                                s.refresh_gap = s.refresh_gap.max(t.saturating_sub(prev));
                            }
                            s.last_on_refresh = Some(t);
                        } else {
                            s.last_on_refresh = None;
                        }
                    }
                    drop(s);
                    std::thread::sleep(Duration::from_micros(500));
                }
            })
        };
        ready_rx.recv().expect("watcher");
        // The tip's start, from the planner's status.
        let start = crate::until(Duration::from_secs(10), || {
            seen.lock().expect("seen").status.map(|s| s.w)
        })
        .expect("no planner status");
        // A closed path around the start: a 10 cm square in a vertical plane, long enough to
        // outlast the kills (about 2 s apart).
        let path_len = 0.4;
        let duration = self.rounds as f64 * 2.5 + 6.0;
        let speed = (path_len / duration).max(0.004);
        let w = |dx: f64, dz: f64| [start[0] + dx, start[1], start[2] + dz];
        let corners = [w(0.0, 0.1), w(0.1, 0.1), w(0.1, 0.0), w(0.0, 0.0)];
        let goal_id = GOAL_ID;
        let mut g = TaskGoal {
            goal_id,
            count: corners.len() as u32,
            max_speed: speed,
            ..Default::default()
        };
        g.waypoints[..corners.len()].copy_from_slice(&corners);
        let client_node = create_node("failover-client", &settings).expect("client node");
        let mut client = topics::TASK_GOAL
            .publisher(&client_node, &ns)
            .expect("goal pub");
        client.send(g).expect("send goal");
        let accepted = crate::until(Duration::from_secs(5), || {
            seen.lock()
                .expect("seen")
                .status
                .filter(|s| s.goal_id == goal_id && s.goal_state == GoalState::Active as u32)
        });
        assert!(
            accepted.is_some(),
            "the goal was not acknowledged: {:?}",
            seen.lock().expect("seen").status
        );
        let mut keep = Some((client, client_node));
        if !self.client_stays {
            keep = None; // the client goes away: its goal leaves the service's history
        }
        let mut rng = self.seed | 1;
        let mut kills = Vec::new();
        let control = touchplan_ipc::control::ControlClient::open(&p.node, &ns).expect("control");
        // The planner's current instance, as the supervisor knows it.
        let planner_pid = || {
            control
                .call(
                    ControlRequest::new(ControlRequest::STATUS, ""),
                    Duration::from_secs(2),
                )
                .ok()
                .and_then(|r| {
                    r.stages()
                        .iter()
                        .find(|s| s.stage_name() == "planner")
                        .map(|s| s.pid)
                })
                .unwrap_or(0)
        };
        for _ in 0..self.rounds {
            std::thread::sleep(Duration::from_secs_f64(1.0 + 2.0 * xorshift(&mut rng)));
            let pid = planner_pid();
            assert_ne!(pid, 0, "no planner instance to kill");
            let before = seen.lock().expect("seen").commands.len();
            let t_kill = monotonic_ns();
            // SAFETY: killing the planner instance of our own sandbox.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            let next = crate::until(Duration::from_secs(5), || {
                let s = seen.lock().expect("seen");
                s.commands[before..]
                    .iter()
                    .find(|c| c.2 != pid && c.2 != 0)
                    .copied()
            });
            let (gap, lost, new_pid) = match next {
                Some((t, cycle, new_pid)) => {
                    let s = seen.lock().expect("seen");
                    let last_old = s.commands[..before]
                        .iter()
                        .rev()
                        .find(|c| c.2 == pid)
                        .map_or(cycle, |c| c.1);
                    (
                        Some(t.saturating_sub(t_kill)),
                        cycle.saturating_sub(last_old + 1),
                        new_pid,
                    )
                }
                None => (None, 0, 0),
            };
            kills.push((pid, t_kill, gap, lost));
            if new_pid == 0 {
                break;
            }
        }
        // The goal to its end.
        let done = crate::until(Duration::from_secs_f64(duration + 30.0), || {
            seen.lock().expect("seen").status.filter(|s| {
                s.goal_id == goal_id
                    && s.goal_state == GoalState::Done as u32
                    && s.task_error < 1e-3
            })
        });
        drop(keep);
        std::thread::sleep(Duration::from_millis(200));
        stop.store(true, Ordering::Relaxed);
        let _ = watcher.join();
        let s = seen.lock().expect("seen");
        let final_status = s.status.unwrap_or_default();
        let end = corners[corners.len() - 1];
        let end_error = (0..3)
            .map(|i| (final_status.w[i] - end[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let end_status = control
            .call(
                ControlRequest::new(ControlRequest::STATUS, ""),
                Duration::from_secs(2),
            )
            .ok();
        let gap_reported = end_status.map_or(0, |r| r.max_refresh_gap_ns);
        let supervisor_message = end_status
            .map(|r| r.message().to_string())
            .unwrap_or_default();
        let stages_at_end = end_status.map_or_else(
            || "(no answer to STATUS)".to_string(),
            |r| {
                r.stages()
                    .iter()
                    .map(|s| {
                        format!(
                            "{} pid {} state {} standby {} restarts {} cycles {}: {}",
                            s.stage_name(),
                            s.pid,
                            touchplan_ipc::StageState::from_code(s.state)
                                .map_or("none", |st| st.as_str()),
                            s.standby_pid,
                            s.restarts,
                            s.cycles,
                            s.last_error()
                        )
                    })
                    .collect::<Vec<_>>()
                    .join("; ")
            },
        );
        FailoverReport {
            kills,
            final_status,
            went_back: s.went_back,
            done: done.is_some(),
            end_error,
            relay: s.relay.clone(),
            refresh_gap_seen_ns: s.refresh_gap,
            refresh_gap_reported_ns: gap_reported,
            resumed_seen: s.resumed,
            supervisor_message,
            stages_at_end,
            corners,
            final_status_from: (
                s.status_from.0,
                monotonic_ns().saturating_sub(s.status_from.1) as f64 / 1e9,
            ),
        }
    }
}

/// Whether this process can run the real-time variants (root, for SCHED_FIFO).
pub fn can_use_fifo() -> bool {
    // SAFETY: geteuid has no failure mode.
    unsafe { libc::geteuid() == 0 }
}

/// The host's own scheduling latency, measured beside a run (a small cyclictest): a thread at
/// SCHED_FIFO `priority` on `cpu` (where permitted) wakes every `period` on an absolute clock
/// and records how late it woke. Ended and read by [`Baseline::finish`].
pub struct Baseline {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<(u64, u64)>>,
}

impl Baseline {
    /// Starts the measuring thread.
    pub fn start(priority: i32, cpu: usize, period: std::time::Duration) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let period_ns = period.as_nanos() as u64;
        let thread = std::thread::spawn(move || {
            // SAFETY: scheduling and affinity of the calling thread (pid 0), plain syscalls on
            // local values.
            unsafe {
                let param = libc::sched_param {
                    sched_priority: priority,
                };
                libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
            }
            let mut next = touchplan_ipc::monotonic_ns() + period_ns;
            let (mut worst, mut samples) = (0u64, 0u64);
            while !flag.load(Ordering::Relaxed) {
                let ts = libc::timespec {
                    tv_sec: (next / 1_000_000_000) as libc::time_t,
                    tv_nsec: (next % 1_000_000_000) as libc::c_long,
                };
                // SAFETY: an absolute sleep on CLOCK_MONOTONIC with a valid timespec.
                unsafe {
                    libc::clock_nanosleep(
                        libc::CLOCK_MONOTONIC,
                        libc::TIMER_ABSTIME,
                        &ts,
                        std::ptr::null_mut(),
                    )
                };
                let late = touchplan_ipc::monotonic_ns().saturating_sub(next);
                worst = worst.max(late);
                samples += 1;
                next += period_ns;
                let now = touchplan_ipc::monotonic_ns();
                if next < now {
                    next = now + period_ns; // a long stall: start again from now
                }
            }
            (worst, samples)
        });
        Self {
            stop,
            thread: Some(thread),
        }
    }

    /// Ends the measurement: (largest lateness in ns, samples).
    pub fn finish(mut self) -> (u64, u64) {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or((0, 0))
    }
}

/// A CPU load generator at normal priority on every CPU (`stress-ng --cpu 0`), killed on drop.
pub struct Load(std::process::Child);

impl Load {
    /// Starts `stress-ng`; None (with a notice) where it is not installed.
    pub fn start(seconds: u64) -> Option<Self> {
        match std::process::Command::new("stress-ng")
            .args(["--cpu", "0", "--timeout", &format!("{seconds}s"), "--quiet"])
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
        {
            Ok(c) => Some(Self(c)),
            Err(e) => {
                eprintln!("NOTICE: stress-ng cannot run ({e}): apt-get install stress-ng");
                None
            }
        }
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        // stress-ng's workers are its children: its process group goes with it.
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}
