//! The watch: every stage's processes (current instance and warm standby), their exits (reaped
//! on SIGCHLD), their heartbeats (taken only from the instance itself), and what that means for
//! power. The rules are [`crate::lifecycle`]'s; the watch carries out its actions on processes
//! and reports to the [`Bus`] (the supervisor's iceoryx2 side: the roster, dead-node cleanup).
//!
//! Claims are bound to the instance: a heartbeat is taken for a stage only when iceoryx2's own
//! sample header says it comes from the process the supervisor started for it (its pid is in
//! the payload too, but anybody can write a payload). Anything else naming the stage is
//! counted as forged, logged once per episode, and never acted on: it can neither cut power,
//! nor get an instance killed, nor hide a hung one.

use crate::launch::{Launch, StageSpec};
use crate::lifecycle::{Action, Exit, Lifecycle, Phase};
use crate::phase::{PhaseMark, WatchPhase};
use crate::spawn::{Output, spawn_as};
use std::path::PathBuf;
use std::process::Child;
use std::time::{Duration, Instant};
use touchplan_ipc::{
    ControlResponse, Heartbeat, MAX_STAGES, Origin, Roster, RosterEntry, StageState, StageStatus,
    write_name, write_text,
};
use touchplan_runtime::cli::CommonArgs;

/// What the watch needs of the supervisor's iceoryx2 side.
pub trait Bus {
    /// Removes the iceoryx2 resources of dead nodes (a dead instance's); returns how many.
    fn remove_dead_nodes(&mut self) -> usize;
    /// Publishes who speaks for which stage.
    fn publish_roster(&mut self, roster: &Roster);
}

/// A quiet gap this long ends an episode of forged heartbeats (the next one is logged again).
const FORGED_EPISODE_GAP: Duration = Duration::from_secs(1);
/// How many earlier instances' pids a slot remembers (their late heartbeats are not forged).
const PAST_PIDS: usize = 8;

/// One stage of the launch file and its processes.
pub struct Slot {
    life: Lifecycle,
    output: Output,
    child: Option<Child>,
    standby: Option<Child>,
    past_pids: Vec<u32>,
    forged: u32,
    forged_episode: Option<(Instant, u32)>,
}

impl Slot {
    /// The launch settings.
    pub fn spec(&self) -> &StageSpec {
        self.life.spec()
    }
    /// Its life cycle.
    pub fn life(&self) -> &Lifecycle {
        &self.life
    }
    /// Process id of the current instance (0 = none).
    pub fn pid(&self) -> u32 {
        self.life.pid()
    }
    /// The state of the current instance's newest heartbeat.
    pub fn state(&self) -> Option<StageState> {
        self.life.beat().and_then(|b| b.state)
    }
    /// Whether the instance reported Ready (or Running / Degraded).
    pub fn is_ready(&self) -> bool {
        self.child.is_some() && self.life.is_up()
    }
    /// Heartbeats naming this stage that did not come from its instance.
    pub fn forged(&self) -> u32 {
        self.forged
    }

    fn status(&self) -> StageStatus {
        let mut s = StageStatus::default();
        write_name(&mut s.name, &self.spec().name);
        if self.child.is_some() {
            s.pid = self.pid();
            s.uptime_ns = self.life.started_at().elapsed().as_nanos() as u64;
        }
        s.standby_pid = self.life.standby_pid();
        s.restarts = self.life.restarts();
        s.forged = self.forged;
        if let Some(b) = self.life.beat() {
            let hb = &b.heartbeat;
            s.state = hb.state;
            s.error_code = hb.error_code;
            s.cycles = hb.cycles;
            s.deadline_misses = hb.deadline_misses;
            s.worst_compute_ns = hb.worst_compute_ns;
        }
        write_text(&mut s.last_error, self.life.note());
        s
    }

    fn signal(&self, sig: i32) {
        let pid = self.pid();
        if self.child.is_some() && pid > 0 {
            // SAFETY: signalling our own child's process group and the child.
            unsafe {
                libc::kill(-(pid as i32), sig);
                libc::kill(pid as i32, sig);
            }
        }
    }

