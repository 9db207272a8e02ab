//! Running the experiment: per controller a launch file, a sandboxed pipeline under
//! `touchplan up`, a recording, the goal; then the report over all recordings.

use crate::config::{ConfigError, ControllerSpec, ExperimentConfig, GoalFile};
use crate::launch;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::{Duration, Instant};
use touchplan_ipc::{IoxSettings, Namespace, StageState, topics};
use touchplan_record::{RecordError, Recorder, Summary};
use touchplan_report::{LoadError, Report, ReportError, Run, load_run, write_report_with};
use touchplan_runtime::create_node;
use touchplan_runtime::lockstep::{Acker, Follower};

/// Errors of an experiment.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The experiment's configuration is wrong.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A file or directory could not be written or read.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A process could not be started.
    #[error("cannot start {program}: {source}")]
    Spawn {
        /// The program.
        program: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The pipeline did not come up or ended early.
    #[error("{controller}: {reason} (log: {log})")]
    Pipeline {
        /// The controller of the run.
        controller: String,
        /// What happened.
        reason: String,
        /// The supervisor's log.
        log: PathBuf,
    },
    /// iceoryx2 set-up of the experiment's own node failed.
    #[error("{0}")]
    Ipc(String),
    /// The recorder failed.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// A recording could not be loaded.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The report could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// The two-contact scene failed.
    #[error(transparent)]
    TwoContacts(#[from] crate::two_contacts::TwoContactsError),
    /// Stopped by a signal.
    #[error("interrupted")]
    Interrupted,
    /// Bad options.
    #[error("{0}")]
    Options(String),
}

/// What to run.
#[derive(Debug, Clone)]
pub struct Options {
    /// The experiment file.
    pub experiment: PathBuf,
    /// The output directory (created).
    pub out: PathBuf,
    /// Controllers to run (names of the experiment file; empty = all).
    pub controllers: Vec<String>,
    /// Recording time after the goal, instead of the file's `duration_s`.
    pub duration_s: Option<f64>,
    /// The directory the pipeline runs in; the configuration paths are relative to it
    /// (default: the current directory, the repository root).
    pub workdir: PathBuf,
    /// The `touchplan` binary (default: beside the current executable, else from `PATH`).
    pub touchplan: Option<PathBuf>,
    /// Print one progress line per second.
    pub progress: bool,
    /// `TOUCHPLAN_LOG` of the pipeline's processes.
    pub pipeline_log: String,
    /// Set from outside (a signal) to stop early.
    pub cancel: Arc<AtomicBool>,
    /// Run the experiment file's two-contact scene (in process) after the pipeline runs.
    pub two_contacts: bool,
    /// Real time (the stage processes) or lockstep (the stages' steps in this process).
    pub clock: crate::clock::Clock,
}

impl Options {
    /// Options for `experiment`, writing into `out`, everything else default.
    pub fn new(experiment: impl Into<PathBuf>, out: impl Into<PathBuf>) -> Self {
        Self {
            experiment: experiment.into(),
            out: out.into(),
            controllers: Vec::new(),
            duration_s: None,
            workdir: PathBuf::from("."),
            touchplan: None,
            progress: true,
            pipeline_log: "warn".into(),
            cancel: Arc::new(AtomicBool::new(false)),
            two_contacts: true,
            clock: crate::clock::Clock::RealTime,
        }
    }
}

/// One controller's run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The controller.
    pub controller: String,
    /// The recording (`DIR/<controller>.mcap`).
    pub mcap: PathBuf,
    /// The launch file used (`DIR/<controller>/launch.toml`).
    pub launch: PathBuf,
    /// The supervisor's and stages' output (`DIR/<controller>/touchplan.log`).
    pub log: PathBuf,
    /// The recorder's counts.
    pub summary: Summary,
    /// How the supervisor ended (None: it had to be killed).
    pub supervisor_exit: Option<ExitStatus>,
    /// Wall time of the run.
    pub elapsed: Duration,
    /// Lockstep: the simulated seconds after the goal (None in real time).
    pub simulated_s: Option<f64>,
}

