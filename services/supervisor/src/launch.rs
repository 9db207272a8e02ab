//! Launch files (`config/launch/*.toml`).

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Errors reading a launch file: always the file, the key and the reason.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The file cannot be read.
    #[error("{file}: cannot read: {reason}")]
    Read {
        /// The file.
        file: PathBuf,
        /// Why.
        reason: String,
    },
    /// A key is wrong.
    #[error("{file}: {key}: {reason}")]
    Invalid {
        /// The file.
        file: PathBuf,
        /// The dotted key.
        key: String,
        /// Why.
        reason: String,
    },
}

/// A launch file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Launch {
    /// The stages, in start order.
    #[serde(rename = "stage")]
    pub stages: Vec<StageSpec>,
    /// Power relay settings.
    #[serde(default)]
    pub power: PowerSpec,
    /// Where the stages' output goes.
    #[serde(default)]
    pub logs: LogSpec,
    /// Seconds a stage gets to exit after SIGTERM before it is killed (stop and restart).
    #[serde(default = "default_stop_timeout")]
    pub stop_timeout_s: f64,
    /// The real-time settings of the supervisor's dead-man thread, which refreshes the power
    /// relay every `power.refresh_ms` (a refresh later than `power.timeout_ms` cuts power for
    /// good): on the robot SCHED_FIFO above the stages, on a CPU of its own. The watch (reaping,
    /// starting, control requests) runs on another thread under the normal scheduler. Stages
    /// never inherit it (each gets its own `rt` or the normal scheduler).
    #[serde(default)]
    pub rt: touchplan_runtime::rt::RtSettings,
    /// The real-time settings of the supervisor's watch thread (reaping, promoting a standby,
    /// cleaning up a dead instance's resources, starting, control requests): on a busy host a
    /// failover waits for this thread, so on the robot give it SCHED_FIFO below the dead-man
    /// thread and the stages' hot path (e.g. `{ fifo_priority = 60, cpu_affinity = [0] }`).
    /// Default: the normal scheduler. Stages never inherit it: each is set to its own `rt` or
    /// the normal scheduler and, without a `cpu_affinity` of its own, every CPU.
    #[serde(default)]
    pub watch_rt: touchplan_runtime::rt::RtSettings,
    /// The directory every relative path of the stages (commands, arguments, `logs.dir`) is
    /// relative to, and the stages' working directory. Relative to the launch file's directory;
    /// default: that directory. The shipped launch files use `"../.."` (the repository or
    /// installation root), so `touchplan up` works from any directory.
    #[serde(default)]
    pub root: Option<PathBuf>,
    /// `root` resolved to an absolute directory (set by [`Launch::load`] / [`Launch::parse`]).
    #[serde(skip)]
    pub root_dir: PathBuf,
    /// The stages' clock: real time (the default, the robot's) or lockstep.
    #[serde(default)]
    pub clock: ClockSpec,
}

/// Which clock the stages run on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    /// The host's clock, 1 kHz (the robot's).
    #[default]
    RealTime,
    /// The lockstep clock (`touchplan_runtime::lockstep`): the ethercat stage issues tick k+1
    /// only when every participant has acknowledged cycle k; every stamp is the tick's virtual
    /// time. As fast as the stages compute, the same numbers on any host. Sim backend only.
    Lockstep,
}

