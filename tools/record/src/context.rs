//! What a recording says about itself besides the samples: the robot model (the URDF: joint
//! names, link frames), the launch file and the configurations it names, the commit of the
//! source tree, and the offset between CLOCK_MONOTONIC (the samples' stamps) and the wall clock
//! (the MCAP log times).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use touchplan_kinematics::Chain;
use touchplan_kinematics::tree::FrameTree;

/// The default robot model, relative to the working directory (the repository's root).
pub const DEFAULT_URDF: &str = "config/robot/crops9.urdf";
/// The chain's base link (the world frame of the kinematics) and tip.
pub const BASE_LINK: &str = "base_link";
/// The chain's tip link.
pub const TIP_LINK: &str = "tool0";

/// The topic carrying the URDF text (one message; Foxglove's 3D panel loads a URDF from it).
pub const URDF_TOPIC: &str = "/robot_description";
/// Its schema name (ROS's string message: one field `data`).
pub const URDF_SCHEMA_NAME: &str = "std_msgs/msg/String";

/// The JSON schema of [`URDF_TOPIC`].
pub fn urdf_schema() -> serde_json::Value {
    serde_json::json!({
        "title": URDF_SCHEMA_NAME,
        "type": "object",
        "properties": {"data": {"type": "string", "description": "The URDF (XML)"}}
    })
}

/// The message of [`URDF_TOPIC`] for `urdf`.
pub fn urdf_message(urdf: &str) -> serde_json::Value {
    serde_json::json!({ "data": urdf })
}

