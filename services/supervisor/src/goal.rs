//! `touchplan goal X Y Z [--via X,Y,Z ...] [--speed V] [--wait]`: a task-space goal through the
//! one validated path, with its answer; and the demo goal of `touchplan up --demo`.
//!
//! A goal is a [`TaskGoal`] with a fresh `goal_id` ([`new_goal_id`]: wall-clock milliseconds
//! and the pid) published on `<ns>/planner/goal`. The planner answers in `<ns>/planner/status`
//! ([`PlannerStatus`]): its `goal_id` with `goal_state` Active (or already Done) means accepted;
//! `refused_goal_id` equal to the id means refused, with the [`GoalRefusal`] code in `refusal`.
//! The publisher stays open until the answer is seen (a sample lives in its publisher's shared
//! memory: it vanishes with the process). With `--wait` the progress (`goal_reached`,
//! `goal_progress`) is printed until the state is Done.
//!
//! Exit codes of `touchplan goal`: 0 accepted (with `--wait`: done); 1 refused (the reason is
//! printed) or replaced by another goal while waiting; 2 no planner answered (no
//! `planner/status` service, no publisher on it, or no acknowledgement within `--timeout`), or
//! a goal that cannot be sent (not finite, too many way-points, a negative speed); 130
//! interrupted while waiting (the goal goes on).

use serde::Deserialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use touchplan_ipc::registry;
use touchplan_ipc::{
    GoalRefusal, GoalState, IoxNode, IoxSettings, MAX_WAYPOINTS, Namespace, PlannerStatus,
    Publisher, Subscriber, TaskGoal, topics,
};
use touchplan_runtime::cli::CommonArgs;

/// How long `touchplan goal` waits for the acknowledgement by default (the planner answers
/// within a cycle or two).
pub const ACK_TIMEOUT: Duration = Duration::from_secs(5);

/// While waiting for a goal to complete: how long the planner status may be silent (a planner
/// restart takes well under a second; the goal outlives the instance) before giving up.
pub const SILENCE_TIMEOUT: Duration = Duration::from_secs(10);

/// Why a goal command failed.
#[derive(Debug, thiserror::Error)]
pub enum GoalError {
    /// The goal cannot be sent as given.
    #[error("bad goal: {0}")]
    Invalid(String),
    /// No planner publishes its status in the namespace, or it did not answer.
    #[error(
        "no planner answered in namespace {namespace:?}: {reason} (is `touchplan up` running? \
         check --namespace / TOUCHPLAN_NAMESPACE, that TOUCHPLAN_IOX2_ROOT ({root}) and \
         TOUCHPLAN_IOX2_PREFIX ({prefix}) are the pipeline's, and the planner stage's log)"
    )]
    NoPlanner {
        /// The namespace.
        namespace: String,
        /// What was found.
        reason: String,
        /// The iceoryx2 root looked in.
        root: String,
        /// The iceoryx2 prefix used.
        prefix: String,
    },
    /// The planner refused the goal.
    #[error("goal {id} refused: {}", .reason.as_str())]
    Refused {
        /// The goal's id.
        id: u64,
        /// The planner's reason.
        reason: GoalRefusal,
    },
    /// Another goal replaced this one before it was done.
    #[error("goal {id} was replaced by goal {by} before it was done")]
    Replaced {
        /// The goal's id.
        id: u64,
        /// The id of the goal the planner follows now (0: none).
        by: u64,
    },
    /// Interrupted (SIGINT / SIGTERM) while waiting; the goal goes on.
    #[error("interrupted while waiting for goal {0} (the planner still follows it)")]
    Interrupted(u64),
    /// The iceoryx2 set-up failed.
    #[error(transparent)]
    Setup(#[from] anyhow::Error),
    /// Writing the output failed.
    #[error("writing the output: {0}")]
    Output(#[from] std::io::Error),
}

impl GoalError {
    /// The exit code of `touchplan goal` for this error (see the module documentation).
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Refused { .. } | Self::Replaced { .. } => 1,
            Self::Interrupted(_) => 130,
            Self::Output(e) if e.kind() == std::io::ErrorKind::BrokenPipe => 0,
            Self::Output(_) => 1,
            Self::Invalid(_) | Self::NoPlanner { .. } | Self::Setup(_) => 2,
        }
    }
}

