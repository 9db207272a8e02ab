//! touchplan's private iceoryx2 configuration: its own root directory (owner-only) and its own
//! file prefix, so that touchplan's resources never mix with another iceoryx2 user's and a test
//! can run a whole pipeline in a directory of its own.
//!
//! The root and prefix come from the environment (set by the supervisor and by tests) or fall
//! back to per-user defaults:
//!
//! | variable | default | meaning |
//! |---|---|---|
//! | `TOUCHPLAN_IOX2_ROOT` | `$XDG_RUNTIME_DIR/touchplan/iceoryx2/`, else `/tmp/touchplan-<uid>/iceoryx2/` | iceoryx2 root path (node and service files) |
//! | `TOUCHPLAN_IOX2_PREFIX` | `tp_` | prefix of every file, also of the shared memory in `/dev/shm` |

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::PathBuf;

/// Environment variable naming the iceoryx2 root directory.
pub const ROOT_ENV: &str = "TOUCHPLAN_IOX2_ROOT";
/// Environment variable naming the file prefix.
pub const PREFIX_ENV: &str = "TOUCHPLAN_IOX2_PREFIX";
/// The default file prefix.
pub const DEFAULT_PREFIX: &str = "tp_";

/// Errors setting up the iceoryx2 configuration.
#[derive(Debug, thiserror::Error)]
pub enum IoxConfigError {
    /// The root directory could not be created or is unsafe.
    #[error("iceoryx2 root {path}: {reason}")]
    Root {
        /// The directory.
        path: PathBuf,
        /// Why it cannot be used.
        reason: String,
    },
    /// A value is not valid for iceoryx2.
    #[error("{what} {value:?} is not valid for iceoryx2: {reason}")]
    Invalid {
        /// Which value.
        what: &'static str,
        /// The value.
        value: String,
        /// Why.
        reason: String,
    },
}

/// Where touchplan keeps its iceoryx2 files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IoxSettings {
    /// The iceoryx2 root path (node and service directories live below it).
    pub root: PathBuf,
    /// The prefix of every file iceoryx2 creates, including `/dev/shm` segments.
    pub prefix: String,
}

impl IoxSettings {
    /// Settings from `TOUCHPLAN_IOX2_ROOT` / `TOUCHPLAN_IOX2_PREFIX`, else the defaults.
    pub fn from_env() -> Self {
        let root = std::env::var_os(ROOT_ENV)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .unwrap_or_else(default_root);
        let prefix = std::env::var(PREFIX_ENV)
            .ok()
            .filter(|v| !v.is_empty())
            .unwrap_or_else(|| DEFAULT_PREFIX.to_string());
        Self { root, prefix }
    }

    /// Creates the root directory (mode 0700) if needed and checks that it belongs to this user
    /// and is not accessible by others.
    pub fn ensure_root(&self) -> Result<(), IoxConfigError> {
        let err = |reason: String| IoxConfigError::Root {
            path: self.root.clone(),
            reason,
        };
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(&self.root)
            .map_err(|e| err(format!("cannot create: {e}")))?;
        let meta = std::fs::metadata(&self.root).map_err(|e| err(format!("cannot stat: {e}")))?;
        // SAFETY: geteuid has no failure mode.
        let uid = unsafe { libc::geteuid() };
        if meta.uid() != uid {
            return Err(err(format!(
                "owned by uid {}, not by this user (uid {uid})",
                meta.uid()
            )));
        }
        if meta.mode() & 0o077 != 0 {
            // Our own directory with loose bits (e.g. created by hand): tighten it.
            std::fs::set_permissions(&self.root, std::fs::Permissions::from_mode(0o700))
                .map_err(|e| err(format!("cannot restrict to 0700: {e}")))?;
        }
        Ok(())
    }

    /// The iceoryx2 configuration for these settings (root created and checked).
    pub fn config(&self) -> Result<iceoryx2::config::Config, IoxConfigError> {
        use iceoryx2::prelude::*;
        self.ensure_root()?;
        let mut cfg = iceoryx2::config::Config::default();
        let mut root = self.root.to_string_lossy().into_owned();
        if !root.ends_with('/') {
            root.push('/');
        }
        let path = Path::new(root.as_bytes()).map_err(|e| IoxConfigError::Invalid {
            what: "root path",
            value: root.clone(),
            reason: format!("{e:?}"),
        })?;
        cfg.global.set_root_path(&path);
        cfg.global.prefix =
            FileName::new(self.prefix.as_bytes()).map_err(|e| IoxConfigError::Invalid {
                what: "prefix",
                value: self.prefix.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(cfg)
    }

    /// Files in `/dev/shm` that carry this prefix (what a clean stop must leave none of).
    pub fn shm_files(&self) -> Vec<PathBuf> {
        list_with_prefix(std::path::Path::new("/dev/shm"), &self.prefix)
    }

    /// Makes iceoryx2's per-domain node counter (`/dev/shm/<prefix>…node.<version>.global_mgmt`)
    /// owner-only. iceoryx2 0.10 creates it with mode 0666, unlike every other file, so another
    /// local user could read and write the domain's node ids. Called after every node creation:
    /// the window between its creation and this call is the first node's start only.
    pub fn restrict_global_mgmt(&self) {
        use std::os::unix::fs::{MetadataExt, PermissionsExt};
        // SAFETY: geteuid has no failure mode.
        let uid = unsafe { libc::geteuid() };
        for f in self.shm_files() {
            if !f.to_string_lossy().ends_with(".global_mgmt") {
                continue;
            }
            if let Ok(m) = std::fs::metadata(&f)
                && m.uid() == uid
                && m.mode() & 0o077 != 0
            {
                let _ = std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o600));
            }
        }
    }

    /// Every file below the root directory.
    pub fn root_files(&self) -> Vec<PathBuf> {
        let mut out = Vec::new();
        walk(&self.root, &mut out);
        out
    }
}

fn default_root() -> PathBuf {
    if let Some(dir) = std::env::var_os("XDG_RUNTIME_DIR").filter(|v| !v.is_empty()) {
        return PathBuf::from(dir).join("touchplan").join("iceoryx2");
    }
    // SAFETY: geteuid has no failure mode.
    let uid = unsafe { libc::geteuid() };
    PathBuf::from(format!("/tmp/touchplan-{uid}/iceoryx2"))
}

fn list_with_prefix(dir: &std::path::Path, prefix: &str) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    rd.filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
        .map(|e| e.path())
        .collect()
}

fn walk(dir: &std::path::Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.filter_map(Result::ok) {
        let p = e.path();
        if p.is_dir() {
            walk(&p, out);
        } else {
            out.push(p);
        }
    }
}
