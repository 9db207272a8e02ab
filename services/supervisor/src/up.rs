//! `touchplan up`: start the stages of a launch file in order, watch them, keep the relay
//! refreshed while everything is well, and stop everything in reverse order at the end.
//!
//! Two threads. The dead-man thread ([`crate::deadman`]) only refreshes the relay. The watch
//! thread (this loop) does everything else: it wakes on SIGCHLD (a signalfd), on its 10 ms tick
//! and on the earliest due restart; reaps exits, takes heartbeats (bound to the instance),
//! applies the life-cycle rules, keeps the planner's active goal for the next instance,
//! publishes the roster, answers control requests and tells systemd how it is.

use crate::deadman::DeadMan;
use crate::launch::Launch;
use crate::notify::Notifier;
use crate::phase::WatchPhase;
use crate::watch::{Bus, Watch};
use anyhow::Context;
use std::os::fd::AsRawFd;
use std::path::Path;
use std::time::{Duration, Instant};
use touchplan_ipc::control::ControlServer;
use touchplan_ipc::{
    ActiveGoal, ControlRequest, IoxNode, Publisher, Roster, StageState, monotonic_ns, topics,
};
use touchplan_runtime::cli::CommonArgs;
use touchplan_runtime::{Stage, Wake};

/// The watch's own period: control requests, timeouts and the watchdog are looked at this often.
const WATCH_PERIOD: Duration = Duration::from_millis(10);

struct SupervisorBus<'a> {
    node: &'a IoxNode,
    roster: &'a mut Publisher<Roster>,
}

impl Bus for SupervisorBus<'_> {
    fn remove_dead_nodes(&mut self) -> usize {
        let c = self.node.try_cleanup_dead_nodes();
        if c.cleanups > 0 {
            tracing::debug!(nodes = c.cleanups, "removed dead iceoryx2 nodes");
        }
        c.cleanups as usize
    }

    fn publish_roster(&mut self, roster: &Roster) {
        if let Err(e) = self.roster.send(*roster) {
            tracing::warn!("cannot publish the roster: {e}");
        }
    }
}

/// The planner's active goal, kept across planner instances (see [`ActiveGoal`]).
struct GoalKeeper {
    from_planner: touchplan_ipc::Subscriber<ActiveGoal>,
    kept: Publisher<ActiveGoal>,
    forged: u64,
}

impl GoalKeeper {
    /// Takes the newest active goal of the current planner instance (pid), republishes it.
    fn poll(&mut self, planner_pid: u32) -> anyhow::Result<()> {
        let mut newest = None;
        let forged = &mut self.forged;
        self.from_planner.for_each_with_origin(|g, origin| {
            if planner_pid != 0 && origin.pid == planner_pid {
                newest = Some(*g);
            } else {
                *forged += 1;
                if forged.is_power_of_two() {
                    tracing::warn!(
                        sender_pid = origin.pid,
                        planner_pid,
                        total = *forged,
                        "ignoring an active goal that does not come from the planner's instance (forged)"
                    );
                }
            }
        })?;
        if let Some(g) = newest {
            self.kept.send_unstamped(g)?;
        }
        // A new planner instance subscribed since: it gets the kept goal now.
        self.kept.update_connections()?;
        Ok(())
    }
}

/// Slow steps of the watch (longer than [`crate::phase::SLOW_PHASE`]), said once per episode:
/// the first of an episode at once, then at most one line every [`SlowSteps::QUIET`] with the
/// count and the slowest step since.
#[derive(Default)]
struct SlowSteps {
    last_said: Option<Instant>,
    since: u64,
    worst: Option<(WatchPhase, Duration)>,
}

impl SlowSteps {
    const QUIET: Duration = Duration::from_secs(10);

    fn note(&mut self, slow: Option<(WatchPhase, Duration)>) {
        let now = Instant::now();
        if let Some((p, d)) = slow {
            self.since += 1;
            if self.worst.is_none_or(|(_, w)| d > w) {
                self.worst = Some((p, d));
            }
        }
        let Some((p, d)) = self.worst else { return };
        if self
            .last_said
            .is_none_or(|t| now.duration_since(t) >= Self::QUIET)
        {
            tracing::warn!(
                slow_steps = self.since,
                slowest_ms = d.as_secs_f64() * 1e3,
                step = %p,
                "the supervisor's watch is slow: the host may not keep up (the dead-man cuts power past power.watch_timeout_ms)"
            );
            self.last_said = Some(now);
            self.since = 0;
            self.worst = None;
        }
    }
}