/// What a refusal means, for the user.
pub fn explain(r: GoalRefusal) -> &'static str {
    match r {
        GoalRefusal::None => "not refused",
        GoalRefusal::Count => "no way-points, or more than the capacity",
        GoalRefusal::NotFinite => "a way-point is not finite",
        GoalRefusal::OutOfReach => "a way-point lies beyond the arm's reach",
        GoalRefusal::OutsideWorkspace => {
            "a way-point lies outside the workspace box ([goal] of the planner configuration)"
        }
        GoalRefusal::InCollision => {
            "a way-point or the path to it comes too close to the robot's base or column"
        }
        GoalRefusal::Speed => "the speed is negative or above what the arm can do",
        GoalRefusal::Duration => "a segment duration is negative or not finite",
        GoalRefusal::TooFast => "a segment would be faster than the arm can move",
        GoalRefusal::Path => "the trajectory could not be built (a degenerate path)",
    }
}

/// A goal id no other client is likely to use: wall-clock milliseconds in the high bits, the
/// pid in the low 20 bits; never 0.
pub fn new_goal_id() -> u64 {
    let ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64);
    ((ms << 20) | u64::from(std::process::id() & 0xF_FFFF)).max(1)
}

/// The goal of `way-points` (in order, the last is the end point) at `max_speed` (m/s, 0: the
/// planner's default), checked for what can be sent at all; the planner checks the rest.
pub fn build_goal(id: u64, waypoints: &[[f64; 3]], max_speed: f64) -> Result<TaskGoal, GoalError> {
    if waypoints.is_empty() || waypoints.len() > MAX_WAYPOINTS {
        return Err(GoalError::Invalid(format!(
            "{} way-points: a goal has 1 to {MAX_WAYPOINTS}",
            waypoints.len()
        )));
    }
    if let Some((i, p)) = waypoints
        .iter()
        .enumerate()
        .find(|(_, p)| p.iter().any(|v| !v.is_finite()))
    {
        return Err(GoalError::Invalid(format!(
            "way-point {i} {p:?} is not finite"
        )));
    }
    if !(max_speed.is_finite() && max_speed >= 0.0) {
        return Err(GoalError::Invalid(format!(
            "speed {max_speed}: must be a finite speed >= 0 m/s (0: the planner's default)"
        )));
    }
    let mut g = TaskGoal {
        goal_id: id,
        count: waypoints.len() as u32,
        max_speed,
        ..Default::default()
    };
    g.waypoints[..waypoints.len()].copy_from_slice(waypoints);
    Ok(g)
}

/// Parses `X,Y,Z` (m).
pub fn parse_point(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    if v.len() != 3 {
        return Err(format!("{s:?}: a way-point is X,Y,Z (three numbers, m)"));
    }
    let mut p = [0.0; 3];
    for (o, t) in p.iter_mut().zip(&v) {
        *o = t
            .parse::<f64>()
            .map_err(|e| format!("{s:?}: {t:?} is not a number ({e})"))?;
    }
    Ok(p)
}

/// The planner's answer to a goal.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)] // a Copy value on a client's stack, once per goal
pub enum Answer {
    /// Accepted: the first status that carries its id.
    Accepted(PlannerStatus),
    /// Refused with this reason.
    Refused(GoalRefusal),
}

/// A connection to the planner of a namespace: its status, and a goal publisher.
pub struct GoalClient {
    status: Subscriber<PlannerStatus>,
    goals: Publisher<TaskGoal>,
    namespace: String,
    settings: IoxSettings,
    newest: Option<PlannerStatus>,
    _node: IoxNode,
}

impl GoalClient {
    /// Connects to the planner of `common`'s namespace (iceoryx2 settings of the
    /// environment); fails at once with [`GoalError::NoPlanner`] when no planner publishes its
    /// status there.
    pub fn connect(common: &CommonArgs) -> Result<Self, GoalError> {
        let ns = common.namespace().map_err(anyhow::Error::from)?;
        Self::connect_with(&ns, IoxSettings::from_env(), "touchplan-goal")
    }

