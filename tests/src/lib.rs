//! # touchplan-tests: end-to-end test support
//!
//! Launches real touchplan processes in a [`Sandbox`] of their own (namespace, iceoryx2 root,
//! file prefix), so tests run in parallel without seeing each other, and kills them and removes
//! their files when the test ends, however it ends.
//!
//! The stage binaries are found in the target directory of the running test
//! (`target/<profile>/`); [`bin`] builds them once per test process with the same cargo and
//! profile if they are missing or older than the test binary, so `cargo test --workspace` needs no
//! separate build step.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// A shipped launch file's text (`rel` from the repository root) with its `root` made
/// absolute, so that a copy written anywhere (a sandbox directory) runs the same stages with the
/// same files.
pub fn shipped_launch(rel: &str) -> String {
    let path = repo_root().join(rel);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let dir = path.parent().expect("a launch file's directory");
    let mut out = String::with_capacity(text.len());
    let mut done = false;
    for line in text.lines() {
        match line.strip_prefix("root = ") {
            Some(v) if !done => {
                let rel = v.trim().trim_matches('"');
                let abs = dir
                    .join(rel)
                    .canonicalize()
                    .expect("the launch file's root exists");
                out.push_str(&format!("root = {:?}\n", abs.display().to_string()));
                done = true;
            }
            _ => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    assert!(done, "{rel} has no root line");
    out
}

fn profile_dir() -> PathBuf {
    // target/<profile>/deps/<test-binary>
    let exe = std::env::current_exe().expect("current exe");
    exe.parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps")
        .to_path_buf()
}

/// The path of a workspace binary, built on first use if it is missing or stale.
pub fn bin(name: &str) -> PathBuf {
    static BUILT: OnceLock<Result<(), String>> = OnceLock::new();
    let dir = profile_dir();
    let path = dir.join(name);
    let built = BUILT.get_or_init(|| {
        let test_exe = std::env::current_exe().ok();
        let fresh = |p: &Path| {
            let (Ok(b), Some(t)) = (
                std::fs::metadata(p).and_then(|m| m.modified()),
                test_exe.as_ref(),
            ) else {
                return false;
            };
            std::fs::metadata(t)
                .and_then(|m| m.modified())
                .is_ok_and(|tm| b >= tm)
        };
        if fresh(&path) {
            return Ok(());
        }
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let release = dir.file_name().is_some_and(|n| n == "release");
        let mut cmd = Command::new(cargo);
        cmd.current_dir(repo_root())
            .args(["build", "--workspace", "--bins"]);
        if release {
            cmd.arg("--release");
        }
        let target_dir = dir.parent().expect("target dir").to_path_buf();
        cmd.env("CARGO_TARGET_DIR", target_dir);
        match cmd.status() {
            Ok(s) if s.success() => Ok(()),
            Ok(s) => Err(format!("cargo build --bins failed: {s}")),
            Err(e) => Err(format!("cannot run cargo: {e}")),
        }
    });
    if let Err(e) = built {
        panic!("{e}");
    }
    assert!(
        path.exists(),
        "{} does not exist after building",
        path.display()
    );
    path
}

/// A [`touchplan_runtime::testing::Sandbox`] (own namespace, iceoryx2 root and prefix) that also
/// owns the processes it spawned: they get SIGTERM, then SIGKILL, when it is dropped.
pub struct Sandbox {
    base: touchplan_runtime::testing::Sandbox,
    children: Vec<(String, Child)>,
}

impl std::ops::Deref for Sandbox {
    type Target = touchplan_runtime::testing::Sandbox;
    fn deref(&self) -> &Self::Target {
        &self.base
    }
}

impl Sandbox {
    /// A fresh sandbox; `tag` names it in paths.
    pub fn new(tag: &str) -> Self {
        let base = touchplan_runtime::testing::Sandbox::new(tag);
        std::fs::create_dir_all(&base.dir).expect("sandbox dir");
        Self {
            base,
            children: Vec::new(),
        }
    }

    /// A command for a workspace binary (built if needed) with this sandbox's environment, run
    /// from the repository root (configuration paths are relative to it).
    pub fn command(&self, binary: &str) -> Command {
        let mut c = self.base.command(&bin(binary).to_string_lossy());
        c.current_dir(repo_root())
            .env(
                "TOUCHPLAN_LOG",
                std::env::var("TOUCHPLAN_TEST_LOG").unwrap_or("warn".into()),
            )
            .stdin(Stdio::null());
        c
    }

    /// Spawns a process that is killed when the sandbox is dropped.
    pub fn spawn(&mut self, name: &str, mut cmd: Command) -> u32 {
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {name}: {e}"));
        let pid = child.id();
        self.children.push((name.to_string(), child));
        pid
    }

    /// The pid of the spawned process `name`, while it is a child of the sandbox.
    pub fn child_pid(&self, name: &str) -> Option<u32> {
        self.children
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| c.id())
    }

    /// Sends SIGTERM to a spawned process and waits (at most `timeout`) for its exit status.
    pub fn terminate(&mut self, name: &str, timeout: Duration) -> Option<std::process::ExitStatus> {
        let idx = self.children.iter().position(|(n, _)| n == name)?;
        let (_, mut child) = self.children.remove(idx);
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if let Ok(Some(st)) = child.try_wait() {
                return Some(st);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let _ = child.kill();
        let _ = child.wait();
        None
    }

    /// The pid of a spawned process (while it is the sandbox's).
    pub fn pid_of(&self, name: &str) -> Option<u32> {
        self.children
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| c.id())
    }

    /// Whether a spawned process is still alive.
    pub fn is_alive(&mut self, name: &str) -> bool {
        self.children
            .iter_mut()
            .find(|(n, _)| n == name)
            .is_some_and(|(_, c)| matches!(c.try_wait(), Ok(None)))
    }

    /// A node of the test itself in this sandbox.
    pub fn node(&self, name: &str) -> touchplan_ipc::IoxNode {
        touchplan_runtime::create_node(name, &self.settings).expect("test node")
    }
}

impl Drop for Sandbox {
    fn drop(&mut self) {
        for (_, c) in self.children.iter_mut().rev() {
            // SAFETY: signalling our own child.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
        let t0 = Instant::now();
        for (_, c) in self.children.iter_mut() {
            while t0.elapsed() < Duration::from_secs(2) {
                if let Ok(Some(_)) = c.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
        // The base sandbox removes the files when it drops, after the children are gone.
    }
}

pub use touchplan_runtime::testing::until;

/// CPU time a process used so far (user + system, all its threads; s), from `/proc`.
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The fields after the command name (which is in parentheses and may hold spaces).
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let (utime, stime): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
    // SAFETY: sysconf has no failure mode for this name.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Some((utime + stime) / hz.max(1.0))
}

pub mod bridge;
pub mod failover;
pub mod netns;
pub mod pipeline;
pub use pipeline::{InvariantReport, Invariants, Pipeline, STAGES, alive};