/// The `[clock]` table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClockSpec {
    /// `real-time` or `lockstep`.
    #[serde(default)]
    pub mode: ClockMode,
    /// Lockstep: the bound of each phase's wait (ms); a participant later than this is a fault
    /// of that participant, named by the ethercat stage. Below the ethercat stage's
    /// `heartbeat_timeout_ms` (its wait for the sim's answer blocks its heartbeat).
    #[serde(default = "default_clock_wait_ms")]
    pub wait_ms: u64,
    /// Lockstep: the stages that read the bus's output of a cycle (default: `tactile`, if the
    /// launch has it).
    #[serde(default)]
    pub bus: Option<Vec<String>>,
    /// Lockstep: the stages that read the joint state and acknowledge each cycle after their
    /// outputs (default: `filter` and `planner`, those the launch has).
    #[serde(default)]
    pub cycle: Option<Vec<String>>,
    /// Lockstep: observers outside the launch (a recorder, an experiment's goal sender) that
    /// see every cycle whole and hold the first tick until they are there.
    #[serde(default)]
    pub observers: Vec<String>,
    /// Lockstep: the ethercat stage polls for up to this long (us) before each blocking wait
    /// (the sim's answer, the acknowledgements; `touchplan_runtime::waiter`): the stages run
    /// one after the other, so the master's own wake-up is on the path of every phase (here:
    /// 1.3-1.5x the cycles per second for up to this much CPU per wait). 0: off; at most 1000.
    /// Its own `rt.spin_us`, if set, wins.
    #[serde(default = "default_clock_spin_us")]
    pub spin_us: u32,
}

fn default_clock_spin_us() -> u32 {
    100
}

fn default_clock_wait_ms() -> u64 {
    touchplan_runtime::lockstep::DEFAULT_WAIT_MS
}

impl Default for ClockSpec {
    fn default() -> Self {
        Self {
            mode: ClockMode::RealTime,
            wait_ms: default_clock_wait_ms(),
            bus: None,
            cycle: None,
            observers: Vec::new(),
            spin_us: default_clock_spin_us(),
        }
    }
}

fn default_stop_timeout() -> f64 {
    2.0
}

/// Where the stages' stdout and stderr go.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogMode {
    /// Line by line into the supervisor's stderr, prefixed with the stage name.
    #[default]
    Prefix,
    /// Appended to `<logs.dir>/<stage>.log` (one file per stage, across restarts).
    File,
    /// Straight to the supervisor's own stdout/stderr, unprefixed.
    Inherit,
}

/// Child output settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogSpec {
    /// The default for every stage (a stage may override it with its own `log`).
    #[serde(default)]
    pub mode: LogMode,
    /// Directory of the per-stage files (relative to the launch file's `root`).
    #[serde(default = "default_log_dir")]
    pub dir: PathBuf,
}

fn default_log_dir() -> PathBuf {
    PathBuf::from("log")
}

impl Default for LogSpec {
    fn default() -> Self {
        Self {
            mode: LogMode::default(),
            dir: default_log_dir(),
        }
    }
}

/// One stage of a launch file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageSpec {
    /// The stage name (its heartbeat name).
    pub name: String,
    /// Executable: a touchplan binary name (found beside the supervisor) or any path.
    pub command: String,
    /// Arguments.
    #[serde(default)]
    pub args: Vec<String>,
    /// Extra environment.
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// Seconds to wait for the stage to report Ready.
    #[serde(default = "default_start_timeout")]
    pub start_timeout_s: f64,
    /// When the stage is restarted: `permanent` (always), `transient` (only after a failure:
    /// non-zero exit, a signal, a silent heartbeat, a reported Fault), `temporary` (never).
    #[serde(default)]
    pub restart: RestartPolicy,
    /// Restart intensity: at most `max_restarts` restarts within `restart_window_s`; one more
    /// failure gives up on the stage and cuts power.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// The window of the restart intensity (s).
    #[serde(default = "default_restart_window")]
    pub restart_window_s: f64,
    /// Backoff (ms): the first restart in a window is immediate, the next ones wait backoff,
    /// 2 backoff, 4 backoff, ... (at most 1 s).
    #[serde(default = "default_backoff_ms")]
    pub backoff_ms: u64,
    /// A running stage whose heartbeat is silent this long (ms) is killed and restarted.
    #[serde(default = "default_heartbeat_timeout_ms")]
    pub heartbeat_timeout_ms: u64,
    /// A Running (or Degraded) stage whose heartbeat's `cycles` has not advanced for this long
    /// (ms) is stalled (alive and beating, but its work stopped): killed and restarted like a
    /// silent one. 0 (the default) = off. For stages that complete a cycle every tick whatever
    /// their inputs (filter, planner); not for a stage whose work waits on an outside source
    /// (the tactile stage waits on CAN: a silent bus is not its fault).
    #[serde(default)]
    pub stall_timeout_ms: u64,
    /// Whether a failure of this stage cuts power at once.
    #[serde(default)]
    pub critical: bool,
    /// Real-time settings applied to the stage's process before it starts (SCHED_FIFO priority,
    /// CPU affinity; `mlockall` does not survive `exec` and is the stage's own setting).
    #[serde(default)]
    pub rt: touchplan_runtime::rt::RtSettings,
    /// This stage's output, overriding `logs.mode`.
    #[serde(default)]
    pub log: Option<LogMode>,
    /// Keep a warm standby instance next to the running one (a stage that supports it:
    /// `touchplan_runtime::Stage::standby`): a failure then promotes the standby instead of starting
    /// a process (a restart in milliseconds). Costs one idle process.
    #[serde(default)]
    pub standby: bool,
    /// The executable `command` resolved to (set by [`Launch::check`]).
    #[serde(skip)]
    pub program: Option<PathBuf>,
}

