//! `touchplan-tactile`: the tactile stage. Reads the module's CAN frames (sim bus, socketcan or
//! a candump log), decodes and checks them, computes the wrench on the cover (eqs. (1)-(5))
//! with gravity compensation from link 4's orientation (joint state + robot model), and
//! publishes a `TactileSample` per reading; a STALE sample when no complete reading arrived
//! within the module's `max_age`.

use anyhow::{Context, bail};
use clap::{Parser, ValueEnum};
use nalgebra::{Rotation3, UnitQuaternion};
use std::path::PathBuf;
use std::time::Duration;
use touchplan_ipc::{
    CanFrame, JointState, Stage, StageState, TactileSample, Wake, cli::CommonArgs, monotonic_ns,
    topics,
};
use touchplan_kinematics::{Chain, JointVector};
use touchplan_tactile::source::{CanSource, CandumpReplay, Pacing, ReplayOptions, SocketCanSource};
use touchplan_tactile::{Decoder, Module, RawFrame, WrenchEstimator};

#[global_allocator]
static ALLOC: touchplan_ipc::alloc::CyclicAlloc = touchplan_ipc::alloc::CyclicAlloc;

#[derive(Clone, Copy, Debug, ValueEnum)]
enum SourceKind {
    /// The simulator's CAN bus over iceoryx2.
    Sim,
    /// A SocketCAN interface (target).
    Socketcan,
    /// A `candump -L` log, paced by its timestamps.
    Replay,
}

#[derive(Parser)]
#[command(version, about = "Tactile stage: CAN frames -> wrench on the cover (eqs. 1-5)")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Where the frames come from.
    #[arg(long, value_enum, default_value_t = SourceKind::Sim)]
    source: SourceKind,
    /// SocketCAN interface (with --source socketcan).
    #[arg(long, default_value = "can0")]
    interface: String,
    /// candump -L log (with --source replay).
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Robot model (for link 4's orientation in gravity compensation).
    #[arg(long, default_value = "config/robot/crops9.urdf")]
    urdf: PathBuf,
    /// Module id published in the samples (index of the contact module).
    #[arg(long, default_value_t = 0)]
    module_id: u32,
    /// A joint state older than this is not used for gravity compensation (ms).
    #[arg(long, default_value_t = 20.0)]
    joint_state_max_age_ms: f64,
}

/// Frames from the simulator's CAN bus (an iceoryx2 service carrying `CanFrame`s).
struct SimBus {
    frames: touchplan_ipc::Subscriber<CanFrame>,
}