    /// SIGKILL to the instance's process group, then reap it.
    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            // SAFETY: signalling our own child's process group.
            unsafe { libc::kill(-(c.id() as i32), libc::SIGKILL) };
            let _ = c.kill();
            let _ = c.wait();
            self.remember(c.id());
        }
    }

    fn kill_standby(&mut self) {
        if let Some(mut c) = self.standby.take() {
            // SAFETY: signalling our own child's process group.
            unsafe { libc::kill(-(c.id() as i32), libc::SIGKILL) };
            let _ = c.kill();
            let _ = c.wait();
            self.remember(c.id());
        }
    }

    fn remember(&mut self, pid: u32) {
        if self.past_pids.len() == PAST_PIDS {
            self.past_pids.remove(0);
        }
        self.past_pids.push(pid);
    }

    /// A heartbeat naming this stage, from `origin`: taken, or counted as forged. Returns
    /// whether it was taken.
    fn beat(&mut self, b: &Heartbeat, origin: Origin, now: Instant) -> bool {
        let instance = self.pid();
        let standby = self.life.standby_pid();
        if origin.pid != 0 && origin.pid == b.pid {
            if b.pid == instance && self.child.is_some() {
                self.life.beat_from_instance(b, now);
                return true;
            }
            if b.pid == standby {
                self.life.standby_beat(StageState::from_code(b.state));
                return true;
            }
            if self.past_pids.contains(&b.pid) {
                return false; // a dead instance's last words
            }
        }
        self.forged += 1;
        let episode = match self.forged_episode {
            Some((last, n)) if now.duration_since(last) <= FORGED_EPISODE_GAP => (now, n + 1),
            _ => {
                tracing::warn!(
                    stage = %self.spec().name,
                    claimed_pid = b.pid,
                    sender_pid = origin.pid,
                    claimed_state = StageState::from_code(b.state).map_or("unknown", StageState::as_str),
                    total = self.forged,
                    "ignoring a heartbeat that does not come from the stage's instance (forged)"
                );
                (now, 1)
            }
        };
        self.forged_episode = Some(episode);
        false
    }
}

/// Every stage and the power decision.
pub struct Watch {
    slots: Vec<Slot>,
    energize: bool,
    latched_off: Option<String>,
    gave_up: Option<String>,
    stop_timeout: Duration,
    common: CommonArgs,
    root: PathBuf,
    started: Instant,
    roster_dirty: bool,
    phase: PhaseMark,
}

impl Watch {
    /// The watch of a launch file: every stage Pending.
    pub fn new(launch: &Launch, common: &CommonArgs) -> Self {
        let now = Instant::now();
        let slots = launch
            .stages
            .iter()
            .map(|spec| Slot {
                life: Lifecycle::new(spec, now),
                output: Output::new(launch.log_mode(spec), &launch.log_dir(), &spec.name),
                child: None,
                standby: None,
                past_pids: Vec::new(),
                forged: 0,
                forged_episode: None,
            })
            .collect();
        Self {
            slots,
            energize: false,
            latched_off: None,
            gave_up: None,
            stop_timeout: Duration::from_secs_f64(launch.stop_timeout_s),
            common: common.clone(),
            root: launch.root_dir.clone(),
            started: now,
            roster_dirty: true,
            phase: PhaseMark::default(),
        }
    }

    /// Marks the watch's steps in `mark` (the dead-man's: a stall is reported with its step).
    pub fn set_phase_mark(&mut self, mark: PhaseMark) {
        self.phase = mark;
    }

    /// The stages in start order.
    pub fn slots(&self) -> &[Slot] {
        &self.slots
    }

    /// Starts stage `i` (its turn in the start order).
    pub fn start(&mut self, i: usize, bus: &mut dyn Bus) {
        let actions = self.slots[i].life.start();
        self.run(i, actions, bus);
    }

    /// Whether the relay should be energized now.
    pub fn energize(&self) -> bool {
        self.energize && self.latched_off.is_none()
    }

    /// Asks for power (once every stage is Running); refused while latched off.
    pub fn power_on(&mut self) {
        self.energize = true;
    }

    /// Why power is latched off, if it is.
    pub fn latched_off(&self) -> Option<&str> {
        self.latched_off.as_deref()
    }

    /// The report of a stage that was given up (the supervisor must stop).
    pub fn gave_up(&self) -> Option<&str> {
        self.gave_up.as_deref()
    }