/// The result of an experiment.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Per controller.
    pub runs: Vec<RunResult>,
    /// The report over all recordings.
    pub report: Report,
    /// The loaded recordings.
    pub loaded: Vec<Run>,
    /// The two-contact scene, if it ran.
    pub two_contacts: Option<crate::two_contacts::TwoContactsOutcome>,
    /// Per controller in lockstep (empty in real time).
    pub lockstep: Vec<crate::clock::LockstepResult>,
    /// Per controller in real time: whether the run is valid (empty in lockstep).
    pub validity: Vec<crate::validity::Validity>,
}

/// The `touchplan` binary: beside the current executable if it is there, else from `PATH`
/// (as the supervisor resolves its stages).
pub fn resolve_touchplan() -> PathBuf {
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        let beside = dir.join("touchplan");
        if beside.exists() {
            return beside;
        }
    }
    PathBuf::from("touchplan")
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> ExperimentError + '_ {
    move |source| ExperimentError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn must_exist(workdir: &Path, p: &Path, file: &Path, key: &str) -> Result<(), ExperimentError> {
    if workdir.join(p).is_file() {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            path: file.to_path_buf(),
            key: key.to_string(),
            reason: format!(
                "{} does not exist (relative to {})",
                p.display(),
                workdir.display()
            ),
        }
        .into())
    }
}

/// Runs the experiment: every selected controller in turn, then the report into `out`.
pub fn run(opts: &Options) -> Result<Outcome, ExperimentError> {
    let cfg = ExperimentConfig::load(&opts.experiment)?;
    let controllers = cfg
        .select(&opts.controllers)
        .map_err(ExperimentError::Options)?;
    let duration = opts.duration_s.unwrap_or(cfg.duration_s);
    if !(duration.is_finite() && duration > 0.0) {
        return Err(ExperimentError::Options(format!(
            "duration {duration}: must be > 0 s"
        )));
    }
    let wd = &opts.workdir;
    let file = &opts.experiment;
    must_exist(wd, &cfg.launch_template, file, "launch_template")?;
    must_exist(wd, &cfg.sim_config, file, "sim_config")?;
    must_exist(wd, &cfg.goal, file, "goal")?;
    for (i, c) in cfg.controllers.iter().enumerate() {
        if controllers.iter().any(|s| s.name == c.name) {
            must_exist(
                wd,
                &c.planner_config,
                file,
                &format!("controllers[{i}].planner_config"),
            )?;
        }
    }
    let goal = GoalFile::load(&wd.join(&cfg.goal))?;
    std::fs::create_dir_all(&opts.out).map_err(io_err(&opts.out))?;
    if opts.clock == crate::clock::Clock::InProcess {
        let out = opts.out.canonicalize().map_err(io_err(&opts.out))?;
        let crate::clock::LockstepRuns {
            runs: loaded,
            traces,
            results: lockstep,
        } = crate::clock::run_lockstep(opts, &cfg, &controllers, duration)?;
        let report = write_report_with(&loaded, &out, cfg.threshold_n)?;
        let stiffness: Vec<_> = traces
            .iter()
            .zip(&loaded)
            .map(|(t, r)| crate::clock::stiffness_of(t, &r.label))
            .collect();
        let two = finish_report(opts, &cfg, &out, &report, stiffness)?;
        let md = out.join("report.md");
        let mut text = std::fs::read_to_string(&md).map_err(io_err(&md))?;
        text.push('\n');
        text.push_str(&crate::clock::section(&lockstep));
        std::fs::write(&md, text).map_err(io_err(&md))?;
        return Ok(Outcome {
            runs: Vec::new(),
            report,
            loaded,
            two_contacts: two,
            lockstep,
            validity: Vec::new(),
        });
    }
    let template_path = wd.join(&cfg.launch_template);
    let template = std::fs::read_to_string(&template_path).map_err(io_err(&template_path))?;
    std::fs::create_dir_all(&opts.out).map_err(io_err(&opts.out))?;
    let out = opts.out.canonicalize().map_err(io_err(&opts.out))?;
    let touchplan = opts.touchplan.clone().unwrap_or_else(resolve_touchplan);

    let mut results = Vec::new();
    for c in &controllers {
        let spec = RunSpec {
            controller: c,
            cfg: &cfg,
            goal: &goal,
            template: &template,
            template_path: &template_path,
            out: &out,
            duration,
            touchplan: &touchplan,
            opts,
        };
        results.push(run_one(&spec)?);
    }
    let loaded: Vec<Run> = results
        .iter()
        .map(|r| load_run(&r.mcap, &r.controller))
        .collect::<Result<_, _>>()?;
    let report = write_report_with(&loaded, &out, cfg.threshold_n)?;
    // the online stiffness estimate of every run (planner/status)
    let stiffness = loaded
        .iter()
        .map(crate::stiffness::read)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| ExperimentError::Options(e.to_string()))?;
    let two = finish_report(opts, &cfg, &out, &report, stiffness)?;
    let lockstep = opts.clock == crate::clock::Clock::Lockstep;
    let validity = results
        .iter()
        .map(|r| match lockstep {
            true => crate::validity::of_lockstep(&r.controller, &r.mcap, &r.summary),
            false => crate::validity::of(&r.controller, &r.mcap, &r.summary),
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| ExperimentError::Options(e.to_string()))?;
    let md = out.join("report.md");
    let mut text = std::fs::read_to_string(&md).map_err(io_err(&md))?;
    text.push('\n');
    if lockstep {
        text.push_str(&crate::clock::section_processes(&results));
        text.push('\n');
        text.push_str(&crate::validity::section_lockstep(&validity));
    } else {
        text.push_str(&crate::validity::section(&validity));
    }
    std::fs::write(&md, text).map_err(io_err(&md))?;
    Ok(Outcome {
        runs: results,
        report,
        loaded,
        two_contacts: two,
        lockstep: Vec::new(),
        validity,
    })
}

