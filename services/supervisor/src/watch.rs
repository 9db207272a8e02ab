//! The watch: every stage's current instance, its exits (reaped on SIGCHLD), its heartbeats and
//! reported state, restarts by policy, and what that means for power.
//!
//! The supervisor's main loop feeds it ([`Watch::on_beat`], [`Watch::reap`], [`Watch::check`],
//! [`Watch::start_due`]) and reads [`Watch::energize`]; everything here is plain data and
//! processes, no iceoryx2 ports, so the rules are in one place:
//!
//! - an exit, a heartbeat silent past `heartbeat_timeout_ms` (or no Ready within
//!   `start_timeout_s`), a Running heartbeat whose `cycles` stands still past `stall_timeout_ms`
//!   (a stage alive but stalled) and a reported Fault of a non-critical stage end the instance;
//!   its restart policy and intensity decide ([`crate::policy`]);
//! - a critical stage's failure cuts power at once (latched until the supervisor restarts); a
//!   critical stage that reports Fault (the ethercat stage on a drive fault) keeps running and
//!   holding the bus, with power cut;
//! - a stage past its restart intensity is given up: power cut, the supervisor stops.

use crate::launch::{Launch, StageSpec};
use crate::policy::{Decision, Ending, RestartTracker};
use crate::spawn::{Output, spawn, spawn_as};
use std::process::Child;
use std::time::{Duration, Instant};
use touchplan_ipc::cli::CommonArgs;
use touchplan_ipc::{
    ControlResponse, Heartbeat, MAX_STAGES, StageState, StageStatus, write_name, write_text,
};

/// One stage of the launch file and its current instance.
pub struct Slot {
    /// The launch settings.
    pub spec: StageSpec,
    output: Output,
    child: Option<Child>,
    /// Process id of the current instance (0 = none).
    pub pid: u32,
    started: Instant,
    last_beat: Option<Instant>,
    beat: Option<Heartbeat>,
    tracker: RestartTracker,
    restart_at: Option<Instant>,
    /// Restarts done.
    pub restarts: u32,
    note: String,
    kill_at: Option<Instant>,
    manual_restart: bool,
    standby: Option<Child>,
    standby_ready: bool,
    standby_due: Option<Instant>,
    promote: bool,
    fault_seen: bool,
    /// The newest `cycles` of a Running beat and when it last changed.
    progress: Option<(u64, Instant)>,
}

impl Slot {
    fn new(spec: &StageSpec, output: Output) -> Self {
        Self {
            spec: spec.clone(),
            output,
            child: None,
            pid: 0,
            started: Instant::now(),
            last_beat: None,
            beat: None,
            tracker: RestartTracker::new(spec),
            restart_at: None,
            restarts: 0,
            note: String::new(),
            kill_at: None,
            manual_restart: false,
            standby: None,
            standby_ready: false,
            standby_due: None,
            promote: false,
            fault_seen: false,
            progress: None,
        }
    }

    fn standby_pid(&self) -> Option<u32> {
        self.standby.as_ref().map(Child::id)
    }