    /// [`GoalClient::connect`] with an explicit namespace, iceoryx2 settings and node name.
    pub fn connect_with(
        ns: &Namespace,
        settings: IoxSettings,
        node_name: &str,
    ) -> Result<Self, GoalError> {
        let node = touchplan_runtime::create_node(node_name, &settings)
            .map_err(|e| anyhow::anyhow!("creating the iceoryx2 node: {e}"))?;
        let info = registry::info(&topics::PLANNER_STATUS)
            .ok_or_else(|| anyhow::anyhow!("planner/status is not in the topic registry"))?;
        let none = |reason: String| GoalError::NoPlanner {
            namespace: ns.to_string(),
            reason,
            root: settings.root.display().to_string(),
            prefix: settings.prefix.clone(),
        };
        // Look first: opening would create the service, and then wait for nobody.
        match info
            .status(&node, ns)
            .map_err(|e| anyhow::anyhow!("looking up {}: {e}", info.name(ns)))?
        {
            None => {
                return Err(none(format!(
                    "its status service {} does not exist",
                    info.name(ns)
                )));
            }
            Some(s) if s.publishers == 0 => {
                return Err(none(format!(
                    "its status service {} has no publisher (the planner is not running)",
                    info.name(ns)
                )));
            }
            Some(_) => {}
        }
        let status = topics::PLANNER_STATUS
            .subscriber(&node, ns, 16)
            .map_err(anyhow::Error::from)?;
        let goals = topics::TASK_GOAL
            .publisher(&node, ns)
            .map_err(anyhow::Error::from)?;
        Ok(Self {
            status,
            goals,
            namespace: ns.to_string(),
            settings,
            newest: None,
            _node: node,
        })
    }

    fn no_planner(&self, reason: String) -> GoalError {
        GoalError::NoPlanner {
            namespace: self.namespace.clone(),
            reason,
            root: self.settings.root.display().to_string(),
            prefix: self.settings.prefix.clone(),
        }
    }