    /// Cuts power (latched until the supervisor restarts), for `why`.
    pub fn cut(&mut self, why: String) {
        if self.latched_off.is_none() {
            tracing::error!("power cut: {why}");
            self.latched_off = Some(why);
        }
    }

    /// A heartbeat from `origin` (any stage's: matched by name and bound to the instance).
    pub fn on_beat(&mut self, b: &Heartbeat, origin: Origin) {
        let now = Instant::now();
        let name = b.stage_name();
        let base = name
            .strip_suffix(touchplan_runtime::STANDBY_SUFFIX)
            .unwrap_or(name);
        if let Some(s) = self.slots.iter_mut().find(|s| s.spec().name == base) {
            s.beat(b, origin, now);
        }
    }

    /// Reaps every exited instance and standby (call it on SIGCHLD, and from every pass).
    pub fn reap(&mut self, bus: &mut dyn Bus) {
        let now = Instant::now();
        for i in 0..self.slots.len() {
            let s = &mut self.slots[i];
            if let Some(c) = s.standby.as_mut()
                && let Ok(Some(st)) = c.try_wait()
            {
                let pid = c.id();
                tracing::warn!(stage = %s.life.spec().name, status = %st, "standby instance ended");
                s.standby = None;
                s.remember(pid);
                s.life.standby_gone(now);
                self.roster_dirty = true;
            }
            let s = &mut self.slots[i];
            let Some(c) = s.child.as_mut() else { continue };
            let Ok(Some(st)) = c.try_wait() else { continue };
            let pid = c.id();
            s.child = None;
            s.remember(pid);
            use std::os::unix::process::ExitStatusExt;
            let exit = match (st.code(), st.signal()) {
                (Some(code), _) => Exit::Code(code),
                (None, Some(sig)) => Exit::Signal(sig),
                _ => Exit::Killed,
            };
            let why = format!("exited: {st}");
            self.report_failure(i, pid, exit, &why);
            let actions = self.slots[i].life.exited(exit, &why, now);
            self.run(i, actions, bus);
        }
    }

    /// The failure report: the reason and the stage's last lines (a clean exit is no failure).
    fn report_failure(&self, i: usize, pid: u32, exit: Exit, why: &str) {
        let s = &self.slots[i];
        if exit == Exit::Code(0) || matches!(s.life.phase(), Phase::Stopping { .. }) {
            tracing::info!(stage = %s.spec().name, %why, "instance ended");
            return;
        }
        let lines = s.output.last_lines(pid);
        if lines.is_empty() {
            tracing::warn!(stage = %s.spec().name, pid, reason = %why, "stage failed");
        } else {
            tracing::warn!(
                stage = %s.spec().name,
                pid,
                reason = %why,
                "stage failed; its last lines:\n    {}",
                lines.join("\n    ")
            );
        }
    }

    /// Timeouts, faults, due restarts and standbys. `running`: the pipeline is up.
    pub fn check(&mut self, running: bool, bus: &mut dyn Bus) {
        let now = Instant::now();
        for i in 0..self.slots.len() {
            let actions = self.slots[i].life.tick(now, running);
            if actions.first() == Some(&Action::Kill) {
                let why = self.slots[i].life.note().to_string();
                let pid = self.slots[i].pid();
                self.report_failure(i, pid, Exit::Killed, &why);
            }
            self.run(i, actions, bus);
        }
        if std::mem::take(&mut self.roster_dirty) {
            bus.publish_roster(&self.roster());
        }
    }

