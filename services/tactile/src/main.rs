//! `touchplan-tactile`: the tactile stage. Reads the module's CAN frames (sim bus, socketcan or
//! a candump log), decodes and checks them, computes the wrench on the cover (eqs. (1)-(5))
//! with gravity compensation from link 4's orientation (joint state + robot model), and
//! publishes a `TactileSample` per reading; a STALE sample when no complete reading arrived
//! within the module's `max_age`.
#![forbid(unsafe_code)]

use anyhow::Context;
use clap::{Parser, ValueEnum};
use nalgebra::{Rotation3, UnitQuaternion};
use std::path::PathBuf;
use std::time::Duration;
use touchplan_ipc::exit::ConfigContext;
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
#[command(
    version,
    about = "Tactile stage: CAN frames -> wrench on the cover (eqs. 1-5)"
)]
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
    #[arg(long, default_value_os_t = touchplan_ipc::cli::default_config("config/robot/crops9.urdf"))]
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

/// Decoding, wrench and publishing of one module.
struct TactilePath {
    decoder: Decoder,
    estimator: WrenchEstimator,
    samples: touchplan_ipc::Publisher<TactileSample>,
    chain: Chain,
    link: touchplan_kinematics::LinkRef,
    q: JointVector,
    module_id: u32,
    js_max_age_ns: u64,
    last_js: Option<JointState>,
    /// When the last complete, good reading was published.
    last_reading_ns: u64,
}