/// The flags whose value is an input file that must exist (`--config FILE`, `--urdf=FILE`, ...;
/// not `--...-file`, which is as often an output).
const FILE_FLAGS: [&str; 4] = ["config", "urdf", "script", "model"];
/// Extensions that make a bare argument a file reference.
const FILE_EXTENSIONS: [&str; 8] = ["toml", "urdf", "xacro", "py", "json", "yaml", "yml", "csv"];

/// The arguments of a stage that name input files: (index, path).
pub fn file_arguments(args: &[String]) -> Vec<(usize, &str)> {
    let names_file = |flag: &str| {
        let name = flag.trim_start_matches('-');
        FILE_FLAGS.iter().any(|f| name.contains(f))
    };
    let mut out = Vec::new();
    let mut after_flag = false;
    for (i, a) in args.iter().enumerate() {
        if let Some(flag) = a.strip_prefix("--") {
            match flag.split_once('=') {
                Some((name, value)) if names_file(name) && !value.is_empty() => {
                    out.push((i, &a[a.len() - value.len()..]));
                    after_flag = false;
                }
                Some(_) => after_flag = false,
                None => after_flag = names_file(flag),
            }
            continue;
        }
        let is_file_ext = Path::new(a)
            .extension()
            .is_some_and(|e| FILE_EXTENSIONS.iter().any(|x| e == *x));
        if (after_flag || is_file_ext) && !a.starts_with('-') && !a.is_empty() {
            out.push((i, a.as_str()));
        }
        after_flag = false;
    }
    out
}

/// When a stage is restarted (Erlang/OTP's terms).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RestartPolicy {
    /// Always restarted, whatever ended it.
    #[default]
    Permanent,
    /// Restarted only after a failure.
    Transient,
    /// Never restarted.
    Temporary,
}

fn default_restart_window() -> f64 {
    10.0
}
fn default_backoff_ms() -> u64 {
    10
}
fn default_heartbeat_timeout_ms() -> u64 {
    200
}

fn default_start_timeout() -> f64 {
    10.0
}
fn default_max_restarts() -> u32 {
    3
}

/// The power relay.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PowerSpec {
    /// The relay drops when no refresh comes within this time (ms).
    #[serde(default = "default_timeout_ms")]
    pub timeout_ms: u64,
    /// Refresh period (ms).
    #[serde(default = "default_refresh_ms")]
    pub refresh_ms: u64,
    /// The supervisor's watch (reaping, heartbeats, restarts) must pass at least this often
    /// (ms) for the dead-man thread to keep refreshing: a supervisor that no longer watches its
    /// stages does not keep the robot powered.
    #[serde(default = "default_watch_timeout_ms")]
    pub watch_timeout_ms: u64,
    /// Who drives the relay: `sim` (the sim stage obeys `power/command`) or `gpio`.
    #[serde(default)]
    pub relay: RelayKind,
    /// The GPIO line (relay = "gpio").
    #[serde(default)]
    pub gpio: Option<GpioSpec>,
}