    /// The newest planner status (waits up to `timeout` for one).
    pub fn latest(&mut self, timeout: Duration) -> Result<PlannerStatus, GoalError> {
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.status.latest().map_err(anyhow::Error::from)? {
                self.newest = Some(s);
                return Ok(s);
            }
            if t0.elapsed() >= timeout {
                return match self.newest {
                    Some(s) => Ok(s),
                    None => Err(self.no_planner(format!(
                        "no planner status within {:.1} s",
                        timeout.as_secs_f64()
                    ))),
                };
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Sends `goal` and waits up to `timeout` for the planner's answer. Every status sample is
    /// looked at (not only the newest), so a goal done or replaced within a few cycles is still
    /// seen as accepted.
    pub fn send(&mut self, goal: TaskGoal, timeout: Duration) -> Result<Answer, GoalError> {
        let id = goal.goal_id;
        // What came before the goal is no answer to it.
        self.status.for_each(|_| {}).map_err(anyhow::Error::from)?;
        self.goals.send(goal).map_err(anyhow::Error::from)?;
        let t0 = Instant::now();
        let mut seen_status = false;
        loop {
            let mut answer = None;
            let mut newest = None;
            self.status
                .for_each(|s| {
                    newest = Some(*s);
                    if answer.is_some() {
                        return;
                    }
                    if s.goal_id == id && s.goal_state != GoalState::None as u32 {
                        answer = Some(Answer::Accepted(*s));
                    } else if s.refused_goal_id == id {
                        answer = Some(Answer::Refused(
                            GoalRefusal::from_code(s.refusal).unwrap_or(GoalRefusal::Path),
                        ));
                    }
                })
                .map_err(anyhow::Error::from)?;
            if newest.is_some() {
                seen_status = true;
                self.newest = newest;
            }
            if let Some(a) = answer {
                return Ok(a);
            }
            if t0.elapsed() >= timeout {
                let reason = if seen_status {
                    format!(
                        "the planner publishes its status but did not acknowledge goal {id} \
                         within {:.1} s (does this planner take goals on planner/goal?)",
                        timeout.as_secs_f64()
                    )
                } else {
                    format!(
                        "no planner status within {:.1} s (the planner is not cycling)",
                        timeout.as_secs_f64()
                    )
                };
                return Err(self.no_planner(reason));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Waits until goal `id` is done, calling `progress` with every status sample that changed
    /// its progress; `interrupted` is asked every few ms. Fails when another goal replaces it or
    /// the planner status stays silent past [`SILENCE_TIMEOUT`].
    pub fn wait_done(
        &mut self,
        id: u64,
        mut interrupted: impl FnMut() -> bool,
        mut progress: impl FnMut(&PlannerStatus) -> Result<(), GoalError>,
    ) -> Result<PlannerStatus, GoalError> {
        let mut last_heard = Instant::now();
        loop {
            let mut samples = Vec::new();
            self.status
                .for_each(|s| samples.push(*s))
                .map_err(anyhow::Error::from)?;
            if !samples.is_empty() {
                last_heard = Instant::now();
            }
            for s in samples {
                self.newest = Some(s);
                if s.goal_id != id {
                    return Err(GoalError::Replaced { id, by: s.goal_id });
                }
                progress(&s)?;
                if s.goal_state == GoalState::Done as u32 {
                    return Ok(s);
                }
            }
            if last_heard.elapsed() >= SILENCE_TIMEOUT {
                return Err(self.no_planner(format!(
                    "the planner status was silent for {:.0} s while goal {id} was followed",
                    SILENCE_TIMEOUT.as_secs_f64()
                )));
            }
            if interrupted() {
                return Err(GoalError::Interrupted(id));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

/// Prints the progress of a goal: a line when a way-point is reached and at every 10 % of the
/// path.
#[derive(Debug, Default)]
pub struct ProgressPrinter {
    reached: u32,
    decile: u32,
}

impl ProgressPrinter {
    /// Writes a line for `s` if it moved on.
    pub fn update(&mut self, s: &PlannerStatus, out: &mut impl Write) -> std::io::Result<()> {
        let decile = (s.goal_progress.clamp(0.0, 1.0) * 10.0).floor() as u32;
        if s.goal_reached == self.reached && decile <= self.decile {
            return Ok(());
        }
        self.reached = self.reached.max(s.goal_reached);
        self.decile = self.decile.max(decile);
        writeln!(
            out,
            "goal {}: {:3.0} %, {} way-point(s) reached, task error {:.1} mm",
            s.goal_id,
            s.goal_progress.clamp(0.0, 1.0) * 100.0,
            s.goal_reached,
            s.task_error * 1e3
        )?;
        out.flush()
    }
}

/// The distance (m) from the tip `w` to the goal's end point.
fn distance_to_end(goal: &TaskGoal, w: &[f64; 3]) -> f64 {
    let end = goal.waypoints[(goal.count as usize).clamp(1, MAX_WAYPOINTS) - 1];
    (0..3).map(|i| (w[i] - end[i]).powi(2)).sum::<f64>().sqrt()
}

/// `touchplan goal`: sends the goal, prints the answer and (with `wait`) the progress until done.
pub fn run(
    common: &CommonArgs,
    waypoints: &[[f64; 3]],
    speed: f64,
    wait: bool,
    timeout: Duration,
    out: &mut impl Write,
) -> Result<(), GoalError> {
    let goal = build_goal(new_goal_id(), waypoints, speed)?;
    touchplan_runtime::signals::block_termination_signals().map_err(anyhow::Error::from)?;
    let sig = touchplan_runtime::signals::termination_signalfd().map_err(anyhow::Error::from)?;
    let mut client = GoalClient::connect(common)?;
    let id = goal.goal_id;
    let t0 = Instant::now();
    match client.send(goal, timeout)? {
        Answer::Refused(reason) => {
            writeln!(
                out,
                "goal {id} refused: {} ({})",
                reason.as_str(),
                explain(reason)
            )?;
            out.flush()?;
            return Err(GoalError::Refused { id, reason });
        }
        Answer::Accepted(s) => {
            writeln!(
                out,
                "goal {id} accepted: {} way-point(s), state {}",
                goal.count,
                GoalState::from_code(s.goal_state).map_or("?", GoalState::as_str)
            )?;
            out.flush()?;
        }
    }
    if !wait {
        return Ok(());
    }
    let mut printer = ProgressPrinter::default();
    let done = client.wait_done(
        id,
        || touchplan_runtime::signals::read_signal(&sig).is_some(),
        |s| Ok(printer.update(s, out)?),
    )?;
    writeln!(
        out,
        "goal {id} done after {:.2} s: {} way-point(s) reached, tip {:.1} mm from the end point",
        t0.elapsed().as_secs_f64(),
        done.goal_reached,
        distance_to_end(&goal, &done.w) * 1e3
    )?;
    Ok(out.flush()?)
}

/// The demo goal of `touchplan up --demo` (`config/launch/demo-goal.toml`).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DemoGoal {
    /// The way-points (m): offsets from the tip's position when the demo starts (`relative`), or
    /// world-frame positions.
    pub waypoints: Vec<[f64; 3]>,
    /// Whether `waypoints` are offsets from the start position of the tip.
    #[serde(default = "yes")]
    pub relative: bool,
    /// Tip speed along the path (m/s; 0: the planner's default).
    #[serde(default)]
    pub speed: f64,
    /// Start over when done (until the pipeline stops).
    #[serde(default = "yes")]
    pub repeat: bool,
    /// Hold this long at the end of a round before the next (s).
    #[serde(default)]
    pub pause_s: f64,
}

fn yes() -> bool {
    true
}

impl DemoGoal {
    /// Reads and checks a demo goal file; errors name the file and the key.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        use anyhow::Context;
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let d: Self = toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
        build_goal(1, &d.waypoints, d.speed)
            .map_err(|e| anyhow::anyhow!("{}: waypoints / speed: {e}", path.display()))?;
        if !(d.pause_s.is_finite() && d.pause_s >= 0.0) {
            anyhow::bail!(
                "{}: pause_s = {}: must be >= 0 s",
                path.display(),
                d.pause_s
            );
        }
        Ok(d)
    }

    /// The way-points in the world frame for a tip starting at `start`.
    pub fn waypoints_from(&self, start: &[f64; 3]) -> Vec<[f64; 3]> {
        self.waypoints
            .iter()
            .map(|p| {
                if self.relative {
                    [start[0] + p[0], start[1] + p[1], start[2] + p[2]]
                } else {
                    *p
                }
            })
            .collect()
    }
}

/// The demo goal file for a launch file: `demo-goal.toml` beside it, else the installation's
/// `config/launch/demo-goal.toml`.
pub fn default_demo_file(launch: &Path) -> PathBuf {
    let beside = launch
        .parent()
        .map(|d| d.join("demo-goal.toml"))
        .filter(|p| p.is_file());
    beside.unwrap_or_else(|| touchplan_runtime::cli::default_config("config/launch/demo-goal.toml"))
}

/// The demo loop of `touchplan up --demo`, on a thread of its own (the termination signals must
/// already be blocked: the supervisor handles them): waits for the planner's status, takes the
/// tip's position, sends the demo goal, waits until it is done, and (with `repeat`) again, until
/// `stop`. Refusals and a missing planner are logged; nothing here can stop the pipeline.
pub fn demo(ns: Namespace, settings: IoxSettings, demo: DemoGoal, stop: Arc<AtomicBool>) {
    let stopped = || stop.load(Ordering::Acquire);
    let pause = |d: Duration| {
        let t0 = Instant::now();
        while t0.elapsed() < d && !stopped() {
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    // The planner comes up after the supervisor started: look again until it does.
    let mut client = loop {
        if stopped() {
            return;
        }
        match GoalClient::connect_with(&ns, settings.clone(), "touchplan-demo") {
            Ok(c) => break c,
            Err(GoalError::NoPlanner { .. }) => pause(Duration::from_millis(200)),
            Err(e) => {
                tracing::warn!("demo goal: {e}");
                return;
            }
        }
    };
    let start = match client.latest(Duration::from_secs(30)) {
        Ok(s) => s.w,
        Err(e) => {
            tracing::warn!("demo goal: {e}");
            return;
        }
    };
    let points = demo.waypoints_from(&start);
    let mut round = 0u64;
    while !stopped() {
        round += 1;
        let goal = match build_goal(new_goal_id(), &points, demo.speed) {
            Ok(g) => g,
            Err(e) => {
                tracing::warn!("demo goal: {e}");
                return;
            }
        };
        match client.send(goal, ACK_TIMEOUT) {
            Ok(Answer::Accepted(_)) => {
                tracing::info!(
                    goal = goal.goal_id,
                    round,
                    waypoints = goal.count,
                    "demo goal accepted"
                );
            }
            Ok(Answer::Refused(r)) => {
                tracing::warn!(
                    goal = goal.goal_id,
                    "demo goal refused: {} ({}); no demo",
                    r.as_str(),
                    explain(r)
                );
                return;
            }
            Err(e) => {
                tracing::warn!("demo goal: {e}; trying again");
                pause(Duration::from_secs(1));
                continue;
            }
        }
        match client.wait_done(goal.goal_id, stopped, |_| Ok(())) {
            Ok(_) => tracing::info!(goal = goal.goal_id, round, "demo goal done"),
            Err(GoalError::Interrupted(_)) => return,
            Err(e) => {
                tracing::info!("demo goal: {e}; demo ends");
                return;
            }
        }
        if !demo.repeat {
            return;
        }
        pause(Duration::from_secs_f64(demo.pause_s));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goal_ids_differ_and_carry_the_pid() {
        let a = new_goal_id();
        std::thread::sleep(Duration::from_millis(2));
        let b = new_goal_id();
        assert_ne!(a, b);
        assert_eq!(a & 0xF_FFFF, u64::from(std::process::id() & 0xF_FFFF));
    }

    #[test]
    fn points_parse_and_bad_ones_are_named() {
        assert_eq!(parse_point("0.8,-0.2, 1.3"), Ok([0.8, -0.2, 1.3]));
        let e = parse_point("1,2").expect_err("two numbers");
        assert!(e.contains("X,Y,Z"), "{e}");
        let e = parse_point("1,x,2").expect_err("not a number");
        assert!(e.contains("\"x\""), "{e}");
    }

    #[test]
    fn goals_that_cannot_be_sent_are_usage_errors() {
        let g = build_goal(7, &[[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]], 0.05).expect("good");
        assert_eq!((g.goal_id, g.count, g.max_speed), (7, 2, 0.05));
        assert_eq!(g.waypoints[1], [0.4, 0.5, 0.6]);
        for (points, speed) in [
            (vec![], 0.0),
            (vec![[f64::NAN, 0.0, 0.0]], 0.0),
            (vec![[0.0, 0.0, 0.0]; MAX_WAYPOINTS + 1], 0.0),
            (vec![[0.0, 0.0, 1.0]], -1.0),
            (vec![[0.0, 0.0, 1.0]], f64::INFINITY),
        ] {
            let e = build_goal(1, &points, speed).expect_err("bad goal");
            assert_eq!(e.exit_code(), 2, "{e}");
        }
    }

    #[test]
    fn progress_is_printed_per_decile_and_way_point() {
        let mut p = ProgressPrinter::default();
        let mut out = Vec::new();
        let mut s = PlannerStatus {
            goal_id: 5,
            ..Default::default()
        };
        for (progress, reached) in [(0.01, 0), (0.05, 0), (0.12, 0), (0.5, 1), (0.55, 1)] {
            s.goal_progress = progress;
            s.goal_reached = reached;
            p.update(&s, &mut out).expect("write");
        }
        let text = String::from_utf8(out).expect("utf-8");
        assert_eq!(text.lines().count(), 2, "{text}");
        assert!(text.contains(" 12 %") && text.contains(" 50 %"), "{text}");
    }

    #[test]
    fn the_shipped_demo_goal_loads_and_is_relative() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/launch/demo-goal.toml");
        let d = DemoGoal::load(&path).expect("the shipped demo goal");
        assert!(d.relative && d.repeat);
        let w = d.waypoints_from(&[1.0, 2.0, 3.0]);
        assert_eq!(w.len(), d.waypoints.len());
        for (a, o) in w.iter().zip(&d.waypoints) {
            assert_eq!(*a, [1.0 + o[0], 2.0 + o[1], 3.0 + o[2]]);
            // A small loop near the start pose.
            assert!(o.iter().all(|v| v.abs() <= 0.15), "{o:?}");
        }
        let bad = std::env::temp_dir().join(format!("demo-{}.toml", std::process::id()));
        std::fs::write(&bad, "waypoints = [[0.0, 0.0, 0.1]]\nspeeed = 0.1\n").expect("write");
        let e = format!("{:#}", DemoGoal::load(&bad).expect_err("unknown key"));
        assert!(
            e.contains(&bad.display().to_string()) && e.contains("speeed"),
            "{e}"
        );
        let _ = std::fs::remove_file(&bad);
    }
}