/// The report's sections after the table and figures, whichever clock: the stiffness
/// estimate against the scene's c_p, then the two-contact scene (in process) if it runs.
fn finish_report(
    opts: &Options,
    cfg: &ExperimentConfig,
    out: &Path,
    report: &Report,
    stiffness: Vec<crate::stiffness::StiffnessTrace>,
) -> Result<Option<crate::two_contacts::TwoContactsOutcome>, ExperimentError> {
    let wd = &opts.workdir;
    let md = out.join("report.md");
    {
        let contacts: Vec<Option<f64>> = report.metrics.iter().map(|m| m.first_contact).collect();
        let scene = touchplan_sim::SimConfig::load_with_base(wd.join(&cfg.sim_config), wd)
            .map_err(|e| ExperimentError::Options(e.to_string()))?;
        let section = crate::stiffness::section(
            &stiffness,
            &contacts,
            scene.scene.band.stiffness_n_per_m,
            &scene.file.scene,
        );
        let mut text = std::fs::read_to_string(&md).map_err(io_err(&md))?;
        text.push('\n');
        text.push_str(&section);
        std::fs::write(&md, text).map_err(io_err(&md))?;
    }
    let mut two = None;
    if let Some(t) = cfg.two_contacts.as_ref().filter(|_| opts.two_contacts) {
        if opts.progress {
            eprintln!(
                "two contacts: {} controllers, in process",
                t.controllers.len()
            );
        }
        let o = crate::two_contacts::run_two_contacts(t, &cfg.goal, wd, out, cfg.threshold_n)?;
        let mut text = std::fs::read_to_string(&md).map_err(io_err(&md))?;
        text.push('\n');
        text.push_str(&o.markdown);
        std::fs::write(&md, text).map_err(io_err(&md))?;
        two = Some(o);
    }
    Ok(two)
}