    /// Carries out a stage's actions (and what they lead to).
    fn run(&mut self, i: usize, actions: Vec<Action>, bus: &mut dyn Bus) {
        let now = Instant::now();
        let mut queue = std::collections::VecDeque::from(actions);
        while let Some(a) = queue.pop_front() {
            let s = &mut self.slots[i];
            match a {
                Action::Spawn => {
                    if s.child.is_some() {
                        self.phase.enter(WatchPhase::Killing);
                        s.kill(); // never two instances
                    }
                    if s.life.restarts() > 0 || s.life.phase() != Phase::Pending {
                        // The dead instance's iceoryx2 resources, before the new one opens its
                        // single-writer publishers (a new node also removes dead ones).
                        self.phase.enter(WatchPhase::RemovingDeadNodes);
                        bus.remove_dead_nodes();
                    }
                    self.phase.enter(WatchPhase::Spawning);
                    let s = &mut self.slots[i];
                    match spawn_as(s.spec(), &self.common, &s.output, &self.root, false) {
                        Ok(c) => {
                            let first = s.life.phase() == Phase::Pending;
                            s.life.started(c.id(), now);
                            if !first {
                                tracing::warn!(stage = %s.spec().name, pid = c.id(), restarts = s.life.restarts(), "restarting (cold start)");
                            }
                            s.child = Some(c);
                        }
                        Err(e) => {
                            tracing::error!(stage = %s.spec().name, "{e:#}");
                            s.life.start_failed(&format!("{e:#}"), now);
                        }
                    }
                    self.roster_dirty = true;
                }
                Action::Promote(pid) => {
                    // The dead instance's single-writer slots first.
                    let t0 = Instant::now();
                    self.phase.enter(WatchPhase::RemovingDeadNodes);
                    let removed = bus.remove_dead_nodes();
                    let cleanup_us = t0.elapsed().as_micros() as u64;
                    self.phase.enter(WatchPhase::Promoting);
                    let s = &mut self.slots[i];
                    let child = s.standby.take().filter(|c| c.id() == pid);
                    bus.publish_roster(&roster_of(&self.slots));
                    let s = &mut self.slots[i];
                    // SAFETY: signalling our own child.
                    let ok =
                        child.is_some() && unsafe { libc::kill(pid as i32, libc::SIGUSR1) } == 0;
                    if ok {
                        tracing::info!(stage = %s.spec().name, pid, removed_nodes = removed, cleanup_us, restarts = s.life.restarts(), "standby promoted");
                        s.child = child;
                    } else {
                        tracing::warn!(stage = %s.spec().name, pid, "standby gone before its promotion: cold start");
                        queue.extend(s.life.promote_failed(now));
                    }
                    self.roster_dirty = true;
                }
                Action::SpawnStandby => {
                    self.phase.enter(WatchPhase::Spawning);
                    match spawn_as(s.spec(), &self.common, &s.output, &self.root, true) {
                        Ok(c) => {
                            tracing::info!(stage = %s.spec().name, pid = c.id(), "standby started");
                            s.life.standby_started(c.id());
                            s.standby = Some(c);
                        }
                        Err(e) => {
                            tracing::warn!("standby of {}: {e:#}", s.spec().name);
                            s.life.standby_gone(now);
                        }
                    }
                    self.roster_dirty = true;
                }
                Action::Kill => {
                    tracing::warn!(stage = %s.spec().name, pid = s.pid(), reason = %s.life.note(), "killing");
                    self.phase.enter(WatchPhase::Killing);
                    s.kill();
                }
                Action::Terminate => s.signal(libc::SIGTERM),
                Action::KillStandby(_) => {
                    self.phase.enter(WatchPhase::Killing);
                    s.kill_standby();
                    self.roster_dirty = true;
                }
                Action::CutPower(why) => self.cut(why),
                Action::GiveUp(why) => {
                    tracing::error!("{why}");
                    self.cut(why.clone());
                    self.gave_up.get_or_insert(why);
                }
            }
        }
    }

    /// The roster: who speaks for which stage (the supervisor itself first).
    pub fn roster(&self) -> Roster {
        roster_of(&self.slots)
    }

    /// The earliest time [`Watch::check`] has a timer due.
    pub fn next_due(&self, running: bool) -> Option<Instant> {
        self.slots
            .iter()
            .filter_map(|s| s.life.next_due(running))
            .min()
    }

    /// `touchplan restart STAGE`.
    pub fn request_restart(&mut self, name: &str, bus: &mut dyn Bus) -> Result<String, String> {
        let Some(i) = self.slots.iter().position(|s| s.spec().name == name) else {
            let names: Vec<_> = self.slots.iter().map(|s| s.spec().name.as_str()).collect();
            return Err(format!("no stage {name:?} (stages: {})", names.join(", ")));
        };
        let power = self.energize();
        let old = self.slots[i].pid();
        let actions =
            self.slots[i]
                .life
                .request_restart(Instant::now(), self.stop_timeout, power)?;
        self.run(i, actions, bus);
        Ok(if old == 0 {
            format!("starting {name}")
        } else {
            format!("restarting {name} (pid {old} ends; the new instance reports Ready)")
        })
    }

