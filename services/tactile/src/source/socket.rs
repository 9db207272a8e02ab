//! [`SocketCanSource`]: frames from a Linux SocketCAN interface.

use std::io::ErrorKind;
use std::os::fd::{AsFd, AsRawFd, RawFd};
use std::time::Duration;

use nix::poll::{PollFd, PollFlags, ppoll};
use nix::sys::time::TimeSpec;
use socketcan::{CanSocket, Socket, SocketOptions};

use super::{CanSource, SourceError};
use crate::frame::RawFrame;

/// A classic-CAN raw socket on one interface, nonblocking, error frames enabled (they are
/// counted by the decoder as `error_frame`).
///
/// `recv` reads without blocking and otherwise waits with `ppoll` (nanosecond timeout), so
/// it never allocates. The socket's fd can be attached to a WaitSet via
/// [`CanSource::as_raw_fd`].
///
/// ```
/// use touchplan_tactile::source::SocketCanSource;
/// // On a machine without that interface (or without AF_CAN) opening fails with a clear error.
/// if let Err(e) = SocketCanSource::open("nosuchcan0") {
///     assert!(e.to_string().contains("nosuchcan0"));
/// }
/// ```
#[derive(Debug)]
pub struct SocketCanSource {
    socket: CanSocket,
    interface: String,
}

impl SocketCanSource {
    /// Opens `interface` (e.g. `can0`).
    pub fn open(interface: &str) -> Result<Self, SourceError> {
        let open_err = |source| SourceError::Open {
            interface: interface.to_owned(),
            source,
        };
        let socket = CanSocket::open(interface).map_err(open_err)?;
        socket.set_nonblocking(true).map_err(open_err)?;
        socket.set_error_filter_accept_all().map_err(open_err)?;
        Ok(Self {
            socket,
            interface: interface.to_owned(),
        })
    }

    /// The interface name.
    pub fn interface(&self) -> &str {
        &self.interface
    }

    fn io_err(&self, source: std::io::Error) -> SourceError {
        SourceError::Io {
            interface: self.interface.clone(),
            source,
        }
    }
}

impl CanSource for SocketCanSource {
    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, SourceError> {
        let mut waited = false;
        loop {
            match self.socket.read_frame() {
                Ok(frame) => return Ok(Some(RawFrame::from_can_frame(&frame))),
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    if waited {
                        return Ok(None);
                    }
                }
                Err(e) => return Err(self.io_err(e)),
            }
            let mut fds = [PollFd::new(self.socket.as_fd(), PollFlags::POLLIN)];
            match ppoll(&mut fds, Some(TimeSpec::from(timeout)), None) {
                Ok(0) => return Ok(None),
                Ok(_) => waited = true,
                Err(nix::errno::Errno::EINTR) => return Ok(None),
                Err(e) => return Err(self.io_err(e.into())),
            }
        }
    }

    fn as_raw_fd(&self) -> Option<RawFd> {
        Some(self.socket.as_raw_fd())
    }
}
