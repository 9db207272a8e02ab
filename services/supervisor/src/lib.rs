//! # touchplan-supervisor: launch, watch, power
//!
//! The supervisor behind the `touchplan` command. This first version reads a launch file,
//! starts the stages in order (each in its own process group, with a parent-death signal so that
//! no stage outlives the supervisor), waits for each to report Ready in its heartbeat, then
//! energizes the power relay through the dead-man refresh (`power/command`), restarts a stage
//! that exits (at most `max_restarts`), and on SIGINT/SIGTERM cuts power and stops the stages in
//! reverse order (SIGTERM, then SIGKILL after a timeout).

pub mod launch;
pub mod policy;
