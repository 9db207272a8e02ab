//! The replacing executable's world: a sandbox of its own (namespace, iceoryx2 root and file
//! prefix, removed afterwards, as `touchplan_runtime::testing` and the experiment's runs make
//! them), the child process in it (SIGTERM, then SIGKILL, when the replay ends however it
//! ends; SIGTERM too if the replay dies), and the roster that names the replay's own process
//! as the producer of the inputs it publishes (the stage's trusted reads take them).

use crate::ReplayError;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};
use touchplan_ipc::{
    Heartbeat, IoxNode, IoxSettings, Namespace, Publisher, Roster, RosterEntry, StageState,
    Subscriber, topics, write_name,
};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A private iceoryx2 domain: namespace, root and prefix; removed when dropped.
pub struct Sandbox {
    /// Root and prefix.
    pub settings: IoxSettings,
    /// The namespace.
    pub namespace: Namespace,
    dir: PathBuf,
}

impl Sandbox {
    /// A fresh sandbox below the temporary directory.
    pub fn new() -> Result<Self, ReplayError> {
        let id = format!(
            "{}x{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        );
        let dir = std::env::temp_dir().join(format!("touchplan-replay-{id}"));
        let namespace = Namespace::new(&format!("replay{id}"))
            .map_err(|e| ReplayError::Stage(format!("sandbox namespace: {e}")))?;
        Ok(Self {
            settings: IoxSettings {
                root: dir.join("iox2"),
                prefix: format!("tprp{id}_"),
            },
            namespace,
            dir,
        })
    }
}

impl Drop for Sandbox {
    fn drop(&mut self) {
        for f in self.settings.shm_files() {
            let _ = std::fs::remove_file(f);
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The stage process: ended (SIGTERM, after 3 s SIGKILL) when dropped.
pub struct StageProcess {
    child: Option<Child>,
    exe: PathBuf,
}

impl StageProcess {
    /// Starts `exe args` in `sandbox` (its environment: namespace, root, prefix; log level
    /// `log`), in `workdir` (None: the replay's), stdin closed, in a process group of its own,
    /// SIGTERM when the replay dies.
    pub fn spawn(
        exe: &Path,
        args: &[String],
        workdir: Option<&Path>,
        sandbox: &Sandbox,
        log: &str,
    ) -> Result<Self, ReplayError> {
        use std::os::unix::process::CommandExt;
        let mut cmd = Command::new(exe);
        if let Some(d) = workdir {
            cmd.current_dir(d);
        }
        cmd.args(args)
            .env("TOUCHPLAN_IOX2_ROOT", &sandbox.settings.root)
            .env("TOUCHPLAN_IOX2_PREFIX", &sandbox.settings.prefix)
            .env("TOUCHPLAN_NAMESPACE", sandbox.namespace.as_str())
            .env("TOUCHPLAN_LOG", log)
            .env_remove(touchplan_runtime::STANDBY_ENV)
            .stdin(Stdio::null());
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                libc::setpgid(0, 0);
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        let child = cmd
            .spawn()
            .map_err(|e| ReplayError::Stage(format!("cannot start {}: {e}", exe.display())))?;
        Ok(Self {
            child: Some(child),
            exe: exe.to_path_buf(),
        })
    }

    /// Its pid.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// An error if it has ended.
    pub fn check_alive(&mut self) -> Result<(), ReplayError> {
        if let Some(c) = &mut self.child
            && let Ok(Some(st)) = c.try_wait()
        {
            self.child = None;
            return Err(ReplayError::Stage(format!(
                "{} ended ({st})",
                self.exe.display()
            )));
        }
        Ok(())
    }

    /// SIGTERM, wait up to 3 s, then SIGKILL.
    pub fn stop(&mut self) {
        let Some(mut c) = self.child.take() else {
            return;
        };
        // SAFETY: signalling our own child.
        unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(3) {
            if let Ok(Some(_)) = c.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = c.kill();
        let _ = c.wait();
    }
}

impl Drop for StageProcess {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Publishes the roster: the replay's own process speaks for `stages` (the producers of the
/// inputs it publishes) and for the supervisor.
pub fn publish_roster(
    node: &IoxNode,
    ns: &Namespace,
    stages: &[&str],
) -> Result<Publisher<Roster>, ReplayError> {
    let mut p = topics::ROSTER
        .publisher(node, ns)
        .map_err(|e| ReplayError::Stage(format!("roster: {e}")))?;
    let mut r = Roster::default();
    let pid = std::process::id();
    for (dst, name) in r
        .entries
        .iter_mut()
        .zip(stages.iter().chain(&["supervisor"]))
    {
        let mut e = RosterEntry {
            pid,
            ..Default::default()
        };
        write_name(&mut e.name, name);
        *dst = e;
        r.count += 1;
    }
    p.send(r)
        .map_err(|e| ReplayError::Stage(format!("roster: {e}")))?;
    Ok(p)
}

/// Waits until process `pid` says Ready (or Running, Degraded) in its heartbeat, at most
/// `timeout`; an error if it ends first or does not.
pub fn wait_ready(
    beats: &Subscriber<Heartbeat>,
    stage: &mut StageProcess,
    roster: &Publisher<Roster>,
    timeout: Duration,
) -> Result<(), ReplayError> {
    let t0 = Instant::now();
    let pid = stage.pid();
    loop {
        let mut ready = false;
        beats
            .for_each(|b| {
                ready |= b.pid == pid
                    && matches!(
                        StageState::from_code(b.state),
                        Some(StageState::Ready | StageState::Running | StageState::Degraded)
                    );
            })
            .map_err(|e| ReplayError::Stage(format!("heartbeats: {e}")))?;
        if ready {
            return Ok(());
        }
        stage.check_alive()?;
        // hand the roster to the stage's subscriber once it is there
        let _ = roster.update_connections();
        if t0.elapsed() > timeout {
            return Err(ReplayError::Stage(format!(
                "the stage (pid {pid}) did not report Ready within {:.1} s",
                timeout.as_secs_f64()
            )));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}
