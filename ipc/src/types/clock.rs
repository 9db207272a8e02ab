//! The lockstep clock: [`ClockTick`] (the cycle master's phases of a cycle) and [`ClockAck`]
//! (a participant's part of a cycle done).
//!
//! In lockstep ([`crate::time::ClockMode::Lockstep`]) the ethercat stage is the cycle master:
//! it issues tick k+1 only when every participant has acknowledged cycle k, in three phases:
//!
//! ```text
//! tick k: command k-1 -> bus exchange (the sim steps one period: process data in, CAN frames)
//!   ClockTick{k, BUS}  -> bus readers (tactile) take the frames of k   -> ClockAck{k, BUS}
//!   JointState k + cycle event -> filter, planner step cycle k          -> ClockAck{k, CYCLE}
//!   ClockTick{k, DONE} -> observers (recorder, experiment) see all of k,
//!                         send what is due (a goal)                     -> ClockAck{k, DONE}
//! tick k+1 ...
//! ```
//!
//! Every phase's wait is bounded (the launch file's `[clock] wait_ms`): a participant that does
//! not acknowledge in time is a fault of that participant, named in the master's log and
//! counted, and the cycle goes on. In real time neither type is sent.

use super::*;
use crate::contract::contract;
use iceoryx2::prelude::ZeroCopySend;

contract! {
    /// A phase of a lockstep cycle, from the cycle master (`clock/tick`, with its event).
    pub struct ClockTick as "touchplan.ClockTick.v1" {
        /// `cycle` = k, `t_cycle_ns` = the virtual time of tick k.
        pub header: Header,
        /// [`ClockTick::BUS`] or [`ClockTick::DONE`].
        pub phase: u32,
        /// The cycle's period (ns of virtual time): tick k+n is `n * period_ns` later.
        pub period_ns: u32,
    }
}

contract! {
    /// A participant's part of a lockstep cycle is done (`clock/ack`, with its event).
    pub struct ClockAck as "touchplan.ClockAck.v1" {
        /// `cycle` = the cycle acknowledged.
        pub header: Header,
        /// The phase acknowledged ([`ClockTick::BUS`], [`ClockTick::CYCLE`], [`ClockTick::DONE`]),
        /// or [`ClockTick::LEAVE`]: an observer done with the cycle and leaving.
        pub phase: u32,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: u32,
        /// The participant (a stage's name from the launch file, or an observer's), UTF-8,
        /// zero padded.
        #[json(text)]
        pub name: [u8; STAGE_NAME_LEN],
        /// An observer's next cycle to see (its done phase): the master does not wait for it
        /// before (0: the next cycle). An observer that acts at a few virtual times only (an
        /// experiment's goal sender) holds the clock at those cycles only.
        pub resume_cycle: u64,
    }
}

impl ClockTick {
    /// The bus exchange of the cycle is done: its process data and CAN frames are out.
    pub const BUS: u32 = 1;
    /// The joint state of the cycle is published (its stages acknowledge this phase; no tick is
    /// sent for it: the joint state and the cycle event are the tick).
    pub const CYCLE: u32 = 2;
    /// Every stage's output of the cycle is out: observers look and act.
    pub const DONE: u32 = 3;
    /// (An acknowledgement only.) The observer leaves after the cycle acknowledged: the master
    /// waits for it no more (the end of a recording).
    pub const LEAVE: u32 = 4;

    /// The phase's name (`bus`, `cycle`, `done`).
    pub fn phase_name(phase: u32) -> &'static str {
        match phase {
            Self::BUS => "bus",
            Self::CYCLE => "cycle",
            Self::DONE => "done",
            Self::LEAVE => "leave",
            _ => "unknown",
        }
    }
}

impl ClockAck {
    /// An acknowledgement of `phase` of `cycle` by `name` (`resume_cycle` 0).
    pub fn new(cycle: u64, phase: u32, name: &str) -> Self {
        let mut a = Self {
            phase,
            ..Self::default()
        };
        a.header.cycle = cycle;
        write_name(&mut a.name, name);
        a
    }

    /// The participant's name.
    pub fn participant(&self) -> &str {
        read_name(&self.name)
    }
}
