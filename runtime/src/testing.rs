//! Support for tests that launch processes: a private namespace, iceoryx2 root and file prefix
//! per test (so tests run in parallel without seeing each other), child processes that are
//! killed when the test ends however it ends, and a polling helper.
//!
//! ```no_run
//! use touchplan_runtime::testing::{Guard, Sandbox};
//! let sb = Sandbox::new("mytest");
//! let child = Guard::spawn(sb.command("/path/to/stage")); // killed when `child` drops
//! assert!(sb.leftovers().is_empty() || true);
//! ```

use std::path::PathBuf;
use std::process::{Child, Command};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};
use touchplan_ipc::{IoxSettings, Namespace};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A test's own namespace, iceoryx2 root and prefix; removes the root when dropped.
pub struct Sandbox {
    pub settings: IoxSettings,
    pub namespace: Namespace,
    pub dir: PathBuf,
}

impl Sandbox {
    /// A fresh sandbox; `tag` names it in paths. Panics if it cannot be set up (test support).
    pub fn new(tag: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let id = format!("{}x{}", std::process::id(), n);
        let dir = std::env::temp_dir().join(format!("tp-test-{tag}-{id}"));
        let settings = IoxSettings {
            root: dir.join("iox2"),
            prefix: format!("tpt{id}_"),
        };
        Self {
            settings,
            namespace: Namespace::new(&format!("t{id}")).expect("namespace"),
            dir,
        }
    }

    /// A command for `program` with this sandbox's environment (root, prefix, namespace).
    pub fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("TOUCHPLAN_IOX2_ROOT", &self.settings.root)
            .env("TOUCHPLAN_IOX2_PREFIX", &self.settings.prefix)
            .env("TOUCHPLAN_NAMESPACE", self.namespace.as_str())
            .env("TOUCHPLAN_LOG", "warn");
        c
    }

    /// Files of this sandbox's domain that are still there, except iceoryx2's per-domain
    /// node counter (`<prefix>..._node.<version>.global_mgmt`), which iceoryx2 creates once per
    /// domain, shares between all nodes and never removes by design (it belongs to no node).
    pub fn leftovers(&self) -> Vec<PathBuf> {
        let mut v = self.settings.root_files();
        v.extend(self.settings.shm_files());
        v.retain(|p| !p.to_string_lossy().ends_with(".global_mgmt"));
        v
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

/// A child process that is killed (SIGKILL) when dropped.
pub struct Guard(pub Option<Child>);

impl Guard {
    /// Spawns `cmd` (panics if it cannot start).
    pub fn spawn(mut cmd: Command) -> Self {
        Self(Some(cmd.spawn().expect("spawn")))
    }
    /// The child's pid (-1 once it was reaped).
    pub fn pid(&self) -> i32 {
        self.0.as_ref().map(|c| c.id() as i32).unwrap_or(-1)
    }
    /// Waits for the exit, at most `timeout`; returns the status and how long it took.
    pub fn wait_timeout(
        &mut self,
        timeout: Duration,
    ) -> Option<(std::process::ExitStatus, Duration)> {
        let start = Instant::now();
        let child = self.0.as_mut()?;
        while start.elapsed() < timeout {
            if let Ok(Some(st)) = child.try_wait() {
                self.0 = None;
                return Some((st, start.elapsed()));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        None
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Polls `f` until it returns Some, at most `timeout`.
pub fn until<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    None
}

/// Waits (at most `timeout`) until every stage in `stages` reports Running or Degraded in its
/// heartbeat, and returns the newest heartbeat of every stage seen.
pub fn wait_for_running(
    node: &touchplan_ipc::IoxNode,
    ns: &Namespace,
    stages: &[&str],
    timeout: Duration,
) -> Option<std::collections::HashMap<String, touchplan_ipc::Heartbeat>> {
    use touchplan_ipc::StageState;
    let beats = touchplan_ipc::topics::HEARTBEAT
        .subscriber(node, ns, 256)
        .expect("heartbeat subscriber");
    let mut last = std::collections::HashMap::new();
    until(timeout, || {
        beats
            .for_each(|b| {
                last.insert(b.stage_name().to_string(), *b);
            })
            .expect("receive heartbeats");
        stages
            .iter()
            .all(|s| {
                last.get(*s).is_some_and(|b: &touchplan_ipc::Heartbeat| {
                    matches!(
                        StageState::from_code(b.state),
                        Some(StageState::Running | StageState::Degraded)
                    )
                })
            })
            .then_some(())
    })?;
    Some(last)
}
