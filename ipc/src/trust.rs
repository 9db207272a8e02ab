//! Which process speaks for which stage: samples trusted from one producer only.
//!
//! Services with one writer (`max_publishers(1)`) refuse a second publisher while the first
//! lives, but in the gap of a restart anybody with access could take the slot, and services
//! with many writers (heartbeats) cannot tell a stage from an impostor that fills in its name
//! and pid. The supervisor knows which process it started for each stage: it publishes that on
//! `supervisor/roster` ([`Roster`]) before an instance can speak (before a promotion signal,
//! right after a spawn). A reader opens a [`Trust`], refreshes it once per cycle and reads the
//! topics whose [`Producer`] is a stage with the `*_trusted` methods of [`Subscriber`]: a sample
//! whose iceoryx2 node (iceoryx2's own sample header, not the payload) belongs to another
//! process is counted as forged and skipped; the first of an episode is logged.
//!
//! Without a roster (a stage run without the supervisor, a test of one stage) every sample is
//! taken: the single-writer QoS is then the only guard. A stage the roster does not list is
//! not supervised either; its samples are taken as well.
//!
//! ```no_run
//! use touchplan_ipc::{Namespace, topics, trust::Trust};
//! # fn run(node: touchplan_ipc::IoxNode) -> Result<(), Box<dyn std::error::Error>> {
//! let ns = Namespace::default();
//! let mut trust = Trust::open(&node, &ns)?;
//! let commands = topics::JOINT_COMMAND.subscriber(&node, &ns, 4)?;
//! // once per cycle:
//! trust.refresh()?;
//! if let Some(cmd) = commands.latest_trusted(&trust)? { /* from the planner's instance */ }
//! # Ok(()) }
//! ```

use crate::registry::topics;
use crate::services::{IoxNode, Namespace, PortError, Producer, ServiceError, Subscriber};
use crate::time::monotonic_ns;
use crate::types::Roster;
use std::cell::Cell;

/// A quiet gap this long ends an episode of forged samples (the next one is logged again).
const EPISODE_GAP_NS: u64 = 1_000_000_000;

/// The roster as a reader sees it, and the forged samples it refused.
pub struct Trust {
    roster: Subscriber<Roster>,
    current: Option<Roster>,
    forged: Cell<u64>,
    episode_forged: Cell<u64>,
    last_forged_ns: Cell<u64>,
}

impl Trust {
    /// Opens `supervisor/roster` (its newest sample arrives with the history).
    pub fn open(node: &IoxNode, ns: &Namespace) -> Result<Self, ServiceError> {
        Ok(Self {
            roster: topics::ROSTER.subscriber(node, ns, 4)?,
            current: None,
            forged: Cell::new(0),
            episode_forged: Cell::new(0),
            last_forged_ns: Cell::new(0),
        })
    }

    /// Takes the newest roster, if one came; returns whether it changed. Allocates nothing.
    pub fn refresh(&mut self) -> Result<bool, PortError> {
        match self.roster.latest()? {
            Some(r) => {
                let changed = self.current.is_none_or(|c| c != r);
                self.current = Some(r);
                Ok(changed)
            }
            None => Ok(false),
        }
    }

    /// The newest roster (None: no supervisor has published one).
    pub fn roster(&self) -> Option<&Roster> {
        self.current.as_ref()
    }

    /// Whether a sample of a topic with `producer`, published by process `pid`, is taken.
    pub fn admits(&self, producer: Producer, pid: u32) -> bool {
        let Producer::Stage(stage) = producer else {
            return true;
        };
        let Some(roster) = &self.current else {
            return true;
        };
        roster.get(stage).is_none_or(|e| e.speaks_for(pid))
    }

    /// Whether process `pid` is the current instance (or the standby) of `stage`, where the
    /// roster lists that stage.
    pub fn speaks_for(&self, stage: &str, pid: u32) -> bool {
        self.current
            .as_ref()
            .and_then(|r| r.get(stage))
            .is_none_or(|e| e.speaks_for(pid))
    }

    /// Samples refused as forged so far, over every trusted read.
    pub fn forged(&self) -> u64 {
        self.forged.get()
    }

    pub(crate) fn note_forged(&self, producer: Producer, pid: u32) {
        self.forged.set(self.forged.get() + 1);
        let now = monotonic_ns();
        let quiet = now.saturating_sub(self.last_forged_ns.get()) > EPISODE_GAP_NS;
        self.last_forged_ns.set(now);
        if quiet {
            let before = self.episode_forged.replace(0);
            let stage = match producer {
                Producer::Stage(s) => s,
                Producer::Any => "any",
            };
            // Once per episode (a flood of forged samples is one line, not one per sample).
            tracing::warn!(
                producer = stage,
                pid,
                previous_episode = before,
                total = self.forged.get(),
                "ignoring a sample from a process that does not speak for this stage (forged)"
            );
        }
        self.episode_forged.set(self.episode_forged.get() + 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::{RosterEntry, write_name};

    fn roster(entries: &[(&str, u32, u32)]) -> Roster {
        let mut r = Roster::default();
        for (dst, (name, pid, standby)) in r.entries.iter_mut().zip(entries) {
            let mut e = RosterEntry {
                pid: *pid,
                standby_pid: *standby,
                ..Default::default()
            };
            write_name(&mut e.name, name);
            *dst = e;
            r.count += 1;
        }
        r
    }

    #[test]
    fn the_roster_decides_who_speaks_for_a_stage() {
        let r = roster(&[("planner", 100, 101), ("ethercat", 200, 0)]);
        let planner = r.get("planner").expect("planner");
        assert!(planner.speaks_for(100) && planner.speaks_for(101));
        assert!(!planner.speaks_for(200) && !planner.speaks_for(0));
        let ethercat = r.get("ethercat").expect("ethercat");
        // No standby: pid 0 is nobody.
        assert!(ethercat.speaks_for(200) && !ethercat.speaks_for(0));
        assert!(r.get("tactile").is_none());
    }
}