impl TactilePath {
    /// One frame: a sample when it completes a reading. Bad frames are counted by the decoder
    /// and dropped: they never become a force.
    fn on_frame(&mut self, raw: &RawFrame, stage: &mut Stage) -> anyhow::Result<()> {
        let started = stage.begin_cycle();
        let reading = match self.decoder.push(raw) {
            Ok(Some(r)) => r,
            Ok(None) | Err(_) => return Ok(()),
        };
        let now = monotonic_ns();
        let mut s = TactileSample {
            module: self.module_id,
            reading_counter: u32::from(reading.counter),
            ..Default::default()
        };
        let (orientation, fresh) = match &self.last_js {
            Some(js) if now.saturating_sub(js.header.t_produced_ns) <= self.js_max_age_ns => {
                let n = (js.count as usize).min(self.chain.dof());
                for i in 0..n {
                    self.q[i] = js.position[i];
                }
                s.header.cycle = js.header.cycle;
                s.header.t_cycle_ns = js.header.t_cycle_ns;
                (
                    self.chain.forward(&self.q).isometry(&self.link).rotation,
                    true,
                )
            }
            _ => (UnitQuaternion::identity(), false),
        };
        let rot: Rotation3<f64> = orientation.to_rotation_matrix();
        let Ok(w) = self.estimator.estimate(&reading, &rot) else {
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
        if w.contact_point_resolved {
            s.flags |= TactileSample::CONTACT_POINT_VALID;
        }
        s.saturated_mask = sat;
        s.bad_frames = self.decoder.stats().dropped();
        s.sensor_forces = w.sensor_forces;
        s.force = w.force.into();
        s.torque = w.torque.into();
        s.line_point = w.line_point.map_or([0.0; 3], Into::into);
        s.contact_point = w.contact_point.into();
        s.force_world = (orientation * w.force).into();
        s.orientation = [orientation.i, orientation.j, orientation.k, orientation.w];
        self.samples.send(s)?;
        self.last_reading_ns = now;
        stage.end_cycle(started, s.header.cycle, false);
        Ok(())
    }

    /// A STALE sample: no wrench, only the flag and the bad-frame count.
    fn send_stale(&mut self) -> anyhow::Result<()> {
        self.samples.send(TactileSample {
            module: self.module_id,
            flags: TactileSample::STALE,
            bad_frames: self.decoder.stats().dropped(),
            ..Default::default()
        })?;
        Ok(())
    }
}

fn main() -> std::process::ExitCode {
    touchplan_ipc::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_ipc::exit::parse_args();
    args.common.init_logging("tactile");
    let ns = args.common.namespace()?;
    let config = args
        .common
        .config
        .clone()
        .unwrap_or_else(|| touchplan_ipc::cli::default_config("config/tactile/link4.toml"));
    let module = Module::load(&config)
        .with_context(|| format!("loading {}", config.display()))
        .config_error()?;
    let chain = Chain::from_urdf_file(&args.urdf, "base_link", "tool0")
        .with_context(|| format!("loading {}", args.urdf.display()))
        .config_error()?;
    let frame_name = module.config().frame.clone();
    let Some(link) = chain.link(&frame_name) else {
        return Err(anyhow::anyhow!(
            "{}: frame = {frame_name:?} is not a link of {}",
            config.display(),
            args.urdf.display()
        ))
        .config_error();
    };
    let mut stage = Stage::builder("tactile").namespace(ns.clone()).create()?;
    let node = stage.node();
    let joints = topics::JOINT_STATE.subscriber(node, &ns, 1)?;
    let mut trust = touchplan_ipc::trust::Trust::open(node, &ns)?;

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
            let path = args
                .replay
                .clone()
                .context("--source replay needs --replay FILE")?;
            other = Some(Box::new(CandumpReplay::open(
                &path,
                ReplayOptions {
                    pacing: Pacing::Timestamps { speed: 1.0 },
                    device: None,
                },
            )?));
        }
    }
    // A warm standby waits here until the supervisor promotes it (its twin died).
    if !stage.standby()? {
        stage.shutdown();
        return Ok(());
    }
    let samples = topics::TACTILE.publisher(stage.node(), &ns)?;
    stage.attach(&can_event)?;
    let poll_timer = touchplan_ipc::PeriodicTimer::new(Duration::from_millis(1))?;
    let poll_token = if other.is_some() {
        Some(stage.attach(&poll_timer)?)
    } else {
        None
    };

    let mut path = TactilePath {
        decoder: Decoder::new(module.wire_format()),
        estimator: WrenchEstimator::new(&module),
        samples,
        chain,
        link,
        q: JointVector::zeros(),
        module_id: args.module_id,
        js_max_age_ns: (args.joint_state_max_age_ms * 1e6) as u64,
        last_js: None,
        last_reading_ns: monotonic_ns(),
    };
    let max_age_ns = module.max_age().as_nanos() as u64;
    let mut stale_reported = false;
    let mut next_stale_ns = 0u64;
    stage.ready()?;
    tracing::info!(source = ?args.source, config = %config.display(), "tactile stage ready");

    loop {
        let deadline = if stale_reported {
            next_stale_ns
        } else {
            path.last_reading_ns + max_age_ns
        };
        match stage.wait(Some(deadline.max(monotonic_ns() + 100_000)))? {
            Wake::Terminate(sig) => {
                tracing::info!(sig, "terminating");
                break;
            }
            Wake::Ready(r) => {
                trust.refresh()?;
                if let Some(js) = joints.latest_trusted(&trust)? {
                    path.last_js = Some(js);
                }
                // At every wake, not only on the CAN event: a lost event wake-up (iceoryx2
                // 0.10, ipc/tests/lost_wakeup.rs) costs one heartbeat period at most.
                can_event.try_wait(|_| {})?;
                if let Some(bus) = &sim_bus {
                    while let Some(f) = bus.frames.next()? {
                        path.on_frame(&to_raw(&f), &mut stage)?;
                    }
                }
                if let (Some(src), Some(tok)) = (other.as_mut(), poll_token)
                    && r.contains(tok)
                {
                    poll_timer.try_tick()?;
                    while let Some(raw) = src.recv(Duration::ZERO)? {
                        path.on_frame(&raw, &mut stage)?;
                    }
                }
            }
            Wake::Deadline => {}
        }
        let now = monotonic_ns();
        if now.saturating_sub(path.last_reading_ns) > max_age_ns {
            if !stale_reported {
                tracing::warn!(
                    age_ms = (now - path.last_reading_ns) as f64 / 1e6,
                    "tactile data stale"
                );
                stale_reported = true;
                stage.set_state(StageState::Degraded);
            }
            if now >= next_stale_ns {
                path.send_stale()?;
                next_stale_ns = now + max_age_ns;
            }
        } else if path.decoder.stats().readings > 0 && stage.state() != StageState::Running {
            if stale_reported {
                tracing::info!("tactile data fresh again");
            }
            stale_reported = false;
            stage.set_state(StageState::Running);
        }
    }
    let decoder = &path.decoder;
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
