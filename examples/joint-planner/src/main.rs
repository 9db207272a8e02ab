//! # An example of your own stage: a joint-space planner in ~100 lines
//!
//! Swapped in for touchplan's planner by one line of a launch file
//! (`config/launch/example-joint-planner.toml`):
//!
//! ```toml
//! [[stage]]
//! name = "planner"
//! command = "touchplan-example-joint-planner"
//! args = ["--joint", "2", "--offset", "0.2"]
//! ```
//!
//! What a stage must do to fit (the contract, `ipc/LAYOUT.md` and `../shared/DESIGN.md`):
//! create a [`Stage`] (it blocks SIGTERM, creates the iceoryx2 node in the supervisor's
//! namespace and root, taken from the environment, and beats the heartbeat the supervisor
//! watches), open its ports, report `Ready`, then per cycle read the newest `JointState` and
//! publish one `JointCommand` with the joint state's `cycle` and `t_cycle_ns` copied into its
//! header (the ethercat stage applies a command only for a recent cycle). It ends with exit 0 on
//! SIGTERM. On the lockstep clock (a launch's `[clock] mode = "lockstep"`) it also takes the
//! joint state's tick as its clock and acknowledges every cycle after its outputs: the cycle
//! master waits for that. Everything else (what it computes, its language) is up to you.
//!
//! This one moves joint `--joint` by `--offset` rad from where it was at start with a
//! proportional law, rate-limited, and holds every other joint where it was.

use clap::Parser;
use touchplan_ipc::{ClockTick, JointCommand, JointState, MAX_JOINTS, StageState, time, topics};
use touchplan_runtime::{Stage, Wake, cli::CommonArgs, lockstep::Acker};

#[global_allocator]
static ALLOC: touchplan_runtime::alloc::CyclicAlloc = touchplan_runtime::alloc::CyclicAlloc;

#[derive(Parser)]
#[command(
    version,
    about = "Example planner stage: move one joint by an offset and hold"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The joint to move (0-based).
    #[arg(long, default_value_t = 2)]
    joint: usize,
    /// How far to move it from its start position (rad or m).
    #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
    offset: f64,
    /// Gain of the proportional law (1/s).
    #[arg(long, default_value_t = 2.0)]
    gain: f64,
    /// Speed limit (rad/s or m/s).
    #[arg(long, default_value_t = 0.2)]
    max_speed: f64,
}

fn main() -> std::process::ExitCode {
    touchplan_runtime::exit::main_with(run)
}

fn run() -> anyhow::Result<()> {
    let args: Args = touchplan_runtime::exit::parse_args();
    args.common.init_logging("example-planner");
    let ns = args.common.namespace()?;
    anyhow::ensure!(args.joint < MAX_JOINTS, "--joint must be < {MAX_JOINTS}");
    anyhow::ensure!(
        args.offset.is_finite() && args.gain > 0.0 && args.max_speed > 0.0,
        "--offset must be finite, --gain and --max-speed > 0"
    );

    let mut stage = Stage::builder("planner").namespace(ns.clone()).create()?;
    let joint_state = topics::JOINT_STATE.subscriber(stage.node(), &ns, 1)?;
    let cycle = topics::CYCLE.listener(stage.node(), &ns)?;
    let mut commands = topics::JOINT_COMMAND.publisher(stage.node(), &ns)?;
    stage.attach(&cycle)?;
    let mut acker = match time::is_lockstep() {
        true => Some(Acker::open(stage.node(), &ns, stage.name())?),
        false => None,
    };
    stage.ready()?;
    tracing::info!(
        joint = args.joint,
        offset = args.offset,
        "example planner ready"
    );

    let mut target: Option<[f64; MAX_JOINTS]> = None;
    loop {
        match stage.wait(None)? {
            Wake::Terminate(_) => break,
            // Every wake (the cycle event or the heartbeat tick) drains the listener and looks
            // at the newest joint state: iceoryx2 0.10 can lose an event wake-up.
            Wake::Ready(_) => {
                cycle.try_wait(|_| {})?;
            }
            _ => continue,
        }
        let Some(js) = joint_state.latest()? else {
            continue;
        };
        if js.flags & JointState::INPUTS_STALE == 0 {
            // the stamps of this cycle's outputs: the host's clock, or in lockstep the tick's
            time::advance_to(js.header.t_cycle_ns);
            step(&args, &js, &mut target, &mut commands, &mut stage)?;
        }
        if let Some(a) = &mut acker {
            a.ack(js.header.cycle, ClockTick::CYCLE)?;
        }
    }
    stage.shutdown();
    Ok(())
}

/// One cycle: the command for `js`.
fn step(
    args: &Args,
    js: &JointState,
    target: &mut Option<[f64; MAX_JOINTS]>,
    commands: &mut touchplan_ipc::Publisher<JointCommand>,
    stage: &mut Stage,
) -> anyhow::Result<()> {
    let started = stage.begin_cycle();
    let n = (js.count as usize).min(MAX_JOINTS);
    let goal = target.get_or_insert_with(|| {
        let mut t = js.position;
        if args.joint < n {
            t[args.joint] += args.offset;
        }
        t
    });
    let mut cmd = JointCommand {
        count: n as u32,
        mode: JointCommand::VELOCITY,
        ..Default::default()
    };
    cmd.header.cycle = js.header.cycle;
    cmd.header.t_cycle_ns = js.header.t_cycle_ns;
    for (i, g) in goal.iter().enumerate().take(n) {
        let v = args.gain * (g - js.position[i]);
        cmd.velocity[i] = v.clamp(-args.max_speed, args.max_speed);
        cmd.position[i] = js.position[i];
    }
    commands.send(cmd)?;
    stage.end_cycle(started, js.header.cycle, false);
    stage.set_state(StageState::Running);
    Ok(())
}
