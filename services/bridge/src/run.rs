//! The bridge process from its configuration to its end: [`run`] loads and checks the
//! configuration, starts the network thread (Zenoh) and runs the stage thread until a
//! termination signal, then closes the session (waiting at most 3 s for it).

use crate::config::{BridgeConfig, Output, Ros2Config};
use crate::counters::Counters;
use crate::network::{self, NetSetup};
use crate::{outbound, session, stage};
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use touchplan_ipc::Namespace;
use touchplan_runtime::Stage;
use touchplan_runtime::exit::ConfigContext;

/// The joint names for ROS 2: configured, or from the robot model.
fn joint_names(r: &Ros2Config, outputs: &[Output], file: &Path) -> anyhow::Result<Vec<String>> {
    if !r.joint_names.is_empty() {
        return Ok(r.joint_names.clone());
    }
    let wanted = outputs
        .iter()
        .any(|o| matches!(o.ros2, Some((_, crate::ros2::msgs::RosType::JointState))));
    let urdf = match (&r.urdf, wanted) {
        (Some(p), _) => p.clone(),
        (None, true) => PathBuf::from("config/robot/crops9.urdf"),
        (None, false) => return Ok(Vec::new()),
    };
    let path = if urdf.is_relative() {
        touchplan_runtime::cli::config_base().join(&urdf)
    } else {
        urdf
    };
    let xml = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{}: ros2.urdf: cannot read {} (set ros2.joint_names or ros2.urdf)",
            file.display(),
            path.display()
        )
    })?;
    let chain = touchplan_kinematics::Chain::from_urdf_str(&xml, &r.base_link, &r.tip_link)
        .map_err(|e| anyhow::anyhow!("{}: ros2.urdf: {}: {e}", file.display(), path.display()))?;
    Ok(chain.joints().iter().map(|j| j.name.clone()).collect())
}

/// Runs the bridge with the configuration `path` in namespace `ns` until a termination signal
/// (configuration errors are marked as such: the process exits with `EX_CONFIG`).
pub fn run(path: &Path, ns: &Namespace) -> anyhow::Result<()> {
    let file = path.display().to_string();
    let cfg = BridgeConfig::from_file(path).config_error()?;
    let outputs = cfg.outputs(&file).config_error()?;
    let zenoh = session::zenoh_config(&cfg.zenoh)
        .with_context(|| file.clone())
        .config_error()?;
    let joint_names = joint_names(&cfg.ros2, &outputs, path).config_error()?;

    let mut keys = Vec::new();
    for o in &outputs {
        if o.json {
            keys.push((format!("{}:json", o.topic.key), o.rate_hz));
        }
        if o.ros2.is_some() {
            keys.push((format!("{}:ros2", o.topic.key), o.rate_hz));
        }
    }
    let counters = Arc::new(Counters::new(keys));
    let (queue, rx) = outbound::out_queue(
        outputs.iter().map(|o| o.queue).collect(),
        (0..outputs.len())
            .map(|i| (network::first_key(&outputs, i), outputs[i].key_count()))
            .collect(),
        counters.clone(),
    );
    let (goal_tx, goal_rx) = std::sync::mpsc::sync_channel(cfg.goals.queue);

    let stage = Stage::builder("bridge").namespace(ns.clone()).create()?;
    let stop = Arc::new(AtomicBool::new(false));
    let net = network::spawn(NetSetup {
        zenoh,
        express: cfg.zenoh.express,
        congestion: if cfg.zenoh.congestion == "drop" {
            zenoh::qos::CongestionControl::Drop
        } else {
            zenoh::qos::CongestionControl::Block
        },
        namespace: ns.as_str().to_string(),
        outputs: outputs.clone(),
        ros2: cfg.ros2.clone(),
        joint_names,
        goals: cfg.goals.clone(),
        counters: counters.clone(),
        rx,
        queue: queue.clone(),
        goal_tx,
        stop: stop.clone(),
    })
    .context("starting the network thread")?;
    tracing::info!(
        config = %file,
        listen = ?cfg.zenoh.listen,
        connect = ?cfg.zenoh.connect,
        remote_goals = cfg.goals.enabled,
        "bridge starting"
    );
    let result = stage::run(stage::StageSetup {
        stage,
        outputs,
        poll_us: cfg.poll_us,
        queue,
        counters,
        goals: cfg.goals.enabled.then_some(goal_rx),
        ack_timeout_ns: (cfg.goals.ack_timeout_s * 1e9) as u64,
    });
    stop.store(true, Ordering::Relaxed);
    // The session closes within a few hundred ms; a network that hangs it does not hold the
    // stage's exit (its node is already gone).
    let t0 = Instant::now();
    while !net.is_finished() && t0.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(10));
    }
    if net.is_finished() {
        let _ = net.join();
    } else {
        tracing::warn!("the Zenoh session did not close within 3 s");
    }
    result
}