    /// Makes the ready standby the current instance (SIGUSR1); false if there is none.
    fn promote_standby(&mut self) -> bool {
        if !self.standby_ready {
            return false;
        }
        let Some(child) = self.standby.take() else {
            return false;
        };
        self.standby_ready = false;
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGUSR1) };
        self.pid = child.id();
        self.child = Some(child);
        self.started = Instant::now();
        self.last_beat = None;
        self.beat = None;
        self.restart_at = None;
        self.kill_at = None;
        self.progress = None;
        // The next standby when the new instance has settled.
        self.standby_due = Some(Instant::now() + STANDBY_DELAY);
        true
    }

    fn kill_standby(&mut self) {
        if let Some(mut c) = self.standby.take() {
            // SAFETY: signalling our own child's process group and the child.
            unsafe {
                libc::kill(-(c.id() as i32), libc::SIGKILL);
            }
            let _ = c.kill();
            let _ = c.wait();
        }
        self.standby_ready = false;
    }

    fn start(&mut self, common: &CommonArgs) -> anyhow::Result<()> {
        let child = spawn(&self.spec, common, &self.output)?;
        self.pid = child.id();
        self.child = Some(child);
        self.started = Instant::now();
        self.last_beat = None;
        self.beat = None;
        self.restart_at = None;
        self.kill_at = None;
        self.progress = None;
        Ok(())
    }

    /// The state of the newest heartbeat of the current instance.
    pub fn state(&self) -> Option<StageState> {
        self.beat.and_then(|b| StageState::from_code(b.state))
    }

    /// Running and Ready (or Running / Degraded) in its heartbeat.
    pub fn is_ready(&self) -> bool {
        self.child.is_some()
            && matches!(
                self.state(),
                Some(StageState::Ready | StageState::Running | StageState::Degraded)
            )
    }

    /// Whether an instance is running.
    pub fn is_alive(&self) -> bool {
        self.child.is_some()
    }

    fn signal(&self, sig: i32) {
        if self.child.is_some() && self.pid > 0 {
            // SAFETY: signalling our own child's process group and the child.
            unsafe {
                libc::kill(-(self.pid as i32), sig);
                libc::kill(self.pid as i32, sig);
            }
        }
    }

    /// SIGKILL to the stage's process group, then reap it.
    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            self.signal(libc::SIGKILL);
            let _ = c.kill();
            let _ = c.wait();
        }
        self.kill_at = None;
    }

    fn status(&self) -> StageStatus {
        let mut s = StageStatus::default();
        write_name(&mut s.name, &self.spec.name);
        if self.child.is_some() {
            s.pid = self.pid;
            s.uptime_ns = self.started.elapsed().as_nanos() as u64;
        }
        s.restarts = self.restarts;
        if let Some(b) = &self.beat {
            s.state = b.state;
            s.error_code = b.error_code;
            s.cycles = b.cycles;
            s.deadline_misses = b.deadline_misses;
            s.worst_compute_ns = b.worst_compute_ns;
        }
        write_text(&mut s.last_error, &self.note);
        s
    }
}

/// How long after a stage's (re)start its next warm standby is started.
const STANDBY_DELAY: Duration = Duration::from_millis(500);

/// Every stage and the power decision.
pub struct Watch {
    /// The stages in start order.
    pub slots: Vec<Slot>,
    energize: bool,
    latched_off: Option<String>,
    gave_up: Option<String>,
    stop_timeout: Duration,
    common: CommonArgs,
    started: Instant,
}

impl Watch {
    /// An empty watch for a launch file (stages are added by [`Watch::start_next`]).
    pub fn new(launch: &Launch, common: &CommonArgs) -> Self {
        Self {
            slots: Vec::with_capacity(launch.stages.len()),
            energize: false,
            latched_off: None,
            gave_up: None,
            stop_timeout: Duration::from_secs_f64(launch.stop_timeout_s),
            common: common.clone(),
            started: Instant::now(),
        }
    }

