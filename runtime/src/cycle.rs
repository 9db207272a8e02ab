//! The cycle seam between a stage's logic and its processes: [`CycleStep`].
//!
//! A stage's per-cycle logic lives in its library as a type that implements [`CycleStep`]:
//! plain inputs in, plain outputs out, at a time given from outside ([`CycleTime`]). The stage
//! binary only wires ports to it (subscribers -> `Inputs`, `Outputs` -> publishers: the stage
//! library's `ports` module) and loops wait -> read -> step -> write. In-process runs (the
//! lockstep experiment, the band physics test) drive the very same implementations with
//! in-memory values instead of ports, so a test exercises the code that ships.
//!
//! The rules an implementation keeps, so that a whole pipeline can be stepped by one virtual
//! clock (in one process or across processes, issue 15):
//!
//! - **No clock inside.** `step` reads neither the wall clock nor [`touchplan_ipc::monotonic_ns`]; all
//!   it knows of time is `now`. Measurements of the host (compute time, wake-up latency) are the
//!   runner's: it takes them around the call and writes them into the outgoing sample (e.g.
//!   `PlannerStatus.compute_ns`), never into a value the logic depends on.
//! - **No iceoryx2 inside.** Inputs and outputs are the fixed-size contract types (or plain
//!   structs of them); "nothing to send this cycle" is an `Option` that is `None`.
//! - **Filled in place, nothing allocated.** `step` writes every field of `out` (an output not
//!   produced this cycle becomes `None`), so one `Outputs` value is reused every cycle.
//! - **No logging per cycle.** What deserves a log line (a state change, a refused goal) is an
//!   output; the runner logs it, rate-limited where it can repeat.
//!
//! Why this shape:
//!
//! - `now` is a parameter, not a clock the stage owns, so one driver can step a whole pipeline
//!   by one virtual clock (the lockstep experiment today; a deterministic lockstep mode across
//!   processes next) and a replay can feed recorded times.
//! - `Outputs` is written in place (`&mut`), not returned: the runner keeps one value for the
//!   life of the stage and a large output (the planner's) is not copied every cycle; `Option`
//!   fields say "nothing to send" without a separate flag.
//! - Associated `Inputs`/`Outputs` types, no generic message bus: each stage's ports module
//!   knows its own topics; the trait only fixes the seam and its rules.
//! - Events that are not cycles (a goal offered to the planner, a frame to the tactile stage)
//!   are either their own methods on the stage (`PlannerStage::offer`) or a step per event
//!   (the tactile stage steps per frame, then once without one): whatever the binary did
//!   between its cycles, an in-process runner can do at the same point of its schedule.
//! - What a stage does with the time matters for determinism: a stage whose logic compares
//!   sample times with `now` (the filter's staleness, the tactile stage's joint-state age) gives
//!   the same result for the same `now` and the same stamped inputs, and nothing else.
//!
//! Header stamping (`seq`, `t_produced_ns`) is a publisher's job ([`touchplan_ipc::Publisher::send`]);
//! an in-process runner that hands a message from one step to the next stamps it with
//! [`Stamp`], exactly as the publisher would, with the virtual time.
//!
//! ```
//! use touchplan_runtime::cycle::{CycleStep, CycleTime};
//!
//! /// Counts the cycles it saw and says the time of every tenth.
//! struct Every10(u64);
//! impl CycleStep for Every10 {
//!     type Inputs = ();
//!     type Outputs = Option<u64>;
//!     fn step(&mut self, now: CycleTime, _: &(), out: &mut Option<u64>) {
//!         self.0 += 1;
//!         *out = self.0.is_multiple_of(10).then_some(now.t_ns);
//!     }
//! }
//!
//! let mut s = Every10(0);
//! let mut out = None;
//! for k in 1..=10 {
//!     s.step(CycleTime::of_cycle(k, 1_000_000), &(), &mut out);
//! }
//! assert_eq!(out, Some(10_000_000));
//! ```

use touchplan_ipc::services::HasHeader;

/// The time of one step, given from outside: the cycle index k and its time (ns, the
/// CLOCK_MONOTONIC of the host in a process, a virtual clock in lockstep).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CycleTime {
    /// Cycle index k (the ethercat stage's cycle; for a stage not woken by a cycle, the cycle
    /// of the newest joint state it has, or 0).
    pub cycle: u64,
    /// Time of this step, ns.
    pub t_ns: u64,
}

impl CycleTime {
    /// Cycle `cycle` at `t_ns`.
    pub const fn new(cycle: u64, t_ns: u64) -> Self {
        Self { cycle, t_ns }
    }

    /// Cycle `k` of a clock with period `period_ns` started at 0: `t_ns = k * period_ns`.
    pub const fn of_cycle(k: u64, period_ns: u64) -> Self {
        Self {
            cycle: k,
            t_ns: k * period_ns,
        }
    }
}

/// One stage's per-cycle logic (see the module documentation for the rules).
pub trait CycleStep {
    /// What the stage reads in one cycle (the newest samples of its subscriptions).
    type Inputs;
    /// What it writes in one cycle (`Option`s for samples not sent every cycle).
    type Outputs;

    /// One cycle at `now`: reads `inputs`, writes every field of `out`. Allocates nothing and
    /// reads no clock.
    fn step(&mut self, now: CycleTime, inputs: &Self::Inputs, out: &mut Self::Outputs);
}

/// Stamps headers as a [`touchplan_ipc::Publisher`] does (`seq` from 0, `t_produced_ns` = the step's
/// time): for runners that pass messages between steps in memory.
#[derive(Clone, Copy, Debug, Default)]
pub struct Stamp {
    seq: u64,
}

impl Stamp {
    /// A fresh sequence (the first stamped message gets `seq` 0, as from a new publisher).
    pub const fn new() -> Self {
        Self { seq: 0 }
    }

    /// Stamps `msg` as sent at `now`.
    pub fn stamp<T: HasHeader>(&mut self, msg: &mut T, now: CycleTime) {
        let h = msg.header_mut();
        h.seq = self.seq;
        h.t_produced_ns = now.t_ns;
        self.seq += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use touchplan_ipc::JointState;

    #[test]
    fn stamps_like_a_new_publisher() {
        let mut s = Stamp::new();
        let mut a = JointState::default();
        let mut b = JointState::default();
        s.stamp(&mut a, CycleTime::new(7, 7_000_000));
        s.stamp(&mut b, CycleTime::new(8, 8_000_000));
        assert_eq!((a.header.seq, a.header.t_produced_ns), (0, 7_000_000));
        assert_eq!((b.header.seq, b.header.t_produced_ns), (1, 8_000_000));
        // the cycle fields are the producer's, not the stamp's
        assert_eq!(a.header.cycle, 0);
    }

    #[test]
    fn cycle_times() {
        assert_eq!(
            CycleTime::of_cycle(3, 1_000_000),
            CycleTime::new(3, 3_000_000)
        );
    }
}