/// The relay backend.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RelayKind {
    /// `power/command` refreshes; the sim stage (or any other owner of the relay) obeys them.
    #[default]
    Sim,
    /// A Linux GPIO line driven by the supervisor through the character device (gpiocdev).
    Gpio,
}

/// A GPIO relay line.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpioSpec {
    /// The chip: a path (`/dev/gpiochip0`) or a name (`gpiochip0`).
    pub chip: String,
    /// The line offset on the chip.
    pub line: u32,
    /// The relay is energized by a low level.
    #[serde(default)]
    pub active_low: bool,
    /// `level`: the line is held active while energized; `toggle`: it toggles at every refresh
    /// (for a charge-pump / watchdog relay that drops when the toggling stops: the hardware
    /// dead-man, which also covers a supervisor that hangs without dying).
    #[serde(default)]
    pub drive: GpioDrive,
}

/// How the GPIO line keeps the relay energized.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GpioDrive {
    /// Held active.
    #[default]
    Level,
    /// Toggled at every refresh.
    Toggle,
}

fn default_timeout_ms() -> u64 {
    50
}
fn default_refresh_ms() -> u64 {
    10
}
fn default_watch_timeout_ms() -> u64 {
    1000
}

impl Default for PowerSpec {
    fn default() -> Self {
        Self {
            timeout_ms: default_timeout_ms(),
            refresh_ms: default_refresh_ms(),
            watch_timeout_ms: default_watch_timeout_ms(),
            relay: RelayKind::default(),
            gpio: None,
        }
    }
}