struct RunSpec<'a> {
    controller: &'a ControllerSpec,
    cfg: &'a ExperimentConfig,
    goal: &'a GoalFile,
    template: &'a str,
    template_path: &'a Path,
    out: &'a Path,
    duration: f64,
    touchplan: &'a Path,
    opts: &'a Options,
}

/// A private iceoryx2 domain for one run; its files are removed when dropped.
struct Domain {
    settings: IoxSettings,
    namespace: Namespace,
}

impl Domain {
    fn new(controller: &str) -> Result<Self, ExperimentError> {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let pid = std::process::id();
        // A short root: iceoryx2 puts Unix sockets below it (108-byte path limit).
        let settings = IoxSettings {
            root: std::env::temp_dir().join(format!("tpx-{pid}-{n}")),
            prefix: format!("tpx{pid}x{n}_"),
        };
        let namespace = Namespace::new(&format!("exp{pid}x{n}-{controller}"))
            .map_err(|e| ExperimentError::Ipc(e.to_string()))?;
        Ok(Self {
            settings,
            namespace,
        })
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        for f in self.settings.shm_files() {
            let _ = std::fs::remove_file(f);
        }
        let _ = std::fs::remove_dir_all(&self.settings.root);
    }
}

/// The supervisor child: SIGTERM, then SIGKILL, if still running when dropped.
struct Supervisor {
    child: Option<Child>,
}

impl Supervisor {
    fn exited(&mut self) -> Option<ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// SIGTERM and wait at most `timeout`; SIGKILL after that (returns None then).
    fn stop(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let mut child = self.child.take()?;
        if let Ok(Some(st)) = child.try_wait() {
            return Some(st);
        }
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if let Ok(Some(st)) = child.try_wait() {
                return Some(st);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = child.kill();
        let _ = child.wait();
        None
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(10));
    }
}