/// Errors gathering the context.
#[derive(Debug, thiserror::Error)]
pub enum ContextError {
    /// A file to attach could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The URDF did not load as a chain base_link -> tool0.
    #[error("{path}: {reason}")]
    Urdf {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The launch file is not TOML.
    #[error("{path}: not a launch file: {reason}")]
    Launch {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

/// One file attached to the recording.
#[derive(Debug, Clone)]
pub struct FileAttachment {
    /// The name in the file (the path as given).
    pub name: String,
    /// MIME type.
    pub media_type: String,
    /// Contents.
    pub data: Vec<u8>,
}

/// The robot model of the recording.
#[derive(Debug, Clone)]
pub struct Robot {
    /// The chain base_link -> tool0.
    pub chain: Chain,
    /// The URDF's parent -> child transforms of the chain's links (`/tf`).
    pub tree: FrameTree,
    /// Its actuated joints' names, in joint-state order.
    pub joint_names: Vec<String>,
    /// The URDF text.
    pub urdf: String,
}

impl Robot {
    /// The robot of URDF text `xml` (`path` names it in errors): the chain
    /// [`BASE_LINK`] -> [`TIP_LINK`] and its frame tree.
    pub fn from_urdf_str(path: &Path, xml: &str) -> Result<Self, ContextError> {
        let bad = |e: touchplan_kinematics::ModelError| ContextError::Urdf {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        let chain = Chain::from_urdf_str(xml, BASE_LINK, TIP_LINK).map_err(bad)?;
        let tree = FrameTree::from_urdf_str(xml, &chain).map_err(bad)?;
        let joint_names = chain.joints().iter().map(|j| j.name.clone()).collect();
        Ok(Self {
            chain,
            tree,
            joint_names,
            urdf: xml.to_string(),
        })
    }

    /// The robot of a URDF file.
    pub fn from_urdf_file(path: &Path) -> Result<Self, ContextError> {
        let data = read(path)?;
        Self::from_urdf_str(path, &String::from_utf8_lossy(&data))
    }
}

/// Everything a recording carries besides its samples.
#[derive(Debug, Clone, Default)]
pub struct Context {
    /// The robot model, if a URDF was given or the default one exists.
    pub robot: Option<Robot>,
    /// Files attached (URDF, launch file, configurations, extras).
    pub attachments: Vec<FileAttachment>,
    /// The `touchplan` metadata record.
    pub metadata: BTreeMap<String, String>,
}

fn media_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()) {
        Some("urdf" | "xml") => "application/xml",
        Some("toml") => "application/toml",
        Some("json") => "application/json",
        _ => "text/plain",
    }
}

fn read(path: &Path) -> Result<Vec<u8>, ContextError> {
    std::fs::read(path).map_err(|source| ContextError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// The files a launch file names as `--config` arguments of its stages.
pub fn launch_configs(path: &Path, text: &str) -> Result<Vec<PathBuf>, ContextError> {
    let v: toml::Value = toml::from_str(text).map_err(|e| ContextError::Launch {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let mut out = Vec::new();
    let stages = v.get("stage").and_then(|s| s.as_array());
    for stage in stages.into_iter().flatten() {
        let args: Vec<&str> = stage
            .get("args")
            .and_then(|a| a.as_array())
            .into_iter()
            .flatten()
            .filter_map(|a| a.as_str())
            .collect();
        for w in args.windows(2) {
            if w[0] == "--config" {
                out.push(PathBuf::from(w[1]));
            }
        }
        for a in &args {
            if let Some(p) = a.strip_prefix("--config=") {
                out.push(PathBuf::from(p));
            }
        }
    }
    out.dedup();
    Ok(out)
}

/// The commit of the source tree in the working directory (`git describe`-like: the hash, with
/// `-dirty` when the tree has changes), or `TOUCHPLAN_COMMIT`, or `unknown`.
pub fn commit() -> String {
    if let Ok(c) = std::env::var("TOUCHPLAN_COMMIT") {
        return c;
    }
    let git = |args: &[&str]| {
        Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "HEAD"]) {
        Some(hash) if !hash.is_empty() => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty { format!("{hash}-dirty") } else { hash }
        }
        _ => "unknown".to_string(),
    }
}

/// CLOCK_REALTIME minus CLOCK_MONOTONIC (ns), from the tightest of a few readings.
pub fn wall_clock_offset_ns() -> i128 {
    let real = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i128)
    };
    let mut best = (i128::MAX, 0i128);
    for _ in 0..5 {
        let a = i128::from(touchplan_ipc::monotonic_ns());
        let r = real();
        let b = i128::from(touchplan_ipc::monotonic_ns());
        if b - a < best.0 {
            best = (b - a, r - (a + b) / 2);
        }
    }
    best.1
}

/// Builds the context of a recording.
#[derive(Debug, Clone, Default)]
pub struct ContextBuilder {
    /// The URDF (None: [`DEFAULT_URDF`] if it exists).
    pub urdf: Option<PathBuf>,
    /// No robot model at all.
    pub no_urdf: bool,
    /// The launch file (attached with every configuration it names).
    pub launch: Option<PathBuf>,
    /// Where the launch file's relative paths start: the directory `touchplan up` runs in
    /// (default: the working directory).
    pub run_dir: Option<PathBuf>,
    /// More files to attach.
    pub extra: Vec<PathBuf>,
}

impl ContextBuilder {
    /// Reads every file and loads the robot model.
    pub fn build(&self, namespace: &str) -> Result<Context, ContextError> {
        let mut ctx = Context::default();
        let attach = |ctx: &mut Context, path: &Path| -> Result<Vec<u8>, ContextError> {
            let data = read(path)?;
            let name = path.display().to_string();
            if !ctx.attachments.iter().any(|a| a.name == name) {
                ctx.attachments.push(FileAttachment {
                    name,
                    media_type: media_type(path).to_string(),
                    data: data.clone(),
                });
            }
            Ok(data)
        };
        let urdf = match (&self.urdf, self.no_urdf) {
            (_, true) => None,
            (Some(p), false) => Some(p.clone()),
            (None, false) => Some(PathBuf::from(DEFAULT_URDF)).filter(|p| p.exists()),
        };
        if let Some(path) = &urdf {
            let data = attach(&mut ctx, path)?;
            let robot = Robot::from_urdf_str(path, &String::from_utf8_lossy(&data))?;
            ctx.metadata
                .insert("urdf".into(), path.display().to_string());
            ctx.metadata.insert(
                "joint_names".into(),
                serde_json::to_string(&robot.joint_names).unwrap_or_default(),
            );
            ctx.metadata
                .insert("link_names".into(), link_names(&robot.chain).join(","));
            ctx.robot = Some(robot);
        }
        if let Some(path) = &self.launch {
            let data = attach(&mut ctx, path)?;
            ctx.metadata
                .insert("launch".into(), path.display().to_string());
            let configs = launch_configs(path, &String::from_utf8_lossy(&data))?;
            let (mut names, mut missing) = (Vec::new(), Vec::new());
            for c in configs {
                let full = match &self.run_dir {
                    Some(d) if c.is_relative() => d.join(&c),
                    _ => c.clone(),
                };
                if full.exists() {
                    attach(&mut ctx, &full)?;
                    names.push(c.display().to_string());
                } else {
                    tracing::warn!(
                        "{}: {} not found (relative to {}): not attached",
                        path.display(),
                        c.display(),
                        self.run_dir.as_deref().unwrap_or(Path::new(".")).display()
                    );
                    missing.push(c.display().to_string());
                }
            }
            ctx.metadata.insert("configs".into(), names.join(","));
            if !missing.is_empty() {
                ctx.metadata
                    .insert("configs_missing".into(), missing.join(","));
            }
        }
        for p in &self.extra {
            attach(&mut ctx, p)?;
        }
        ctx.metadata.insert("commit".into(), commit());
        ctx.metadata
            .insert("namespace".into(), namespace.to_string());
        ctx.metadata.insert(
            "recorder".into(),
            concat!("touchplan-record ", env!("CARGO_PKG_VERSION")).into(),
        );
        ctx.metadata.insert(
            "log_time".into(),
            "wall clock (ns since 1970, UTC): the sample's header.t_produced_ns (CLOCK_MONOTONIC) \
             moved by clock_offset_ns; the payloads keep the monotonic stamps"
                .into(),
        );
        Ok(ctx)
    }
}

/// The chain's link names: base, then every link with a frame, in chain order.
pub fn link_names(chain: &Chain) -> Vec<String> {
    chain.link_names().map(str::to_string).collect()
}
