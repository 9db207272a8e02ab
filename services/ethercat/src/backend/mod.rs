//! The bus behind one trait: [`Backend::exchange`] sends one cycle's outputs and returns that
//! cycle's inputs.
//!
//! - [`sim::SimBackend`]: the process data over iceoryx2 with `touchplan-sim` (protocol in
//!   [`sim`]);
//! - [`ethercrab::EthercrabBackend`]: a real EtherCAT MainDevice on a raw socket.
//!
//! A bad or missing answer is not an error: it is an [`ExchangeStatus`] with
//! `working_counter_ok == false` (a missed cycle; the cycle keeps the last inputs). Errors are
//! for a broken backend (a port that cannot send, a bus that is gone).

pub mod ethercrab;
pub mod sim;

pub use crate::cycle::ExchangeStatus;
use touchplan_drive::{AxisInputs, AxisOutputs};

/// Errors of a backend.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// An iceoryx2 service could not be opened.
    #[error(transparent)]
    Service(#[from] touchplan_ipc::ServiceError),
    /// Sending or receiving failed.
    #[error(transparent)]
    Port(#[from] touchplan_ipc::PortError),
    /// Waiting for the answer failed.
    #[error(transparent)]
    Wait(#[from] touchplan_runtime::WaitError),
    /// An event could not be notified or read.
    #[error("event {what}: {reason}")]
    Event {
        /// What failed.
        what: &'static str,
        /// iceoryx2's error.
        reason: String,
    },
    /// The EtherCAT bus failed.
    #[error("EtherCAT: {0}")]
    Ethercat(String),
    /// The bus does not match the configuration.
    #[error("EtherCAT bus does not match the configuration: {0}")]
    Mismatch(String),
}

/// One bus exchange per cycle.
pub trait Backend {
    /// A short name for logs.
    fn name(&self) -> &'static str;

    /// Sends `outputs` (one per drive, bus order) for `cycle` (its tick at `t_cycle_ns`) and
    /// writes the drives' answer into `inputs` when it arrives in time. The inputs are only
    /// valid when the returned status has `working_counter_ok`. Allocates nothing.
    fn exchange(
        &mut self,
        cycle: u64,
        t_cycle_ns: u64,
        outputs: &[AxisOutputs],
        inputs: &mut [AxisInputs],
    ) -> Result<ExchangeStatus, BackendError>;

    /// Process data flows (false while the bus is started or re-initialised).
    fn bus_up(&self) -> bool {
        true
    }

    /// The correction of the stage's next tick (ns; negative = earlier), taken once: the
    /// phase lock to the distributed clock. 0 without DC.
    fn take_tick_correction_ns(&mut self) -> i64 {
        0
    }

    /// The backend's part of the heartbeat's error code ([`crate::errors`]), 0 when fine.
    fn error_code(&self) -> u32 {
        0
    }

    /// Its counters, for the log at the end.
    fn report(&self) -> Option<String> {
        None
    }
}

/// The working counter an exchange of `drives` read-write drives must return (EtherCAT LRW:
/// +1 per SubDevice read, +2 per SubDevice written).
pub fn expected_working_counter(drives: usize) -> u16 {
    (3 * drives).min(usize::from(u16::MAX)) as u16
}

/// Whether a received working counter is good (it must equal the expected one: less is a
/// SubDevice that did not process the frame, more a wrongly addressed one).
pub fn working_counter_ok(expected: u16, received: u16) -> bool {
    expected == received
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn working_counter_evaluation() {
        assert_eq!(expected_working_counter(9), 27);
        assert!(working_counter_ok(27, 27));
        assert!(!working_counter_ok(27, 26));
        assert!(!working_counter_ok(27, 28));
        assert!(!working_counter_ok(27, 0));
    }
}
