//! The stage as its own process in a network namespace with the emulator on the other end of
//! a veth pair, and the test as planner and supervisor (iceoryx2): shared by the veth tests
//! and the soak.

use super::*;
use std::time::{Duration, Instant};
use touchplan_ecat_emu::netns::Netns;
use touchplan_ecat_emu::runner::RunOptions;
use touchplan_ecat_emu::thread::EmuThread;
use touchplan_ipc::{
    Heartbeat, JointCommand, JointState, PowerCommand, StageState, monotonic_ns, topics,
};
use touchplan_runtime::testing::{Guard, Sandbox};
use touchplan_runtime::{Waiter, Wake, create_node};

// Fields drop in order: the stage first, then the emulator, the test's ports and node, the
// sandbox (its iceoryx2 root), the namespace.
pub struct Harness {
    pub child: Guard,
    pub emu: EmuThread,
    pub js: touchplan_ipc::Subscriber<JointState>,
    pub hb: touchplan_ipc::Subscriber<Heartbeat>,
    pub cmd: touchplan_ipc::Publisher<JointCommand>,
    pub power: touchplan_ipc::Publisher<PowerCommand>,
    pub waiter: Waiter,
    pub cycle_ev: touchplan_ipc::iceoryx2::port::listener::Listener<touchplan_ipc::Service>,
    pub token: touchplan_runtime::Token,
    pub last: JointState,
    pub state: StageState,
    pub code: u32,
    pub velocity: f64,
    /// The stage's heartbeat: cycles and deadline misses.
    pub beat: (u64, u64),
    pub node: Option<touchplan_ipc::IoxNode>,
    pub sb: Sandbox,
    _dir: TempDir,
    _ns: Netns,
}

impl Harness {
    /// The bus of [`devices`] and the stage in `mode`; `extra` goes into the stage's
    /// configuration (e.g. an `[rt]` table), `opts` to the emulator. `None` (after printing
    /// SKIP) where namespaces cannot be made.
    pub fn up(tag: &str, mode: &str, extra: &str, opts: RunOptions, log: &str) -> Option<Self> {
        let ns = match Netns::create() {
            Ok(ns) => ns,
            Err(e) => {
                eprintln!("SKIP: no network namespace with a veth pair here ({e})");
                return None;
            }
        };
        let emu =
            EmuThread::spawn(Some(&ns), devices(), ns.subdevice_end(), opts).expect("emulator");
        let dir = TempDir::new(tag);
        let cfg = write_config(&dir.0, ns.main_end(), mode, true, extra);
        let sb = Sandbox::new(tag);
        let node = create_node("tester", &sb.settings).expect("node");
        let n = &sb.namespace;
        let js = topics::JOINT_STATE.subscriber(&node, n, 64).expect("js");
        let hb = topics::HEARTBEAT.subscriber(&node, n, 256).expect("hb");
        let cmd = topics::JOINT_COMMAND.publisher(&node, n).expect("cmd");
        let power = topics::POWER_COMMAND.publisher(&node, n).expect("power");
        let cycle_ev = topics::CYCLE.listener(&node, n).expect("cycle");
        let mut waiter = Waiter::without_signals().expect("waiter");
        let token = waiter.attach(&cycle_ev).expect("attach");
        let mut c = sb.command("ip");
        c.args([
            "netns",
            "exec",
            ns.name(),
            env!("CARGO_BIN_EXE_touchplan-ethercat"),
            "--config",
        ])
        .arg(&cfg)
        .env("TOUCHPLAN_LOG", log);
        let child = Guard::spawn(c);
        Some(Self {
            child,
            emu,
            js,
            hb,
            cmd,
            power,
            waiter,
            cycle_ev,
            token,
            last: JointState::default(),
            state: StageState::Starting,
            code: 0,
            velocity: 0.0,
            beat: (0, 0),
            node: Some(node),
            sb,
            _dir: dir,
            _ns: ns,
        })
    }

    /// Serves the stage for `d`: answers every JointState with a velocity command (the
    /// planner), reads heartbeats; `f` sees every JointState with the stage's state and error
    /// code, and ends early with `Some`.
    pub fn run<T>(
        &mut self,
        d: Duration,
        mut f: impl FnMut(&JointState, StageState, u32) -> Option<T>,
    ) -> Option<T> {
        let end = Instant::now() + d;
        while Instant::now() < end {
            let deadline = monotonic_ns() + 5_000_000;
            if let Ok(Wake::Ready(r)) = self.waiter.wait(Some(deadline))
                && r.contains(self.token)
            {
                let _ = self.cycle_ev.try_wait(|_| {});
            }
            let (mut state, mut code, mut beat) = (self.state, self.code, self.beat);
            let _ = self.hb.for_each(|h| {
                if touchplan_ipc::read_name(&h.stage) == "ethercat" {
                    if let Some(s) = StageState::from_code(h.state) {
                        state = s;
                    }
                    code = h.error_code;
                    beat = (h.cycles, h.deadline_misses);
                }
            });
            (self.state, self.code, self.beat) = (state, code, beat);
            let mut out = None;
            while let Ok(Some(s)) = self.js.next() {
                self.last = s;
                let mut c = JointCommand {
                    count: JOINTS as u32,
                    mode: JointCommand::VELOCITY,
                    ..Default::default()
                };
                c.header.cycle = s.header.cycle;
                c.velocity[..JOINTS].fill(self.velocity);
                let _ = self.cmd.send(c);
                if out.is_none() {
                    out = f(&s, self.state, self.code);
                }
            }
            if out.is_some() {
                return out;
            }
            if let Some(Ok(Some(st))) = self.child.0.as_mut().map(|c| c.try_wait()) {
                panic!("the stage exited: {st:?}");
            }
        }
        None
    }

    /// Publishes a `PowerCommand` (the supervisor's relay refresh).
    pub fn power(&mut self, energize: bool) {
        let mut p = PowerCommand {
            energize: u32::from(energize),
            timeout_ns: 100_000_000,
            ..Default::default()
        };
        p.header.t_produced_ns = monotonic_ns();
        self.power.send(p).expect("power");
    }
}

/// Until the stage publishes and its drives are enabled.
pub fn stage_ready(h: &mut Harness) {
    let t0 = Instant::now();
    let up = h.run(Duration::from_secs(60), |_, _, _| Some(()));
    assert!(
        up.is_some(),
        "the stage did not come up: state {:?}, code {:#x}",
        h.state,
        h.code
    );
    eprintln!("stage start to the first JointState: {:?}", t0.elapsed());
    let enabled = h.run(Duration::from_secs(5), |s, _, _| {
        (s.flags & JointState::ENABLED != 0).then_some(())
    });
    assert!(
        enabled.is_some(),
        "not enabled: {:x?}",
        &h.last.statusword[..JOINTS]
    );
}