impl Launch {
    /// Reads and validates a launch file.
    pub fn load(path: &Path) -> Result<Self, LaunchError> {
        let text = std::fs::read_to_string(path).map_err(|e| LaunchError::Read {
            file: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates launch-file text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path) -> Result<Self, LaunchError> {
        let de = toml::Deserializer::parse(text).map_err(|e| LaunchError::Invalid {
            file: path.to_path_buf(),
            key: "(syntax)".into(),
            reason: e.to_string(),
        })?;
        let mut launch: Launch =
            serde_path_to_error::deserialize(de).map_err(|e| LaunchError::Invalid {
                file: path.to_path_buf(),
                key: e.path().to_string(),
                reason: e.into_inner().message().to_string(),
            })?;
        let bad = |key: String, reason: &str| LaunchError::Invalid {
            file: path.to_path_buf(),
            key,
            reason: reason.to_string(),
        };
        if launch.stages.is_empty() {
            return Err(bad("stage".into(), "at least one stage is needed"));
        }
        let mut names = std::collections::HashSet::new();
        for (i, s) in launch.stages.iter().enumerate() {
            if s.name.len() > touchplan_ipc::STAGE_NAME_LEN
                || !s
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(bad(
                    format!("stage[{i}].name"),
                    "use at most 32 letters, digits, '-' and '_'",
                ));
            }
            if s.command.trim().is_empty() {
                return Err(bad(format!("stage[{i}].command"), "must not be empty"));
            }
            if s.name.is_empty() || !names.insert(s.name.clone()) {
                return Err(bad(
                    format!("stage[{i}].name"),
                    "must be unique and non-empty",
                ));
            }
            if !(s.start_timeout_s.is_finite() && s.start_timeout_s > 0.0) {
                return Err(bad(format!("stage[{i}].start_timeout_s"), "must be > 0"));
            }
            if !(s.restart_window_s.is_finite() && s.restart_window_s > 0.0) {
                return Err(bad(format!("stage[{i}].restart_window_s"), "must be > 0"));
            }
            if s.heartbeat_timeout_ms < 20 {
                return Err(bad(
                    format!("stage[{i}].heartbeat_timeout_ms"),
                    "must be at least 20 (stages beat every 5 ms)",
                ));
            }
            if s.stall_timeout_ms != 0 && s.stall_timeout_ms < s.heartbeat_timeout_ms {
                return Err(bad(
                    format!("stage[{i}].stall_timeout_ms"),
                    "must be 0 (off) or at least heartbeat_timeout_ms",
                ));
            }
            if s.rt.fifo_priority.is_some_and(|p| !(1..=99).contains(&p)) {
                return Err(bad(
                    format!("stage[{i}].rt.fifo_priority"),
                    "must be 1..=99",
                ));
            }
            let max_spin = touchplan_runtime::waiter::MAX_SPIN_US;
            if s.rt.spin_us.is_some_and(|us| u64::from(us) > max_spin) {
                return Err(bad(
                    format!("stage[{i}].rt.spin_us"),
                    "must be at most 1000 (one cycle; a spin is for the wait within a cycle)",
                ));
            }
            if s.rt.spin_us.is_some_and(|us| us > 0) && s.rt.cpu_affinity.is_empty() {
                return Err(bad(
                    format!("stage[{i}].rt.spin_us"),
                    "needs rt.cpu_affinity (a spinning stage belongs on a CPU of its own)",
                ));
            }
        }
        if launch
            .rt
            .fifo_priority
            .is_some_and(|p| !(1..=99).contains(&p))
        {
            return Err(bad("rt.fifo_priority".into(), "must be 1..=99"));
        }
        if launch.power.refresh_ms == 0 || launch.power.timeout_ms <= launch.power.refresh_ms {
            return Err(bad(
                "power.timeout_ms".into(),
                "must be larger than power.refresh_ms (> 0)",
            ));
        }
        if launch.power.watch_timeout_ms < 10 * launch.power.refresh_ms {
            return Err(bad(
                "power.watch_timeout_ms".into(),
                "must be at least 10 x power.refresh_ms",
            ));
        }
        if launch.power.relay == RelayKind::Gpio && launch.power.gpio.is_none() {
            return Err(bad(
                "power.gpio".into(),
                "relay = \"gpio\" needs a [power.gpio] table (chip, line)",
            ));
        }
        if !(launch.stop_timeout_s.is_finite() && launch.stop_timeout_s > 0.0) {
            return Err(bad("stop_timeout_s".into(), "must be > 0"));
        }
        // The roster holds the supervisor and every stage.
        if launch.stages.len() > touchplan_ipc::MAX_STAGES - 1 {
            return Err(bad(
                "stage".into(),
                &format!("at most {} stages", touchplan_ipc::MAX_STAGES - 1),
            ));
        }
        launch.apply_clock(path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        let base = if base.as_os_str().is_empty() {
            Path::new(".")
        } else {
            base
        };
        let root = base.join(launch.root.as_deref().unwrap_or(Path::new(".")));
        launch.root_dir = std::path::absolute(&root).unwrap_or(root);
        Ok(launch)
    }

    /// The `[clock]` table checked and handed to the stages: in lockstep every stage's
    /// environment gets [`touchplan_ipc::time::CLOCK_ENV`] and
    /// [`touchplan_runtime::lockstep::LOCKSTEP_ENV`], and stall detection is off (the ethercat
    /// stage's bounded wait names a stage that gives no output; between runs the clock stands
    /// still by design).
    fn apply_clock(&mut self, path: &Path) -> Result<(), LaunchError> {
        let bad = |key: String, reason: String| LaunchError::Invalid {
            file: path.to_path_buf(),
            key,
            reason,
        };
        let c = &self.clock;
        if c.mode == ClockMode::RealTime {
            return Ok(());
        }
        if !(1..=60_000).contains(&c.wait_ms) {
            return Err(bad("clock.wait_ms".into(), "must be 1..=60000".into()));
        }
        if u64::from(c.spin_us) > touchplan_runtime::waiter::MAX_SPIN_US {
            return Err(bad("clock.spin_us".into(), "must be at most 1000".into()));
        }
        let has = |name: &str| self.stages.iter().any(|s| s.name == name);
        let default = |names: &[&str]| -> Vec<String> {
            names
                .iter()
                .filter(|n| has(n))
                .map(|n| n.to_string())
                .collect()
        };
        let bus = c.bus.clone().unwrap_or_else(|| default(&["tactile"]));
        let cycle = c
            .cycle
            .clone()
            .unwrap_or_else(|| default(&["filter", "planner"]));
        for (key, names) in [("bus", &bus), ("cycle", &cycle)] {
            for (i, n) in names.iter().enumerate() {
                if !has(n) {
                    return Err(bad(
                        format!("clock.{key}[{i}]"),
                        format!("no stage named {n:?} in this launch"),
                    ));
                }
            }
        }
        let Some((i, master)) =
            (self.stages.iter().enumerate()).find(|(_, s)| s.name == "ethercat")
        else {
            return Err(bad(
                "clock.mode".into(),
                "lockstep needs a stage named \"ethercat\" (the cycle master)".into(),
            ));
        };
        if c.wait_ms >= master.heartbeat_timeout_ms {
            return Err(bad(
                "clock.wait_ms".into(),
                format!(
                    "must be below stage[{i}].heartbeat_timeout_ms ({} ms): the ethercat stage's \
                     wait for the sim's answer blocks its heartbeat",
                    master.heartbeat_timeout_ms
                ),
            ));
        }
        let cfg = touchplan_runtime::lockstep::LockstepConfig {
            wait_ns: c.wait_ms * 1_000_000,
            bus,
            cycle,
            observers: c.observers.clone(),
            supervised: true,
        };
        let env = touchplan_runtime::lockstep::LockstepConfig::parse(&cfg.to_env())
            .map_err(|e| bad("clock".into(), e.to_string()))?
            .to_env();
        let spin_us = c.spin_us;
        for s in &mut self.stages {
            if s.name == "ethercat" && s.rt.spin_us.is_none() && spin_us > 0 {
                s.env.insert(
                    touchplan_runtime::waiter::SPIN_ENV.into(),
                    spin_us.to_string(),
                );
            }
            s.env
                .insert(touchplan_ipc::time::CLOCK_ENV.into(), "lockstep".into());
            s.env.insert(
                touchplan_runtime::lockstep::LOCKSTEP_ENV.into(),
                env.clone(),
            );
            s.stall_timeout_ms = 0;
        }
        Ok(())
    }

    /// The checks before anything starts: the root directory exists; every stage command
    /// resolves to an executable file (a bare name beside `touchplan`, then on `PATH`; a path
    /// relative to the root); every file an argument names (the value of `--config`, `--urdf`,
    /// ... and any argument ending in `.toml`, `.urdf`, `.py`, ...) is readable. Records the
    /// resolved commands ([`StageSpec::program`]). Errors name the file, the stage and the key.
    pub fn check(&mut self, path: &Path) -> Result<(), LaunchError> {
        let bad = |key: String, reason: String| LaunchError::Invalid {
            file: path.to_path_buf(),
            key,
            reason,
        };
        if !self.root_dir.is_dir() {
            return Err(bad(
                "root".into(),
                format!("{} is not a directory", self.root_dir.display()),
            ));
        }
        let root = self.root_dir.clone();
        for (i, s) in self.stages.iter_mut().enumerate() {
            let program = crate::spawn::resolve_in(&s.command, &root).map_err(|why| {
                bad(
                    format!("stage[{i}].command"),
                    format!("stage {}: {why}", s.name),
                )
            })?;
            s.program = Some(program);
            for (j, file) in file_arguments(&s.args) {
                let p = root.join(file);
                if let Err(e) = std::fs::File::open(&p) {
                    return Err(bad(
                        format!("stage[{i}].args[{j}]"),
                        format!("stage {}: cannot read {}: {e}", s.name, p.display()),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The directory of the per-stage log files (`logs.dir` relative to the root).
    pub fn log_dir(&self) -> PathBuf {
        self.root_dir.join(&self.logs.dir)
    }

    /// Where a stage's output goes.
    pub fn log_mode(&self, stage: &StageSpec) -> LogMode {
        stage.log.unwrap_or(self.logs.mode)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_launch_files_load() {
        for f in ["sim.toml", "target.toml", "sim-bridge.toml"] {
            let p = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../config/launch")
                .join(f);
            Launch::load(&p).unwrap_or_else(|e| panic!("{e}"));
        }
    }

    const PIPELINE: &str = "[[stage]]\nname = \"ethercat\"\ncommand = \"x\"\n\
        [[stage]]\nname = \"tactile\"\ncommand = \"x\"\n\
        [[stage]]\nname = \"planner\"\ncommand = \"x\"\nstall_timeout_ms = 1000\n";

    #[test]
    fn a_lockstep_clock_reaches_every_stage_and_turns_stall_detection_off() {
        let real = Launch::parse(PIPELINE, Path::new("l.toml")).expect("real time");
        assert_eq!(real.clock.mode, ClockMode::RealTime);
        assert!(real.stages.iter().all(|s| s.env.is_empty()));
        assert_eq!(real.stages[2].stall_timeout_ms, 1000);
        let text = format!("{PIPELINE}[clock]\nmode = \"lockstep\"\nobservers = [\"rec\"]\n");
        let l = Launch::parse(&text, Path::new("l.toml")).expect("lockstep");
        // the cycle master spins its waits (the default 100 us), the others do not
        let spin = |i: usize| {
            l.stages[i]
                .env
                .get(touchplan_runtime::waiter::SPIN_ENV)
                .cloned()
        };
        assert_eq!(spin(0).as_deref(), Some("100"));
        assert_eq!((spin(1), spin(2)), (None, None));
        for s in &l.stages {
            assert_eq!(s.env[touchplan_ipc::time::CLOCK_ENV], "lockstep");
            let cfg = touchplan_runtime::lockstep::LockstepConfig::parse(
                &s.env[touchplan_runtime::lockstep::LOCKSTEP_ENV],
            )
            .expect("the participants");
            // the defaults: the bus and cycle stages this launch has
            assert_eq!(cfg.bus, ["tactile"]);
            assert_eq!(cfg.cycle, ["planner"]);
            assert_eq!(cfg.observers, ["rec"]);
            assert!(cfg.supervised);
            assert_eq!(s.stall_timeout_ms, 0);
        }
    }

    #[test]
    fn a_bad_clock_table_names_the_key() {
        for (table, key, why) in [
            (
                "mode = \"lockstep\"\ncycle = [\"filter\"]",
                "clock.cycle[0]",
                "no stage named",
            ),
            (
                "mode = \"lockstep\"\nwait_ms = 0",
                "clock.wait_ms",
                "1..=60000",
            ),
            (
                "mode = \"lockstep\"\nwait_ms = 500",
                "clock.wait_ms",
                "heartbeat_timeout_ms",
            ),
            ("mode = \"fast\"", "clock.mode", "unknown variant"),
            (
                "mode = \"lockstep\"\nspin_us = 2000",
                "clock.spin_us",
                "at most 1000",
            ),
        ] {
            let text = format!("{PIPELINE}[clock]\n{table}\n");
            let e = Launch::parse(&text, Path::new("l.toml"))
                .expect_err(table)
                .to_string();
            assert!(
                e.contains("l.toml") && e.contains(key) && e.contains(why),
                "{table}: {e}"
            );
        }
        let no_master = "[[stage]]\nname = \"a\"\ncommand = \"x\"\n[clock]\nmode = \"lockstep\"\n";
        let e = Launch::parse(no_master, Path::new("l.toml"))
            .expect_err("no master")
            .to_string();
        assert!(e.contains("ethercat"), "{e}");
    }

    #[test]
    fn unknown_keys_name_file_and_key() {
        let e = Launch::parse(
            "[[stage]]\nname = \"a\"\ncommand = \"x\"\nbogus = 1\n",
            Path::new("l.toml"),
        )
        .expect_err("unknown key accepted");
        let msg = e.to_string();
        assert!(msg.contains("l.toml") && msg.contains("bogus"), "{msg}");
    }

    #[test]
    fn file_arguments_are_the_values_of_file_flags_and_files_by_extension() {
        let a: Vec<String> = [
            "--config",
            "c.toml",
            "--source",
            "sim",
            "--urdf=r.urdf",
            "x.py",
            "--out",
            "o.mcap",
            "--model",
            "m",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        assert_eq!(
            file_arguments(&a),
            vec![(1, "c.toml"), (4, "r.urdf"), (5, "x.py"), (9, "m")]
        );
    }

    #[test]
    fn relative_paths_are_relative_to_the_launch_file() {
        let l = Launch::parse(
            "root = \"../..\"\n[[stage]]\nname = \"a\"\ncommand = \"x\"\n",
            Path::new("/opt/tp/config/launch/l.toml"),
        )
        .expect("parse");
        assert_eq!(l.root_dir, Path::new("/opt/tp/config/launch/../.."));
        assert_eq!(l.log_dir(), Path::new("/opt/tp/config/launch/../../log"));
        let l = Launch::parse(
            "[[stage]]\nname = \"a\"\ncommand = \"x\"\n",
            Path::new("/e/l.toml"),
        )
        .expect("parse");
        assert_eq!(l.root_dir, Path::new("/e"));
    }

    #[test]
    fn the_check_names_the_stage_the_key_and_the_missing_file() {
        let dir = std::env::temp_dir().join(format!("tp-launch-check-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let file = dir.join("l.toml");
        let text = "[[stage]]\nname = \"a\"\ncommand = \"/bin/true\"\nargs = [\"--config\", \"nope.toml\"]\n";
        let mut l = Launch::parse(text, &file).expect("parse");
        let e = l.check(&file).expect_err("missing config").to_string();
        assert!(
            e.contains("stage[0].args[1]") && e.contains("nope.toml") && e.contains("l.toml"),
            "{e}"
        );
        std::fs::write(dir.join("nope.toml"), "").expect("write");
        l.check(&file).expect("now it exists");
        assert_eq!(l.stages[0].program.as_deref(), Some(Path::new("/bin/true")));
        let mut l = Launch::parse(
            "[[stage]]\nname = \"b\"\ncommand = \"touchplan-no-such-stage\"\n",
            &file,
        )
        .expect("parse");
        let e = l.check(&file).expect_err("missing command").to_string();
        assert!(
            e.contains("stage[0].command") && e.contains("touchplan-no-such-stage"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_spin_needs_a_cpu_of_its_own_and_at_most_a_cycle() {
        let stage =
            |rt: &str| format!("[[stage]]\nname = \"a\"\ncommand = \"x\"\nrt = {{ {rt} }}\n");
        let l = Launch::parse(
            &stage("cpu_affinity = [1], spin_us = 50"),
            Path::new("l.toml"),
        );
        assert_eq!(l.expect("valid").stages[0].rt.spin_us, Some(50));
        for (rt, why) in [
            ("spin_us = 50", "needs rt.cpu_affinity"),
            ("cpu_affinity = [1], spin_us = 1001", "at most 1000"),
        ] {
            let e = Launch::parse(&stage(rt), Path::new("l.toml")).expect_err(rt);
            let msg = e.to_string();
            assert!(
                msg.contains("stage[0].rt.spin_us") && msg.contains(why),
                "{msg}"
            );
        }
    }

    #[test]
    fn impossible_values_are_refused() {
        let e = Launch::parse(
            "[[stage]]\nname = \"a\"\ncommand = \"x\"\nstart_timeout_s = -1.0\n",
            Path::new("l.toml"),
        )
        .expect_err("negative timeout accepted");
        assert!(e.to_string().contains("stage[0].start_timeout_s"), "{e}");
    }
}