fn run_one(s: &RunSpec<'_>) -> Result<RunResult, ExperimentError> {
    let started = Instant::now();
    let name = s.controller.name.as_str();
    let dir = s.out.join(name);
    std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
    let launch_path = dir.join("launch.toml");
    let comment = format!(
        "Generated by touchplan-experiment for controller `{name}` from {}\n(planner: {}, sim: {}). Run from the repository root: touchplan up {}",
        s.template_path.display(),
        s.controller.planner_config.display(),
        s.cfg.sim_config.display(),
        launch_path.display()
    );
    let lockstep = s.opts.clock == crate::clock::Clock::Lockstep;
    let text = launch::generate(
        s.template,
        s.template_path,
        &s.controller.planner_config,
        &s.cfg.sim_config,
        Some(&dir.join("logs")),
        &comment,
        lockstep.then_some(&[OBSERVER, RECORDER][..]),
    )?;
    std::fs::write(&launch_path, text).map_err(io_err(&launch_path))?;
    let log_path = dir.join("touchplan.log");
    let log = std::fs::File::create(&log_path).map_err(io_err(&log_path))?;
    let log2 = log.try_clone().map_err(io_err(&log_path))?;
    let mcap = s.out.join(format!("{name}.mcap"));

    let domain = Domain::new(name)?;
    domain
        .settings
        .ensure_root()
        .map_err(|e| ExperimentError::Ipc(e.to_string()))?;
    let pipeline_error = |reason: String| ExperimentError::Pipeline {
        controller: name.to_string(),
        reason,
        log: log_path.clone(),
    };

    // This process's node and publishers first (the recorder opens what exists), then the
    // recorder: it picks up every service as the stages create them.
    let node = create_node("experiment", &domain.settings)
        .map_err(|e| ExperimentError::Ipc(e.to_string()))?;
    let ns = &domain.namespace;
    let ipc = |e: touchplan_ipc::ServiceError| ExperimentError::Ipc(e.to_string());
    let mut goals = topics::TASK_GOAL.publisher(&node, ns).map_err(ipc)?;
    let mut sim_control = match s.controller.obstacle_off_after_s {
        Some(_) => Some(topics::SIM_CONTROL.publisher(&node, ns).map_err(ipc)?),
        None => None,
    };
    let lockstep_err = |e: touchplan_runtime::lockstep::LockstepError| {
        ExperimentError::Ipc(format!("lockstep clock: {e}"))
    };
    let mut observer = match lockstep {
        true => Some((
            Follower::open(&node, ns).map_err(lockstep_err)?,
            Acker::open(&node, ns, OBSERVER).map_err(lockstep_err)?,
        )),
        false => None,
    };
    // The run's context, attached: the launch file with every configuration it names, the
    // robot model; the metadata names the controller and its planner configuration (what
    // `touchplan replay REC --stage planner` builds the stage from).
    let planner_config = s.opts.workdir.join(&s.controller.planner_config);
    let mut builder = Recorder::builder(domain.namespace.clone())
        .iox_settings(domain.settings.clone())
        .output(&mcap)
        .launch(&launch_path)
        .run_dir(&s.opts.workdir)
        .metadata("controller", name)
        .metadata("planner_config", planner_config.display().to_string());
    let urdf = s.opts.workdir.join("config/robot/crops9.urdf");
    if urdf.is_file() {
        builder = builder
            .urdf(&urdf)
            .metadata("planner_urdf", urdf.display().to_string());
    }
    if lockstep {
        builder = builder.lockstep_observer(RECORDER);
    }
    let recorder = builder.start()?;

    let limit = s.cfg.startup_timeout_s + s.goal.start_after_s + s.duration + 30.0;
    let mut cmd = Command::new(s.touchplan);
    cmd.arg("up")
        .arg(&launch_path)
        .arg("--duration")
        .arg(format!("{limit:.1}"))
        .current_dir(&s.opts.workdir)
        .env("TOUCHPLAN_NAMESPACE", domain.namespace.as_str())
        .env("TOUCHPLAN_IOX2_ROOT", &domain.settings.root)
        .env("TOUCHPLAN_IOX2_PREFIX", &domain.settings.prefix)
        .env("TOUCHPLAN_LOG", &s.opts.pipeline_log)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(log2);
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            // Die with the experiment; start with the termination signals unblocked.
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            let _ = touchplan_runtime::signals::unblock_termination_signals();
            Ok(())
        });
    }
    let child = cmd.spawn().map_err(|source| ExperimentError::Spawn {
        program: s.touchplan.to_path_buf(),
        source,
    })?;
    let mut sup = Supervisor { child: Some(child) };

    let beats = topics::HEARTBEAT.subscriber(&node, ns, 256).map_err(ipc)?;

    // Wait for the supervisor to report Running (every stage Ready, power on).
    let t0 = Instant::now();
    let timeout = Duration::from_secs_f64(s.cfg.startup_timeout_s);
    let mut running = false;
    while !running {
        if s.opts.cancel.load(Ordering::Relaxed) {
            return Err(ExperimentError::Interrupted);
        }
        if let Some(st) = sup.exited() {
            return Err(pipeline_error(format!(
                "touchplan up ended during start-up ({st})"
            )));
        }
        if t0.elapsed() > timeout {
            return Err(pipeline_error(format!(
                "the supervisor did not report Running within {:.0} s",
                timeout.as_secs_f64()
            )));
        }
        beats
            .for_each(|b| {
                if b.stage_name() == "supervisor"
                    && StageState::from_code(b.state) == Some(StageState::Running)
                {
                    running = true;
                }
            })
            .map_err(|e| ExperimentError::Ipc(e.to_string()))?;
        std::thread::sleep(Duration::from_millis(10));
    }
    if s.opts.progress {
        eprintln!(
            "{name:>9}: pipeline running after {:.1} s (namespace {ns}); goal in {:.1} s",
            t0.elapsed().as_secs_f64(),
            s.goal.start_after_s
        );
    }
    let tactile = topics::TACTILE.subscriber(&node, ns, 16).map_err(ipc)?;
    let status = topics::PLANNER_STATUS
        .subscriber(&node, ns, 16)
        .map_err(ipc)?;
    let simulated = match &mut observer {
        Some((follower, acker)) => {
            let run = LockstepRun {
                name,
                spec: s,
                goals: &mut goals,
                sim_control: &mut sim_control,
                recorder: &recorder,
                sup: &mut sup,
                log: &log_path,
            };
            Some(run.drive(follower, acker, &status, &tactile)?)
        }
        None => {
            let goal_at = Instant::now() + Duration::from_secs_f64(s.goal.start_after_s);
            let end = goal_at + Duration::from_secs_f64(s.duration);
            let obstacle_off_at = s
                .controller
                .obstacle_off_after_s
                .map(|t| goal_at + Duration::from_secs_f64(t));
            let mut goal_sent = false;
            let mut next_print = Instant::now() + Duration::from_secs(1);
            let (mut force, mut qsq) = (f64::NAN, f64::NAN);
            loop {
                let now = Instant::now();
                if s.opts.cancel.load(Ordering::Relaxed) {
                    return Err(ExperimentError::Interrupted);
                }
                if let Some(st) = sup.exited() {
                    return Err(pipeline_error(format!(
                        "touchplan up ended during the run ({st})"
                    )));
                }
                if !goal_sent && now >= goal_at {
                    goals
                        .send(s.goal.task_goal(1))
                        .map_err(|e| ExperimentError::Ipc(e.to_string()))?;
                    goal_sent = true;
                }
                if let (Some(at), Some(p)) = (obstacle_off_at, sim_control.as_mut())
                    && now >= at
                {
                    // every band out of the scene: the contact is gone
                    p.send(touchplan_ipc::SimControl {
                        op: touchplan_ipc::SimControl::OBSTACLE,
                        target: u32::MAX,
                        value: [0.0; 6],
                        ..Default::default()
                    })
                    .map_err(|e| ExperimentError::Ipc(e.to_string()))?;
                    sim_control = None;
                    if s.opts.progress {
                        eprintln!("{name:>9}: band taken out of the scene");
                    }
                }
                if now >= end {
                    break;
                }
                if let Ok(Some(t)) = tactile.latest() {
                    force = t.force.iter().map(|x| x * x).sum::<f64>().sqrt();
                }
                if let Ok(Some(st)) = status.latest() {
                    qsq = st.q_dot_sq;
                }
                if s.opts.progress && now >= next_print {
                    let t = if goal_sent {
                        format!("t = {:5.1} s", (now - goal_at).as_secs_f64())
                    } else {
                        format!("goal in {:.1} s", (goal_at - now).as_secs_f64())
                    };
                    eprintln!("{name:>9}: {t}  force {force:6.2} N  q_dot^2 {qsq:8.4}");
                    next_print += Duration::from_secs(1);
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            None
        }
    };
    drop((tactile, status, goals, beats, sim_control, observer));
    drop(node);
    finish_run(
        s,
        recorder,
        sup,
        dir,
        mcap,
        launch_path,
        log_path,
        domain,
        started,
        simulated,
    )
}

/// The end of a run: the recording stopped (while the pipeline is still running: the tail is
/// not a shutdown), the supervisor stopped, the counts written.
#[allow(clippy::too_many_arguments)]
fn finish_run(
    s: &RunSpec<'_>,
    recorder: touchplan_record::RecorderHandle,
    mut sup: Supervisor,
    dir: PathBuf,
    mcap: PathBuf,
    launch_path: PathBuf,
    log_path: PathBuf,
    domain: Domain,
    started: Instant,
    simulated_s: Option<f64>,
) -> Result<RunResult, ExperimentError> {
    let name = s.controller.name.as_str();
    let summary = recorder.stop()?;
    let supervisor_exit = sup.stop(Duration::from_secs(20));
    let counts = dir.join("recording.txt");
    std::fs::write(&counts, format!("{summary}\n")).map_err(io_err(&counts))?;
    if s.opts.progress {
        let lost = summary.total_lost();
        eprintln!(
            "{name:>9}: {} messages recorded ({lost} lost) -> {}; supervisor {}",
            summary.total_written(),
            mcap.display(),
            supervisor_exit.map_or("killed".to_string(), |st| st.to_string())
        );
    }
    drop(domain);
    Ok(RunResult {
        controller: name.to_string(),
        mcap,
        launch: launch_path,
        log: log_path,
        summary,
        supervisor_exit,
        elapsed: started.elapsed(),
        simulated_s,
    })
}

/// The observer names of the experiment in a lockstep launch: this process (the goal, the
/// sim's controls) and its recorder.
pub const OBSERVER: &str = "experiment";
/// The recorder's observer name.
pub const RECORDER: &str = "recorder";

/// A run of the stage processes on the lockstep clock, driven from the done phase of every
/// cycle: the goal and the controls at their virtual times, the end at the goal plus the
/// duration (the recorder's last cycle).
struct LockstepRun<'a, 'b> {
    name: &'a str,
    spec: &'a RunSpec<'b>,
    goals: &'a mut touchplan_ipc::Publisher<touchplan_ipc::TaskGoal>,
    sim_control: &'a mut Option<touchplan_ipc::Publisher<touchplan_ipc::SimControl>>,
    recorder: &'a touchplan_record::RecorderHandle,
    sup: &'a mut Supervisor,
    log: &'a Path,
}

impl LockstepRun<'_, '_> {
    /// Follows the clock to the end; returns the simulated seconds after the goal. The
    /// experiment holds the clock only at the cycles where it acts (the start, the goal, the
    /// band's removal, the end: [`touchplan_ipc::ClockAck::resume_cycle`]); the recorder holds
    /// it at every cycle.
    fn drive(
        self,
        follower: &mut Follower,
        acker: &mut Acker,
        status: &touchplan_ipc::Subscriber<touchplan_ipc::PlannerStatus>,
        tactile: &touchplan_ipc::Subscriber<touchplan_ipc::TactileSample>,
    ) -> Result<f64, ExperimentError> {
        use touchplan_ipc::ClockTick;
        let s = self.spec;
        let name = self.name;
        let pipeline_error = |reason: String| ExperimentError::Pipeline {
            controller: name.to_string(),
            reason,
            log: self.log.to_path_buf(),
        };
        let ipc =
            |e: touchplan_runtime::lockstep::LockstepError| ExperimentError::Ipc(e.to_string());
        let send = |e: touchplan_ipc::PortError| ExperimentError::Ipc(e.to_string());
        let ns_of = |secs: f64| (secs * 1e9).round() as u64;
        // The cycles where something is due (goal, band out, end), from the start tick on;
        // the next one is where the clock waits for this process.
        let mut plan: Option<Plan> = None;
        let t0 = Instant::now();
        let mut next_print = Instant::now() + Duration::from_secs(1);
        let mut last_tick = Instant::now();
        let (mut force, mut qsq, mut now) = (f64::NAN, f64::NAN, 0u64);
        loop {
            if s.opts.cancel.load(Ordering::Relaxed) {
                return Err(ExperimentError::Interrupted);
            }
            if let Some(st) = self.sup.exited() {
                return Err(pipeline_error(format!(
                    "touchplan up ended during the run ({st})"
                )));
            }
            // No wake-up per cycle: the clock waits at a due cycle until this process has
            // seen it, so looking every millisecond is enough.
            std::thread::sleep(Duration::from_millis(1));
            while let Some(tick) = follower.next_tick().map_err(ipc)? {
                if tick.phase != ClockTick::DONE {
                    continue;
                }
                last_tick = Instant::now();
                now = tick.header.t_cycle_ns;
                let cycle = tick.header.cycle;
                let p = plan.get_or_insert_with(|| {
                    let period = u64::from(tick.period_ns.max(1));
                    let at = |t: u64| cycle + t.div_ceil(period);
                    let goal = at(ns_of(s.goal.start_after_s));
                    let band = (s.controller.obstacle_off_after_s)
                        .map(|t| goal + ns_of(t).div_ceil(period));
                    let end = goal + ns_of(s.duration).div_ceil(period);
                    self.recorder.end_at(now + (end - cycle) * period);
                    Plan {
                        start: cycle,
                        goal,
                        goal_t: now + (goal - cycle) * period,
                        band,
                        end,
                        period,
                    }
                });
                if cycle < p.next_due(cycle) && cycle != p.start {
                    continue;
                }
                // What is due is sent before the acknowledgement: the stages take it in the
                // next cycle, on any host. Stamped with the virtual time (the goal's stamp is
                // how the planner tells goals apart).
                if cycle == p.goal {
                    let mut g = s.goal.task_goal(1);
                    g.header.t_produced_ns = now;
                    self.goals.send_unstamped(g).map_err(send)?;
                }
                if Some(cycle) == p.band
                    && let Some(pb) = self.sim_control.as_mut()
                {
                    let mut c = touchplan_ipc::SimControl {
                        op: touchplan_ipc::SimControl::OBSTACLE,
                        target: u32::MAX,
                        value: [0.0; 6],
                        ..Default::default()
                    };
                    c.header.t_produced_ns = now;
                    pb.send_unstamped(c).map_err(send)?;
                }
                if cycle >= p.end {
                    acker.ack(cycle, ClockTick::LEAVE).map_err(ipc)?;
                    // the recorder records this cycle and leaves too
                    let t = Instant::now();
                    while !self.recorder.has_left() && t.elapsed() < Duration::from_secs(10) {
                        std::thread::sleep(Duration::from_millis(5));
                    }
                    let simulated = (cycle - p.goal) as f64 * p.period as f64 / 1e9;
                    if s.opts.progress {
                        let wall = t0.elapsed().as_secs_f64();
                        eprintln!(
                            "{name:>9}: {simulated:.1} simulated s after the goal in {wall:.1} s wall, lockstep across the stage processes"
                        );
                    }
                    return Ok(simulated);
                }
                let next = p.next_due(cycle + 1);
                acker.ack_until(cycle, ClockTick::DONE, next).map_err(ipc)?;
            }
            if last_tick.elapsed() > Duration::from_secs(30) {
                return Err(pipeline_error(
                    "no lockstep tick for 30 s (the ethercat stage is the cycle master)".into(),
                ));
            }
            if let Ok(Some(t)) = tactile.latest() {
                force = t.force.iter().map(|x| x * x).sum::<f64>().sqrt();
            }
            if let Ok(Some(st)) = status.latest() {
                qsq = st.q_dot_sq;
            }
            if s.opts.progress && Instant::now() >= next_print {
                if let Some(p) = &plan {
                    let t = (now as f64 - p.goal_t as f64) / 1e9;
                    eprintln!(
                        "{name:>9}: t = {t:5.1} simulated s ({:.1} s wall)  force {force:6.2} N  q_dot^2 {qsq:8.4}",
                        t0.elapsed().as_secs_f64()
                    );
                }
                next_print += Duration::from_secs(1);
            }
        }
    }
}

/// The cycles of a lockstep run where the experiment acts.
struct Plan {
    start: u64,
    goal: u64,
    goal_t: u64,
    band: Option<u64>,
    end: u64,
    period: u64,
}

impl Plan {
    /// The first due cycle at or after `cycle`.
    fn next_due(&self, cycle: u64) -> u64 {
        [Some(self.goal), self.band, Some(self.end)]
            .into_iter()
            .flatten()
            .filter(|&c| c >= cycle)
            .min()
            .unwrap_or(self.end)
    }
}