fn to_raw(f: &CanFrame) -> RawFrame {
    let mut raw = RawFrame::data_frame(f.id, &[]);
    raw.len = f.len.min(64);
    raw.data = f.data;
    raw.extended = f.flags & CanFrame::EXTENDED != 0;
    raw.remote = f.flags & CanFrame::RTR != 0;
    raw.error = f.flags & CanFrame::ERROR != 0;
    raw.fd = f.flags & CanFrame::FD != 0;
    raw
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    args.common.init_logging("tactile");
    let ns = args.common.namespace()?;
    let config = args
        .common
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from("config/tactile/link4.toml"));
    let module = Module::load(&config).with_context(|| format!("loading {}", config.display()))?;
    let chain = Chain::from_urdf_file(&args.urdf, "base_link", "tool0")
        .with_context(|| format!("loading {}", args.urdf.display()))?;
    let frame_name = module.config().frame.clone();
    let Some(link) = chain.link(&frame_name) else {
        bail!(
            "{}: frame = {frame_name:?} is not a link of {}",
            config.display(),
            args.urdf.display()
        );
    };
    let mut stage = Stage::builder("tactile").namespace(ns.clone()).create()?;
    let node = stage.node();
    let mut samples = topics::TACTILE.publisher(node, &ns)?;
    let joints = topics::JOINT_STATE.subscriber(node, &ns, 1)?;

    // The frame source: the sim bus is event-driven; socketcan and replay are polled.
    let mut sim_bus = None;
    let mut other: Option<Box<dyn CanSource>> = None;
    let can_event = topics::CAN_BUS_EVENT.listener(node, &ns)?;
    match args.source {
        SourceKind::Sim => {
            sim_bus = Some(SimBus {
                frames: topics::CAN_BUS.subscriber(node, &ns, 64)?,
            });
        }
        SourceKind::Socketcan => {
            other = Some(Box::new(SocketCanSource::open(&args.interface)?));
        }
        SourceKind::Replay => {
            let path = args.replay.clone().context("--source replay needs --replay FILE")?;
            other = Some(Box::new(CandumpReplay::open(
                &path,
                ReplayOptions {
                    pacing: Pacing::Timestamps { speed: 1.0 },
                    device: None,
                },
            )?));
        }
    }
    let can_token = stage.attach(&can_event)?;
    let poll_timer = touchplan_ipc::PeriodicTimer::new(Duration::from_millis(1))?;
    let poll_token = if other.is_some() {
        Some(stage.attach(&poll_timer)?)
    } else {
        None
    };

    let mut decoder = Decoder::new(module.wire_format());
    let estimator = WrenchEstimator::new(&module);
    let max_age_ns = module.max_age().as_nanos() as u64;
    let js_max_age_ns = (args.joint_state_max_age_ms * 1e6) as u64;
    let mut last_js: Option<JointState> = None;
    let mut last_reading_ns = monotonic_ns();
    let mut stale_reported = false;
    let mut q = JointVector::zeros();
    stage.set_state(StageState::Ready);
    tracing::info!(source = ?args.source, config = %config.display(), "tactile stage ready");

    // Handles one frame; publishes a sample when a reading completes.
    let mut handle = |raw: &RawFrame,
                      stage: &mut Stage,
                      last_js: &Option<JointState>,
                      last_reading_ns: &mut u64,
                      stale_reported: &mut bool|
     -> anyhow::Result<()> {
        let started = stage.begin_cycle();
        let reading = match decoder.push(raw) {
            Ok(Some(r)) => r,
            Ok(None) | Err(_) => return Ok(()), // counted in the decoder's stats; never a force
        };
        let now = monotonic_ns();
        let mut s = TactileSample {
            module: args.module_id,
            reading_counter: u32::from(reading.counter),
            ..Default::default()
        };
        let (orientation, fresh) = match last_js {
            Some(js) if now.saturating_sub(js.header.t_produced_ns) <= js_max_age_ns => {
                let n = (js.count as usize).min(chain.dof());
                for i in 0..n {
                    q[i] = js.position[i];
                }
                s.header.cycle = js.header.cycle;
                s.header.t_cycle_ns = js.header.t_cycle_ns;
                (chain.forward(&q).isometry(&link).rotation, true)
            }
            _ => (UnitQuaternion::identity(), false),
        };
        let rot: Rotation3<f64> = orientation.to_rotation_matrix();
        let Ok(w) = estimator.estimate(&reading, &rot) else {
            return Ok(());
        };
        s.flags = TactileSample::VALID
            | if fresh {
                TactileSample::GRAVITY_COMPENSATED
            } else {
                TactileSample::ORIENTATION_STALE
            };
        let sat = u32::from(w.saturated_high | w.saturated_low);
        if sat != 0 {
            s.flags |= TactileSample::SATURATED;
        }
        s.saturated_mask = sat;
        s.bad_frames = decoder.stats().dropped();
        s.sensor_forces = w.sensor_forces;
        s.force = w.force.into();
        s.torque = w.torque.into();
        s.line_point = w.line_point.map_or([0.0; 3], Into::into);
        s.contact_point = w.contact_point.into();
        s.force_world = (orientation * w.force).into();
        s.orientation = [orientation.i, orientation.j, orientation.k, orientation.w];
        samples.send(s)?;
        *last_reading_ns = now;
        *stale_reported = false;
        stage.end_cycle(started, s.header.cycle, false);
        Ok(())
    };

    loop {
        let deadline = last_reading_ns + max_age_ns;
        match stage.wait(Some(deadline.max(monotonic_ns() + 1_000_000)))? {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                break;
            }
            Wake::Ready(r) => {
                if let Some(js) = joints.latest()? {
                    last_js = Some(js);
                }
                if r.contains(can_token) {
                    can_event.try_wait(|_| {})?;
                }
                if let Some(bus) = &sim_bus {
                    while let Some(f) = bus.frames.next()? {
                        let raw = to_raw(&f);
                        handle(&raw, &mut stage, &last_js, &mut last_reading_ns, &mut stale_reported)?;
                    }
                }
                if let (Some(src), Some(tok)) = (other.as_mut(), poll_token)
                    && r.contains(tok)
                {
                    poll_timer.try_tick()?;
                    while let Some(raw) = src.recv(Duration::ZERO)? {
                        handle(&raw, &mut stage, &last_js, &mut last_reading_ns, &mut stale_reported)?;
                    }
                }
            }
            Wake::Deadline => {}
        }
        let now = monotonic_ns();
        if now.saturating_sub(last_reading_ns) > max_age_ns {
            if !stale_reported {
                tracing::warn!(age_ms = (now - last_reading_ns) as f64 / 1e6, "tactile data stale");
                stale_reported = true;
                stage.set_state(StageState::Degraded);
            }
            let s = TactileSample {
                module: args.module_id,
                flags: TactileSample::STALE,
                bad_frames: decoder.stats().dropped(),
                ..Default::default()
            };
            samples.send(s)?;
            last_reading_ns = now; // next STALE sample after another max_age
            // keep it stale until a real reading resets it
            last_reading_ns -= 0;
        } else if !stale_reported && stage.state() != StageState::Running {
            stage.set_state(StageState::Running);
        }
    }
    let st = decoder.stats();
    tracing::info!(
        frames = st.frames,
        readings = st.readings,
        dropped = st.dropped(),
        "tactile stage ends"
    );
    stage.shutdown();
    Ok(())
}
