//! [`Pipeline`]: `touchplan up` of a launch file in a [`Sandbox`], waited for until every stage
//! runs, with an [`Invariants`] checker that watches every joint state, the simulator's drive
//! guard, the relay and the heartbeats from the first Running to the end. [`Pipeline::stop`]
//! stops it with `touchplan stop` and asserts what must hold after every run: the invariants,
//! no process left, no file left.

use crate::Sandbox;
use std::collections::{BTreeMap, BTreeSet};
use std::ffi::OsStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use touchplan_ipc::*;
use touchplan_runtime::create_node;
use touchplan_runtime::testing::wait_for_running;

/// The stages of `config/launch/sim.toml`.
pub const STAGES: [&str; 5] = ["sim", "ethercat", "tactile", "filter", "planner"];

/// What the [`Invariants`] checker saw. The invariants of the fault-injection issue:
/// no non-finite value and no velocity beyond a joint's limit reaches a drive
/// ([`DriveGuard`] counts, from the simulator, which sees every exchange), no joint command
/// older than its deadline is applied (`cmd_cycle` of every joint state is 0 or the previous
/// cycle), every joint state is finite.
#[derive(Debug, Clone, Default)]
pub struct InvariantReport {
    /// Joint states seen.
    pub joint_states: u64,
    /// Joint states not seen (gaps in the sequence numbers: the checker was late).
    pub joint_states_missed: u64,
    /// Joint states with a non-finite position or velocity.
    pub non_finite: u64,
    /// Joint states that applied a command of an older cycle than the previous one.
    pub stale_applied: u64,
    /// Joint states flagged HOLDING, CLAMPED, INPUTS_STALE, FAULT.
    pub holding: u64,
    /// See `holding`.
    pub clamped: u64,
    /// See `holding`.
    pub inputs_stale: u64,
    /// See `holding`.
    pub fault: u64,
    /// The highest deadline-miss count reported.
    pub deadline_misses: u64,
    /// The newest drive guard of the simulator.
    pub guard: Option<DriveGuard>,
    /// Every pid seen per stage (heartbeats of Running or Degraded instances).
    pub pids: BTreeMap<String, BTreeSet<u32>>,
    /// Relay changes: (CLOCK_MONOTONIC ns, energized, reason).
    pub relay: Vec<(u64, bool, u32)>,
    /// The first Fault heartbeat of every instance that reported one: (stage, pid, ns).
    pub faults: Vec<(String, u32, u64)>,
    /// The first violation, described.
    pub first_violation: Option<String>,
}

impl InvariantReport {
    /// Violations of the invariants (guard counts included).
    pub fn violations(&self) -> u64 {
        self.non_finite + self.stale_applied + self.guard.map_or(0, |g| g.violations())
    }

    /// Panics with the first violation when there is any.
    pub fn assert_clean(&self) {
        assert_eq!(
            self.violations(),
            0,
            "invariant violated: {:?}\n{self:#?}",
            self.first_violation
        );
        assert!(
            self.guard.is_some(),
            "the simulator's drive guard was never seen"
        );
    }

    /// The relay's newest state change after `t_ns` to `energized`, if any.
    pub fn relay_change_after(&self, t_ns: u64, energized: bool) -> Option<(u64, u32)> {
        self.relay
            .iter()
            .find(|(t, e, _)| *t >= t_ns && *e == energized)
            .map(|(t, _, r)| (*t, *r))
    }

    /// One line for a test's output.
    pub fn summary(&self) -> String {
        let g = self.guard.unwrap_or_default();
        format!(
            "invariants: {} joint states ({} unseen), {} non-finite, {} stale commands applied, \
             drive guard: {} exchanges, {} lost, {} over velocity, {} outside range, {} jumps; \
             flags: {} holding, {} clamped, {} inputs stale, {} fault",
            self.joint_states,
            self.joint_states_missed,
            self.non_finite,
            self.stale_applied,
            g.exchanges,
            g.lost,
            g.over_velocity,
            g.outside_range,
            g.position_jumps,
            self.holding,
            self.clamped,
            self.inputs_stale,
            self.fault
        )
    }
}

