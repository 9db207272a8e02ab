//! Where frames come from: the [`CanSource`] trait and its backends.
//!
//! - [`SocketCanSource`]: a Linux SocketCAN interface (on target).
//! - [`CandumpReplay`]: a recorded `candump -L` log, optionally paced by its timestamps.
//!
//! The simulator's bus (over iceoryx2) implements the same trait in the stage binary.

use std::os::fd::RawFd;
use std::time::Duration;

use crate::frame::RawFrame;

mod replay;
mod socket;

pub use replay::{CandumpReplay, Pacing, ReplayOptions};
pub use socket::SocketCanSource;

/// A source of CAN frames.
pub trait CanSource {
    /// Waits at most `timeout` for the next frame: `Ok(None)` when none came in time.
    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, SourceError>;

    /// A file descriptor that becomes readable when a frame is waiting, for event-driven
    /// waiting (e.g. attached to an iceoryx2 WaitSet); `None` if the source has none.
    fn as_raw_fd(&self) -> Option<RawFd> {
        None
    }
}

/// A source failed.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The SocketCAN interface could not be opened.
    #[error(
        "cannot open SocketCAN interface `{interface}`: {source} (needs a kernel with AF_CAN \
         (can, can-raw modules) and the interface up, e.g. `ip link set {interface} up type can \
         bitrate 1000000`)"
    )]
    Open {
        /// Interface name.
        interface: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// Reading or waiting on the interface failed.
    #[error("SocketCAN interface `{interface}`: {source}")]
    Io {
        /// Interface name.
        interface: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// A log file could not be read.
    #[error("{file}: cannot read candump log: {source}")]
    LogRead {
        /// The file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A log line is not a `candump -L` record.
    #[error("{file}:{line}: not a candump -L record: {reason}")]
    LogParse {
        /// The file.
        file: String,
        /// 1-based line number.
        line: usize,
        /// The parser's reason.
        reason: String,
    },
    /// A replayed log has no more frames.
    #[error("end of the replayed log")]
    EndOfLog,
}
