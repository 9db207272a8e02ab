//! The sim backend: the process data exchanged with `touchplan-sim` over iceoryx2.
//!
//! # Protocol (the simulator implements the other side)
//!
//! Per cycle k, the ethercat stage (the only clock):
//!
//! 1. publishes one [`ProcessDataOut`] on `topics::PROCESS_DATA_OUT` with `header.cycle = k`,
//!    `header.t_cycle_ns` = the tick of cycle k, `count` = number of drives, `drives[i]` = the
//!    outputs of the drive at bus position i (CiA 402 objects, counts, scaled as the drive table
//!    `config/ethercat/drives.toml` says), then notifies `topics::PROCESS_DATA_OUT_EVENT`;
//! 2. waits at most `sim.answer_timeout_us` (default 500 us) for the answer.
//!
//! The simulator answers **every** `ProcessDataOut` with exactly one [`ProcessDataIn`] on
//! `topics::PROCESS_DATA_IN`, then notifies `topics::PROCESS_DATA_IN_EVENT`, with:
//!
//! - `header.cycle` = the request's `header.cycle`; `header.t_cycle_ns` = the request's;
//! - `count` = the request's `count`;
//! - `working_counter = 3 * count` (as an EtherCAT LRW over `count` read-write SubDevices
//!   would count it; a drive the simulator "unplugs" makes it smaller);
//! - `flags`: [`ProcessDataIn::POWERED`] while its power relay is energized;
//! - `drives[i]`: statusword, mode display, position/velocity actual (counts) of drive i
//!   after the simulation step the request triggered (one exchange = one physics step).
//!
//! An answer that does not come within the timeout, has another cycle, another count or a
//! working counter other than `3 * count` is a bad working counter: a missed cycle (counted,
//! the last good inputs are kept, `JointState` carries `INPUTS_STALE`). Answers that arrive
//! late (for an older cycle) are discarded at the next exchange.
//!
//! The wait uses a dedicated zero-allocation [`Waiter`] (without signals: a SIGTERM that
//! arrives meanwhile is seen at the stage's next wait).

use super::{Backend, BackendError, ExchangeStatus, expected_working_counter, working_counter_ok};
use touchplan_drive::{AxisInputs, AxisOutputs};
use touchplan_ipc::iceoryx2::port::listener::Listener;
use touchplan_ipc::iceoryx2::port::notifier::Notifier;
use touchplan_ipc::{
    DriveOutputs, IoxNode, MAX_JOINTS, Namespace, ProcessDataIn, ProcessDataOut, Publisher,
    Service, Subscriber, monotonic_ns, topics,
};
use touchplan_runtime::{Token, Waiter, Wake};

/// Counters of the sim backend.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimCounters {
    /// Exchanges answered in time and well.
    pub good: u64,
    /// Exchanges without an answer in time.
    pub timeouts: u64,
    /// Answers with a wrong working counter or count.
    pub bad_answers: u64,
    /// Answers for an older cycle, discarded.
    pub late_answers: u64,
}

/// The sim backend (see the module docs for the protocol).
pub struct SimBackend {
    publisher: Publisher<ProcessDataOut>,
    notifier: Notifier<Service>,
    subscriber: Subscriber<ProcessDataIn>,
    listener: Listener<Service>,
    waiter: Waiter,
    token: Token,
    timeout_ns: u64,
    powered: bool,
    counters: SimCounters,
}

fn event_err(what: &'static str, e: impl std::fmt::Debug) -> BackendError {
    BackendError::Event {
        what,
        reason: format!("{e:?}"),
    }
}