/// A thread with a node of its own that checks every joint state and keeps the newest drive
/// guard, relay changes and stage pids, until it is dropped.
pub struct Invariants {
    report: Arc<Mutex<InvariantReport>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Invariants {
    /// Starts checking in the sandbox's namespace.
    pub fn start(settings: &IoxSettings, ns: &Namespace) -> Self {
        let report = Arc::new(Mutex::new(InvariantReport::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = {
            let (report, stop, settings, ns) =
                (report.clone(), stop.clone(), settings.clone(), ns.clone());
            std::thread::spawn(move || {
                let node = create_node("invariants", &settings).expect("checker node");
                let js = topics::JOINT_STATE.subscriber(&node, &ns, 16).expect("js");
                let guard = topics::DRIVE_GUARD.subscriber(&node, &ns, 16).expect("g");
                let relay = topics::RELAY_STATE.subscriber(&node, &ns, 16).expect("r");
                let hb = topics::HEARTBEAT.subscriber(&node, &ns, 256).expect("hb");
                let _ = ready_tx.send(());
                let mut last_seq = None::<u64>;
                let mut last_relay = None::<bool>;
                loop {
                    let stopping = stop.load(Ordering::Relaxed);
                    let mut r = report.lock().expect("report");
                    let r = &mut *r;
                    js.for_each(|s| check_joint_state(r, &mut last_seq, s))
                        .expect("rx js");
                    guard.for_each(|g| r.guard = Some(*g)).expect("rx guard");
                    relay
                        .for_each(|s| {
                            let e = s.energized != 0;
                            if last_relay != Some(e) {
                                r.relay.push((s.header.t_produced_ns, e, s.reason));
                                last_relay = Some(e);
                            }
                        })
                        .expect("rx relay");
                    hb.for_each(|b| {
                        if StageState::from_code(b.state) == Some(StageState::Fault)
                            && !r.faults.iter().any(|f| f.1 == b.pid)
                        {
                            r.faults.push((
                                b.stage_name().to_string(),
                                b.pid,
                                b.header.t_produced_ns,
                            ));
                        }
                        if matches!(
                            StageState::from_code(b.state),
                            Some(StageState::Running | StageState::Degraded)
                        ) {
                            r.pids
                                .entry(b.stage_name().to_string())
                                .or_default()
                                .insert(b.pid);
                        }
                    })
                    .expect("rx hb");
                    if stopping {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(2));
                }
            })
        };
        ready_rx
            .recv_timeout(Duration::from_secs(30))
            .expect("the invariant checker did not start");
        Self {
            report,
            stop,
            thread: Some(thread),
        }
    }

    /// What was seen so far.
    pub fn report(&self) -> InvariantReport {
        self.report.lock().expect("report").clone()
    }

    /// Stops the thread (after one last look) and returns the report.
    pub fn finish(mut self) -> InvariantReport {
        self.stop_thread();
        self.report()
    }

    fn stop_thread(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            panic!("the invariant checker panicked");
        }
    }
}

impl Drop for Invariants {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn check_joint_state(r: &mut InvariantReport, last_seq: &mut Option<u64>, s: &JointState) {
    r.joint_states += 1;
    if let Some(l) = *last_seq
        && s.header.seq > l + 1
    {
        r.joint_states_missed += s.header.seq - l - 1;
    }
    *last_seq = Some(s.header.seq);
    let n = (s.count as usize).min(MAX_JOINTS);
    let mut violation = None;
    if !s.position[..n]
        .iter()
        .chain(&s.velocity[..n])
        .all(|x| x.is_finite())
    {
        r.non_finite += 1;
        violation = Some(format!(
            "non-finite joint state in cycle {}",
            s.header.cycle
        ));
    }
    if s.cmd_cycle != 0 && s.cmd_cycle + 1 != s.header.cycle {
        r.stale_applied += 1;
        violation = Some(format!(
            "cycle {} applied the command of cycle {}",
            s.header.cycle, s.cmd_cycle
        ));
    }
    for (flag, count) in [
        (JointState::HOLDING, &mut r.holding),
        (JointState::CLAMPED, &mut r.clamped),
        (JointState::INPUTS_STALE, &mut r.inputs_stale),
        (JointState::FAULT, &mut r.fault),
    ] {
        if s.flags & flag != 0 {
            *count += 1;
        }
    }
    r.deadline_misses = r.deadline_misses.max(s.deadline_misses);
    if r.first_violation.is_none() {
        r.first_violation = violation;
    }
}

/// A running pipeline (see the module docs).
pub struct Pipeline {
    /// The sandbox; the supervisor is its child `"supervisor"`.
    pub sb: Sandbox,
    /// A node of the test.
    pub node: IoxNode,
    /// The newest Running heartbeat of every stage after [`Pipeline::wait_running`].
    pub running: std::collections::HashMap<String, Heartbeat>,
    checker: Option<Invariants>,
}

impl Pipeline {
    /// `touchplan up config/launch/sim.toml` in a new sandbox.
    pub fn up(tag: &str) -> Self {
        Self::launch(Sandbox::new(tag), "config/launch/sim.toml", &STAGES)
    }

    /// `touchplan up <launch>` in `sb`, waited for until every one of `stages` runs (at most
    /// 120 s: the first test may build the binaries).
    pub fn launch(sb: Sandbox, launch: impl AsRef<OsStr>, stages: &[&str]) -> Self {
        Self::launch_with(sb, launch, stages, |_| {})
    }

    /// [`Pipeline::launch`] with `amend` applied to the `touchplan up` command first (an
    /// environment variable, a PATH).
    pub fn launch_with(
        mut sb: Sandbox,
        launch: impl AsRef<OsStr>,
        stages: &[&str],
        amend: impl FnOnce(&mut std::process::Command),
    ) -> Self {
        let checker = Invariants::start(&sb.settings, &sb.namespace);
        let mut up = sb.command("touchplan");
        up.arg("up").arg(launch);
        amend(&mut up);
        sb.spawn("supervisor", up);
        let node = sb.node("test");
        let running = wait_for_running(&node, &sb.namespace, stages, Duration::from_secs(120))
            .expect("the pipeline did not reach Running");
        Self {
            sb,
            node,
            running,
            checker: Some(checker),
        }
    }

    /// The pid of a stage's instance (as of the last wait).
    pub fn pid(&self, stage: &str) -> u32 {
        self.running
            .get(stage)
            .unwrap_or_else(|| panic!("{stage} is not running"))
            .pid
    }

    /// Waits until every one of `stages` runs again.
    pub fn wait_running(&mut self, stages: &[&str], timeout: Duration) {
        self.running = wait_for_running(&self.node, &self.sb.namespace, stages, timeout)
            .expect("the pipeline did not return to Running");
    }

    /// A publisher of SimControl commands.
    pub fn sim_control(&self) -> Publisher<SimControl> {
        topics::SIM_CONTROL
            .publisher(&self.node, &self.sb.namespace)
            .expect("sim control")
    }

    /// Sends one SimControl command.
    pub fn control(&self, publisher: &mut Publisher<SimControl>, op: u32, target: u32, v: &[f64]) {
        let mut c = SimControl {
            op,
            target,
            ..Default::default()
        };
        c.value[..v.len()].copy_from_slice(v);
        publisher.send(c).expect("send sim control");
    }

    /// The invariants so far.
    pub fn invariants(&self) -> InvariantReport {
        self.checker.as_ref().expect("checker").report()
    }

    /// Waits until the relay is `energized` (as seen by the checker) after `t_ns`.
    pub fn wait_relay(
        &self,
        after_ns: u64,
        energized: bool,
        timeout: Duration,
    ) -> Option<(u64, u32)> {
        crate::until(timeout, || {
            self.invariants().relay_change_after(after_ns, energized)
        })
    }

    /// `touchplan stop`; then asserts: it answered, the supervisor exited 0, no stage process
    /// seen during the run is left, no shared-memory file is left, and the invariants held.
    /// Returns the invariant report.
    pub fn stop(self) -> InvariantReport {
        self.stop_with(true)
    }

    /// [`Pipeline::stop`] with `clean_exit = false` for a run whose supervisor is expected to
    /// exit non-zero (it gave up or cut power).
    pub fn stop_with(mut self, clean_exit: bool) -> InvariantReport {
        let report = self.checker.take().expect("checker").finish();
        let out = self
            .sb
            .command("touchplan")
            .arg("stop")
            .output()
            .expect("touchplan stop");
        let st = self.sb.terminate("supervisor", Duration::from_secs(20));
        if clean_exit {
            assert!(
                out.status.success(),
                "touchplan stop failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            let st = st.expect("the supervisor did not stop");
            assert!(st.success(), "supervisor: {st}");
        }
        for (stage, pids) in &report.pids {
            for pid in pids {
                let gone = crate::until(Duration::from_secs(5), || (!alive(*pid)).then_some(()));
                assert!(gone.is_some(), "{stage} (pid {pid}) is left after stop");
            }
        }
        let Pipeline { sb, node, .. } = self;
        drop(node);
        let left = sb.leftovers();
        assert!(left.is_empty(), "left behind: {left:#?}");
        report.assert_clean();
        report
    }
}

/// Whether a process exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the ")" that ends the command name.
        Ok(s) => s
            .rsplit_once(')')
            .is_some_and(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X'])),
        Err(_) => false,
    }
}