/// Runs the pipeline of the launch file `path` until stopped (or for `duration` s, if > 0).
pub fn up(common: &CommonArgs, path: &Path, duration: f64) -> anyhow::Result<()> {
    // SIGCHLD is read from a signalfd: blocked before any thread exists (the log forwarders).
    let sigchld = touchplan_runtime::signals::child_exit_signalfd()
        .context("blocking SIGCHLD for the watch")?;
    let mut launch = Launch::load(path)?;
    // Before anything starts: every command resolves, every file an argument names is readable.
    launch.check(path)?;
    let ns = common.namespace()?;
    let started = Instant::now();
    let mut sup = Stage::builder("supervisor")
        .namespace(ns.clone())
        .create()?;
    // The supervisor's own clock is the host's, whatever its environment says: its refreshes
    // of the power relay's dead-man are about the host (the stages' clock is the launch's).
    touchplan_ipc::time::set_mode(touchplan_ipc::time::ClockMode::RealTime);
    let control =
        ControlServer::create(sup.node(), &ns).context("serving touchplan's control service")?;
    let beats = topics::HEARTBEAT.subscriber(sup.node(), &ns, 256)?;
    let mut roster = topics::ROSTER.publisher(sup.node(), &ns)?;
    let mut goals = GoalKeeper {
        from_planner: topics::ACTIVE_GOAL.subscriber(sup.node(), &ns, 8)?,
        kept: topics::KEPT_GOAL.publisher(sup.node(), &ns)?,
        forged: 0,
    };
    let tick = touchplan_runtime::PeriodicTimer::new(WATCH_PERIOD)?;
    let tick_token = sup.attach(&tick)?;
    let child_token = sup.attach_fd(sigchld.as_raw_fd())?;
    // Leftovers of a crashed earlier run in this domain go before anything starts.
    let cleaned = sup.node().try_cleanup_dead_nodes();
    if cleaned.cleanups > 0 {
        tracing::info!(
            nodes = cleaned.cleanups,
            "removed dead iceoryx2 nodes of an earlier run"
        );
    }
    let mut deadman = DeadMan::start(&launch.power, &launch.rt, sup.iox_settings(), &ns)
        .with_context(|| format!("{}: opening the power relay", path.display()))?;
    // The watch thread's own real-time settings (after the dead-man thread took its own).
    let _watch_rt = if launch.watch_rt.fifo_priority.is_some()
        || !launch.watch_rt.cpu_affinity.is_empty()
    {
        match launch.watch_rt.apply() {
            Ok(g) => Some(g),
            Err(e) => {
                tracing::warn!(error = %e, "watch_rt not applied; the watch runs under the normal scheduler");
                None
            }
        }
    } else {
        None
    };
    // Our own shared memory gets its pages now: a full /dev/shm is an error here, not a SIGBUS
    // of the supervisor later.
    sup.ready()
        .context("preparing the supervisor's shared memory")?;
    let mut notify = Notifier::from_env();
    let end = (duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(duration));
    let mut watch = Watch::new(&launch, common);
    let phase = deadman.phase_mark();
    watch.set_phase_mark(phase.clone());
    let mut slow = SlowSteps::default();
    let mut stop_reason: Option<String> = None;
    let mut next = 0; // the next stage of the launch file to start
    let mut running = false;
    let mut result = Ok(());
    loop {
        deadman.watch_alive();
        let mut bus = SupervisorBus {
            node: sup.node(),
            roster: &mut roster,
        };
        // Start in order: each must report Ready (restarted by its policy meanwhile).
        if !running && stop_reason.is_none() && watch.gave_up().is_none() {
            let previous_ready = next == 0 || watch.slots()[next - 1].is_ready();
            if previous_ready && next > 0 && next <= watch.slots().len() {
                let s = &watch.slots()[next - 1];
                tracing::info!(stage = %s.spec().name, pid = s.pid(), "ready");
            }
            if previous_ready {
                phase.enter(WatchPhase::Starting);
                if let Some(spec) = launch.stages.get(next) {
                    tracing::info!(stage = %spec.name, command = %spec.command, "starting");
                    watch.start(next, &mut bus);
                    next += 1;
                } else {
                    running = true;
                    watch.power_on();
                    sup.set_state(StageState::Running);
                    if watch.energize() {
                        tracing::info!("all stages ready: power on");
                    }
                    notify.ready(&format!("{} stages running", watch.slots().len()));
                }
            }
        }
        deadman.set(watch.energize());
        // Wait for an exit, the tick, or the earliest due restart.
        let deadline = watch.next_due(running && stop_reason.is_none()).map(|t| {
            monotonic_ns() + t.saturating_duration_since(Instant::now()).as_nanos() as u64
        });
        phase.enter(WatchPhase::Waiting);
        let woke = sup.wait(deadline)?;
        phase.enter(WatchPhase::ReadingGoal);
        match woke {
            Wake::Terminate(sig) => {
                stop_reason.get_or_insert_with(|| format!("signal {sig}"));
            }
            Wake::Ready(r) => {
                if r.contains(child_token) {
                    while touchplan_runtime::signals::read_signal(&sigchld).is_some() {}
                }
                if r.contains(tick_token) {
                    tick.try_tick()?;
                }
            }
            Wake::Deadline => {}
        }
        deadman.watch_alive();
        // The planner's newest active goal first: a dead instance's last samples are read
        // before its resources go with the restart.
        let planner = watch
            .slots()
            .iter()
            .find(|s| s.spec().name == "planner")
            .map_or(0, |s| s.pid());
        goals.poll(planner)?;
        // A new instance subscribed since the last change gets the roster now.
        roster.update_connections()?;
        let mut bus = SupervisorBus {
            node: sup.node(),
            roster: &mut roster,
        };
        // Exits first, and their immediate restarts (or promotions) in the same pass.
        phase.enter(WatchPhase::Reaping);
        watch.reap(&mut bus);
        phase.enter(WatchPhase::Heartbeats);
        beats.for_each_with_origin(|b, origin| watch.on_beat(b, origin))?;
        phase.enter(WatchPhase::Checking);
        watch.check(running && stop_reason.is_none(), &mut bus);

        if let Some(lapse) = deadman.lapse() {
            watch.cut(lapse.to_string());
        }
        deadman.set(watch.energize());
        let state = if stop_reason.is_some() {
            StageState::Stopping
        } else if !running {
            StageState::Starting
        } else if watch.latched_off().is_some() {
            StageState::Degraded
        } else {
            StageState::Running
        };
        let gap = deadman.stats().max_gap_ns;
        phase.enter(WatchPhase::Control);
        control.poll(|req| {
            let mut r = match req.op {
                ControlRequest::STATUS => watch.status(true, "", state),
                ControlRequest::STOP => {
                    stop_reason.get_or_insert_with(|| "touchplan stop".into());
                    watch.status(true, "stopping", StageState::Stopping)
                }
                ControlRequest::POWER_ON => match watch.request_power_on(running) {
                    Ok(msg) => {
                        deadman.clear_lapse();
                        deadman.set(watch.energize());
                        watch.status(true, &msg, state)
                    }
                    Err(msg) => watch.status(false, &msg, state),
                },
                ControlRequest::RESTART => {
                    match watch.request_restart(req.stage_name(), &mut bus) {
                        Ok(msg) => watch.status(true, &msg, state),
                        Err(msg) => watch.status(false, &msg, state),
                    }
                }
                op => watch.status(false, &format!("unknown request {op}"), state),
            };
            r.max_refresh_gap_ns = gap;
            r
        })?;
        if watch.gave_up().is_none() && stop_reason.is_none() {
            notify.watchdog();
        }
        // A step that took long is said in words, once per episode.
        phase.enter(WatchPhase::Waiting);
        slow.note(phase.take_slow());
        if let Some(why) = watch.gave_up() {
            result = Err(anyhow::anyhow!("{why}"));
            break;
        }
        if stop_reason.is_some() {
            break;
        }
        if end.is_some_and(|e| Instant::now() >= e) {
            stop_reason = Some(format!("--duration {duration} s"));
            break;
        }
    }
    let why = watch
        .gave_up()
        .map(str::to_string)
        .or(stop_reason)
        .unwrap_or_default();
    tracing::info!(reason = %why, uptime_s = started.elapsed().as_secs_f64(), "stopping: power cut");
    notify.stopping(&why);
    sup.set_state(StageState::Stopping);
    deadman.set(false);
    watch.stop_all();
    deadman.stop();
    let stats = deadman.stats();
    tracing::info!(
        refreshes = stats.refreshes,
        largest_gap_ms = stats.max_gap_ns as f64 / 1e6,
        "power relay refresh"
    );
    drop(control);
    sup.shutdown();
    result
}