impl SimBackend {
    /// Opens the four services under `ns`; answers are awaited at most `timeout_us`.
    pub fn new(node: &IoxNode, ns: &Namespace, timeout_us: u64) -> Result<Self, BackendError> {
        let publisher = topics::PROCESS_DATA_OUT.publisher(node, ns)?;
        let notifier = topics::PROCESS_DATA_OUT_EVENT.notifier(node, ns)?;
        let subscriber = topics::PROCESS_DATA_IN.subscriber(node, ns, 2)?;
        let listener = topics::PROCESS_DATA_IN_EVENT.listener(node, ns)?;
        let mut waiter = Waiter::without_signals()?;
        // the wait for the answer is within the cycle: the stage's spin (rt.spin_us) applies
        waiter.set_spin_ns(touchplan_runtime::waiter::spin_from_env());
        let token = waiter.attach(&listener)?;
        Ok(Self {
            publisher,
            notifier,
            subscriber,
            listener,
            waiter,
            token,
            timeout_ns: timeout_us.saturating_mul(1000),
            powered: false,
            counters: SimCounters::default(),
        })
    }

    /// The counters.
    pub fn counters(&self) -> &SimCounters {
        &self.counters
    }

    fn drain_events(&self) -> Result<(), BackendError> {
        self.listener
            .try_wait(|_| {})
            .map_err(|e| event_err("PROCESS_DATA_IN_EVENT try_wait", e))?;
        Ok(())
    }
}

impl Backend for SimBackend {
    fn name(&self) -> &'static str {
        "sim"
    }

    /// The spin of the answer wait, when one is set (`rt.spin_us`).
    fn report(&self) -> Option<String> {
        let spin = self.waiter.spin_ns();
        (spin > 0).then(|| {
            let c = self.waiter.spin_counters();
            format!(
                "answer wait: spin {} us, {} answers caught spinning, {} waits blocked after it, {} ms spun",
                spin / 1_000,
                c.caught,
                c.blocked,
                c.spun_ns / 1_000_000
            )
        })
    }

    fn exchange(
        &mut self,
        cycle: u64,
        t_cycle_ns: u64,
        outputs: &[AxisOutputs],
        inputs: &mut [AxisInputs],
    ) -> Result<ExchangeStatus, BackendError> {
        let n = outputs.len().min(MAX_JOINTS).min(inputs.len());
        // Old answers (late for their cycle) and their events go first.
        while let Some(old) = self.subscriber.next()? {
            let _ = old;
            self.counters.late_answers += 1;
        }
        self.drain_events()?;

        let mut out = ProcessDataOut::default();
        out.header.cycle = cycle;
        out.header.t_cycle_ns = t_cycle_ns;
        out.count = n as u32;
        for (d, o) in out.drives[..n].iter_mut().zip(&outputs[..n]) {
            *d = DriveOutputs::from(*o);
        }
        self.publisher.send(out)?;
        self.notifier
            .notify()
            .map_err(|e| event_err("PROCESS_DATA_OUT_EVENT notify", e))?;

        let deadline = monotonic_ns() + self.timeout_ns;
        let mut answer: Option<ProcessDataIn> = None;
        loop {
            while let Some(a) = self.subscriber.next()? {
                if a.header.cycle == cycle {
                    answer = Some(a);
                } else {
                    self.counters.late_answers += 1;
                }
            }
            if answer.is_some() || monotonic_ns() >= deadline {
                break;
            }
            match self.waiter.wait(Some(deadline))? {
                Wake::Ready(r) if r.contains(self.token) => self.drain_events()?,
                Wake::Deadline => {
                    // one last look: the answer may have raced the deadline
                    while let Some(a) = self.subscriber.next()? {
                        if a.header.cycle == cycle {
                            answer = Some(a);
                        } else {
                            self.counters.late_answers += 1;
                        }
                    }
                    break;
                }
                _ => {}
            }
        }
        let Some(a) = answer else {
            self.counters.timeouts += 1;
            return Ok(ExchangeStatus {
                working_counter_ok: false,
                powered: self.powered,
            });
        };
        self.powered = a.flags & ProcessDataIn::POWERED != 0;
        let ok = a.count as usize == n
            && working_counter_ok(expected_working_counter(n), a.working_counter);
        if ok {
            for (i, d) in inputs[..n].iter_mut().zip(&a.drives[..n]) {
                *i = AxisInputs::from(*d);
            }
            self.counters.good += 1;
        } else {
            self.counters.bad_answers += 1;
        }
        Ok(ExchangeStatus {
            working_counter_ok: ok,
            powered: self.powered,
        })
    }
}
