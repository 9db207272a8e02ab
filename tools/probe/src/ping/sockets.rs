//! The Unix-socket side of the comparison and the message header both transports carry.

use super::*;

/// Reads exactly `buf.len()` bytes from a stream with a read timeout set, retrying on timeouts
/// until `deadline` or a stop request.
pub(super) fn read_full(
    s: &mut UnixStream,
    buf: &mut [u8],
    patience: Duration,
) -> anyhow::Result<bool> {
    let t0 = Instant::now();
    let mut got = 0;
    while got < buf.len() {
        match s.read(&mut buf[got..]) {
            Ok(0) => bail!("the peer closed the stream socket"),
            Ok(n) => got += n,
            Err(e) if not_yet(&e) => {
                if give_up(t0, patience) {
                    return Ok(false);
                }
            }
            Err(e) => return Err(e).context("reading the stream socket"),
        }
    }
    Ok(true)
}

/// Whether an I/O error only says "not yet" (a read timeout, a signal).
fn not_yet(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock
            | std::io::ErrorKind::TimedOut
            | std::io::ErrorKind::Interrupted
    )
}

/// Whether to stop waiting for the peer (a stop request, or `patience` is over).
fn give_up(t0: Instant, patience: Duration) -> bool {
    stop_requested() || t0.elapsed() >= patience
}

pub(super) fn recv_dgram(
    s: &UnixDatagram,
    buf: &mut [u8],
    patience: Duration,
) -> anyhow::Result<Option<usize>> {
    let t0 = Instant::now();
    loop {
        match s.recv(buf) {
            Ok(n) => return Ok(Some(n)),
            Err(e) if not_yet(&e) => {
                if give_up(t0, patience) {
                    return Ok(None);
                }
            }
            Err(e) => return Err(e).context("receiving on the datagram socket"),
        }
    }
}

pub(super) fn put_header(buf: &mut [u8], seq: u64, t: u64, len: u32, flags: u32) {
    buf[0..8].copy_from_slice(&seq.to_ne_bytes());
    buf[8..16].copy_from_slice(&t.to_ne_bytes());
    buf[16..20].copy_from_slice(&len.to_ne_bytes());
    buf[20..24].copy_from_slice(&flags.to_ne_bytes());
}

pub(super) fn header_of(buf: &[u8]) -> (u64, u32) {
    let seq = u64::from_ne_bytes(buf[0..8].try_into().expect("8 bytes"));
    let flags = u32::from_ne_bytes(buf[20..24].try_into().expect("4 bytes"));
    (seq, flags)
}

/// How long a side waits for its peer before giving up.
pub(super) const PATIENCE: Duration = Duration::from_secs(5);

pub(super) fn socketpair(kind: libc::c_int) -> anyhow::Result<(OwnedFd, OwnedFd)> {
    let mut fds = [0; 2];
    // SAFETY: valid array of two ints.
    let rc = unsafe {
        libc::socketpair(
            libc::AF_UNIX,
            kind | libc::SOCK_CLOEXEC,
            0,
            fds.as_mut_ptr(),
        )
    };
    if rc != 0 {
        return Err(std::io::Error::last_os_error()).context("socketpair");
    }
    // SAFETY: fresh descriptors.
    Ok(unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) })
}

pub(super) fn dup_high(fd: &OwnedFd) -> anyhow::Result<OwnedFd> {
    // SAFETY: duplicating a descriptor we own; the result is checked.
    let n = unsafe { libc::fcntl(fd.as_raw_fd(), libc::F_DUPFD_CLOEXEC, 10) };
    if n < 0 {
        return Err(std::io::Error::last_os_error()).context("fcntl(F_DUPFD_CLOEXEC)");
    }
    // SAFETY: fresh descriptor.
    Ok(unsafe { OwnedFd::from_raw_fd(n) })
}