    /// `touchplan power on`: clears a latched cut and asks for power again. Refused while the
    /// pipeline is still starting or stopping, after a give-up, while a stage is not up (no
    /// instance, or not yet Ready) or while any stage reports Fault.
    pub fn request_power_on(&mut self, running: bool) -> Result<String, String> {
        if let Some(why) = &self.gave_up {
            return Err(format!("the supervisor gave up ({why}); start it again"));
        }
        if !running {
            return Err("the pipeline is not running yet (stages are starting)".into());
        }
        for s in &self.slots {
            if !s.is_ready() {
                return Err(format!(
                    "stage {} is not up ({})",
                    s.spec().name,
                    s.life.note()
                ));
            }
            if s.state() == Some(StageState::Fault) {
                let code = s.life.beat().map_or(0, |b| b.heartbeat.error_code);
                return Err(format!(
                    "stage {} reports Fault (error code {code:#010x})",
                    s.spec().name
                ));
            }
        }
        let was = self.latched_off.take();
        self.energize = true;
        Ok(match was {
            Some(why) => {
                tracing::warn!(was = %why, "power on by request: the latched cut is cleared");
                format!("power on (the cut was: {why})")
            }
            None => "power is on".to_string(),
        })
    }

    /// The status table.
    pub fn status(&self, ok: bool, message: &str, state: StageState) -> ControlResponse {
        let mut r = ControlResponse {
            ok: u32::from(ok),
            supervisor_pid: std::process::id(),
            energized: u32::from(self.energize()),
            state: state as u32,
            uptime_ns: self.started.elapsed().as_nanos() as u64,
            ..Default::default()
        };
        let msg = match (&self.latched_off, message.is_empty()) {
            (Some(why), true) => format!("power latched off: {why}"),
            _ => message.to_string(),
        };
        write_text(&mut r.message, &msg);
        for (dst, s) in r.stages.iter_mut().zip(self.slots.iter().take(MAX_STAGES)) {
            *dst = s.status();
            r.count += 1;
        }
        r
    }

    /// Stops every stage in reverse order: SIGTERM, then SIGKILL after the stop timeout.
    pub fn stop_all(&mut self) {
        for s in &mut self.slots {
            if let Some(c) = s.standby.as_mut() {
                // SAFETY: signalling our own child.
                unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            }
        }
        for i in (0..self.slots.len()).rev() {
            let timeout = self.stop_timeout;
            let s = &mut self.slots[i];
            let Some(child) = s.child.as_mut() else {
                continue;
            };
            let pid = child.id();
            // SAFETY: signalling our own child.
            unsafe { libc::kill(pid as i32, libc::SIGTERM) };
            let t0 = Instant::now();
            loop {
                match child.try_wait() {
                    Ok(Some(st)) => {
                        tracing::info!(stage = %s.spec().name, status = %st, "stopped");
                        s.child = None;
                        break;
                    }
                    Ok(None) if t0.elapsed() < timeout => {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    _ => {
                        tracing::warn!(stage = %s.spec().name, "no exit after SIGTERM: SIGKILL");
                        s.kill();
                        break;
                    }
                }
            }
            // Its process group too (a stage's own children).
            // SAFETY: signalling the (now leaderless) process group of our child.
            unsafe { libc::kill(-(pid as i32), libc::SIGKILL) };
        }
        let t0 = Instant::now();
        for s in &mut self.slots {
            while let Some(c) = s.standby.as_mut() {
                match c.try_wait() {
                    Ok(Some(_)) => s.standby = None,
                    Ok(None) if t0.elapsed() < self.stop_timeout => {
                        std::thread::sleep(Duration::from_millis(1))
                    }
                    _ => s.kill_standby(),
                }
            }
        }
    }
}

fn roster_of(slots: &[Slot]) -> Roster {
    let mut r = Roster::default();
    let mut entries = r.entries.iter_mut();
    if let Some(e) = entries.next() {
        write_name(&mut e.name, "supervisor");
        e.pid = std::process::id();
        r.count = 1;
    }
    for (e, s) in entries.zip(slots) {
        *e = RosterEntry::default();
        write_name(&mut e.name, &s.spec().name);
        e.pid = if s.child.is_some() { s.pid() } else { 0 };
        e.standby_pid = s.standby.as_ref().map_or(0, Child::id);
        r.count += 1;
    }
    r
}

#[cfg(test)]
mod tests;