    /// Starts the next stage of the launch file; returns its index.
    pub fn start_next(&mut self, launch: &Launch, spec: &StageSpec) -> anyhow::Result<usize> {
        let output = Output::new(launch.log_mode(spec), &launch.logs.dir, &spec.name);
        let mut slot = Slot::new(spec, output);
        slot.start(&self.common)?;
        self.slots.push(slot);
        Ok(self.slots.len() - 1)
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

    /// A heartbeat (any stage's; matched by pid to the current instance).
    pub fn on_beat(&mut self, b: &Heartbeat) {
        let now = Instant::now();
        for s in &mut self.slots {
            if s.child.is_some() && s.pid == b.pid {
                s.last_beat = Some(now);
                s.beat = Some(*b);
                s.progress = match StageState::from_code(b.state) {
                    Some(StageState::Running | StageState::Degraded) => match s.progress {
                        Some((c, t)) if c == b.cycles => Some((c, t)),
                        _ => Some((b.cycles, now)),
                    },
                    _ => None,
                };
                // A Fault between two looks must not be hidden by a later beat.
                s.fault_seen |= StageState::from_code(b.state) == Some(StageState::Fault);
                return;
            }
            if s.standby_pid() == Some(b.pid) {
                s.standby_ready = StageState::from_code(b.state) == Some(StageState::Ready);
                return;
            }
        }
    }

    fn ended(&mut self, i: usize, ending: Ending, why: &str) {
        let now = Instant::now();
        let s = &mut self.slots[i];
        s.note = why.to_string();
        if std::mem::take(&mut s.manual_restart) {
            tracing::info!(stage = %s.spec.name, %why, "restarting on request");
            s.promote = s.standby_ready;
            s.restart_at = Some(now);
            return;
        }
        if s.spec.critical {
            let msg = format!("critical stage {} failed ({why})", s.spec.name);
            self.cut(msg);
        }
        let s = &mut self.slots[i];
        match s.tracker.on_end(ending, now) {
            Decision::Restart(d) => {
                s.promote = s.standby_ready;
                tracing::warn!(stage = %s.spec.name, %why, restart_in_ms = d.as_millis() as u64,
                    restarts = s.tracker.total(), standby = s.promote, "restarting");
                s.restart_at = Some(now + d);
            }
            Decision::Leave => {
                tracing::info!(stage = %s.spec.name, %why, "ended; not restarted (policy)")
            }
            Decision::GiveUp => {
                let msg = format!(
                    "stage {} failed again ({why}) after {} restarts within {} s: giving up, power cut",
                    s.spec.name, s.spec.max_restarts, s.spec.restart_window_s
                );
                tracing::error!("{msg}");
                self.cut(msg.clone());
                self.gave_up = Some(msg);
            }
        }
    }

    /// Reaps every exited instance (call it on SIGCHLD, and from every tick to be safe).
    pub fn reap(&mut self) -> usize {
        let mut n = 0;
        for i in 0..self.slots.len() {
            let s = &mut self.slots[i];
            if let Some(c) = s.standby.as_mut()
                && let Ok(Some(st)) = c.try_wait()
            {
                tracing::warn!(stage = %s.spec.name, status = %st, "standby instance ended");
                s.standby = None;
                s.standby_ready = false;
                s.standby_due = Some(Instant::now() + STANDBY_DELAY * 4);
            }
            let Some(c) = s.child.as_mut() else { continue };
            if let Ok(Some(st)) = c.try_wait() {
                s.child = None;
                s.kill_at = None;
                n += 1;
                let ending = if st.success() {
                    Ending::Clean
                } else {
                    Ending::Failure
                };
                self.ended(i, ending, &format!("exited: {st}"));
            }
        }
        n
    }

    /// Kills the silent and the faulted, and the ones past their stop timeout.
    pub fn check(&mut self) {
        let now = Instant::now();
        for i in 0..self.slots.len() {
            let s = &mut self.slots[i];
            if s.child.is_none() {
                continue;
            }
            if s.kill_at.is_some_and(|t| now >= t) {
                tracing::warn!(stage = %s.spec.name, "no exit after SIGTERM: SIGKILL");
                s.kill();
                self.ended(i, Ending::Failure, "killed: no exit after SIGTERM");
                continue;
            }
            let hb = Duration::from_millis(s.spec.heartbeat_timeout_ms);
            let start_grace = Duration::from_secs_f64(s.spec.start_timeout_s);
            // Until it reports Ready a stage may be busy setting up (config, model, services)
            // between beats: the start timeout applies, the heartbeat timeout after that.
            let starting = matches!(s.state(), None | Some(StageState::Starting));
            let silent = match (s.last_beat, starting) {
                (Some(t), false) => now.duration_since(t) > hb,
                (Some(t), true) => now.duration_since(t) > start_grace,
                (None, _) => now.duration_since(s.started) > start_grace,
            };
            if silent {
                s.kill();
                let why = if s.last_beat.is_some() {
                    format!(
                        "heartbeat silent for more than {} ms",
                        s.spec.heartbeat_timeout_ms
                    )
                } else {
                    format!("no heartbeat within {} s of start", s.spec.start_timeout_s)
                };
                self.ended(i, Ending::Failure, &why);
                continue;
            }
            let stall = Duration::from_millis(s.spec.stall_timeout_ms);
            if let Some((cycles, since)) = s.progress
                && s.spec.stall_timeout_ms > 0
                && now.duration_since(since) > stall
            {
                s.kill();
                let why = format!(
                    "stalled: beating, but cycles stuck at {cycles} for more than {} ms",
                    s.spec.stall_timeout_ms
                );
                tracing::warn!(stage = %s.spec.name, %why, "killing");
                self.ended(i, Ending::Failure, &why);
                continue;
            }
            if std::mem::take(&mut s.fault_seen) || s.state() == Some(StageState::Fault) {
                if s.spec.critical {
                    let msg = format!(
                        "stage {} reports Fault (error code {})",
                        s.spec.name,
                        s.beat.map_or(0, |b| b.error_code)
                    );
                    s.note = msg.clone();
                    self.cut(msg);
                } else {
                    s.kill();
                    self.ended(i, Ending::Failure, "reported Fault");
                }
            }
        }
    }

    /// Starts the instances whose restart is due; returns how many were started.
    pub fn start_due(&mut self) -> usize {
        let now = Instant::now();
        let mut n = 0;
        for s in &mut self.slots {
            if s.child.is_some() || s.restart_at.is_none_or(|t| t > now) {
                continue;
            }
            if std::mem::take(&mut s.promote) && s.promote_standby() {
                s.restarts += 1;
                n += 1;
                tracing::info!(stage = %s.spec.name, pid = s.pid, "standby promoted");
                continue;
            }
            match s.start(&self.common) {
                Ok(()) => {
                    s.restarts += 1;
                    n += 1;
                    s.standby_due = Some(now + STANDBY_DELAY);
                    tracing::info!(stage = %s.spec.name, pid = s.pid, "restarted");
                }
                Err(e) => {
                    tracing::error!("{e:#}");
                    s.restart_at = Some(now + Duration::from_millis(100));
                }
            }
        }
        n
    }

    /// Whether a due restart will promote a standby (the caller removes the dead instance's
    /// iceoryx2 resources first: the standby's single-writer publishers need the slots).
    pub fn promotion_due(&self) -> bool {
        let now = Instant::now();
        self.slots
            .iter()
            .any(|s| s.promote && s.child.is_none() && s.restart_at.is_some_and(|t| t <= now))
    }

    /// Starts the warm standbys that are due (only while `running`: not during the start).
    pub fn start_standbys(&mut self, running: bool) {
        let now = Instant::now();
        for s in &mut self.slots {
            if !s.spec.standby || s.standby.is_some() || s.child.is_none() {
                continue;
            }
            let due = *s.standby_due.get_or_insert(now + STANDBY_DELAY);
            if !running || due > now {
                continue;
            }
            match spawn_as(&s.spec, &self.common, &s.output, true) {
                Ok(c) => {
                    tracing::info!(stage = %s.spec.name, pid = c.id(), "standby started");
                    s.standby = Some(c);
                    s.standby_ready = false;
                }
                Err(e) => {
                    tracing::warn!("standby of {}: {e:#}", s.spec.name);
                    s.standby_due = Some(now + STANDBY_DELAY * 4);
                }
            }
        }
    }

    /// The earliest pending restart.
    pub fn next_restart(&self) -> Option<Instant> {
        self.slots.iter().filter_map(|s| s.restart_at).min()
    }

    /// `touchplan restart STAGE`: SIGTERM now, SIGKILL after the stop timeout, then start again
    /// at once (not counted against the restart intensity).
    pub fn request_restart(&mut self, name: &str) -> Result<String, String> {
        let timeout = self.stop_timeout;
        let Some(s) = self.slots.iter_mut().find(|s| s.spec.name == name) else {
            let names: Vec<_> = self.slots.iter().map(|s| s.spec.name.as_str()).collect();
            return Err(format!("no stage {name:?} (stages: {})", names.join(", ")));
        };
        if s.child.is_none() {
            s.restart_at = Some(Instant::now());
            return Ok(format!("starting {name}"));
        }
        if s.spec.critical && self.energize && self.latched_off.is_none() {
            return Err(format!(
                "{name} is critical: restarting it would cut power; stop the pipeline instead"
            ));
        }
        s.manual_restart = true;
        s.signal(libc::SIGTERM);
        s.kill_at = Some(Instant::now() + timeout);
        Ok(format!("restarting {name} (pid {})", s.pid))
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
            // SAFETY: signalling our own child.
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
            let t0 = Instant::now();
            loop {
                match child.try_wait() {
                    Ok(Some(st)) => {
                        tracing::info!(stage = %s.spec.name, status = %st, "stopped");
                        s.child = None;
                        break;
                    }
                    Ok(None) if t0.elapsed() < timeout => {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    _ => {
                        tracing::warn!(stage = %s.spec.name, "no exit after SIGTERM: SIGKILL");
                        s.kill();
                        break;
                    }
                }
            }
            // Its process group too (a stage's own children).
            // SAFETY: signalling the (now leaderless) process group of our child.
            unsafe { libc::kill(-(s.pid as i32), libc::SIGKILL) };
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
