//! Termination signals as data: SIGTERM, SIGINT and SIGHUP are blocked at start and read from a
//! `signalfd` by the [`crate::Waiter`].
//!
//! iceoryx2 installs its own SIGTERM handler only at a node's or WaitSet's first wait; before
//! that a SIGTERM kills the process and leaves a dead node behind. Blocking the signals first
//! thing closes that window: a signal that arrives during start-up waits in the kernel until the
//! stage's first wait, which then ends the stage cleanly. iceoryx2's own handling is switched off
//! (`SignalHandlingMode::Disabled`) in every node touchplan creates.
//!
//! Child processes inherit a blocked mask: whoever spawns processes must call
//! [`unblock_termination_signals`] in the child before `exec` (the supervisor does).

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};

fn termination_set() -> libc::sigset_t {
    // SAFETY: sigset manipulation on a local value.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGHUP);
        set
    }
}

/// Blocks SIGTERM, SIGINT and SIGHUP in the calling thread (call it first in `main`, before any
/// thread is spawned, so that every thread inherits the mask).
pub fn block_termination_signals() -> std::io::Result<()> {
    let set = termination_set();
    // SAFETY: valid set; null old-set pointer is allowed.
    let rc = unsafe { libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut()) };
    if rc != 0 {
        return Err(std::io::Error::from_raw_os_error(rc));
    }
    Ok(())
}

/// Unblocks them again, and SIGCHLD and SIGUSR1 (see [`child_exit_signalfd`],
/// [`promotion_signalfd`]), in a child before `exec`
/// (async-signal-safe).
pub fn unblock_termination_signals() -> std::io::Result<()> {
    let mut set = termination_set();
    // SAFETY: sigset manipulation on a local value.
    unsafe {
        libc::sigaddset(&mut set, libc::SIGCHLD);
        libc::sigaddset(&mut set, libc::SIGUSR1);
    }
    // SAFETY: valid set.
    let rc = unsafe { libc::pthread_sigmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut()) };
    if rc != 0 {
        return Err(std::io::Error::from_raw_os_error(rc));
    }
    Ok(())
}

/// A non-blocking signalfd for the termination signals.
pub fn termination_signalfd() -> std::io::Result<OwnedFd> {
    let set = termination_set();
    // SAFETY: valid set; -1 creates a new fd.
    let fd = unsafe { libc::signalfd(-1, &set, libc::SFD_NONBLOCK | libc::SFD_CLOEXEC) };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: fresh descriptor.
    Ok(unsafe { OwnedFd::from_raw_fd(fd) })
}

/// Reads one pending signal from a signalfd.
pub fn read_signal(fd: &OwnedFd) -> Option<i32> {
    // SAFETY: signalfd_siginfo is plain data; read fills it or fails.
    unsafe {
        let mut info: libc::signalfd_siginfo = std::mem::zeroed();
        let n = libc::read(
            fd.as_raw_fd(),
            (&mut info as *mut libc::signalfd_siginfo).cast(),
            std::mem::size_of::<libc::signalfd_siginfo>(),
        );
        (n == std::mem::size_of::<libc::signalfd_siginfo>() as isize)
            .then_some(info.ssi_signo as i32)
    }
}

/// Blocks SIGCHLD in the calling thread and returns a non-blocking signalfd for it: a process
/// that supervises children waits on it (in its [`crate::Waiter`]) and reaps at once instead of
/// polling. Call it before any thread is spawned (a thread with SIGCHLD unblocked would take the
/// signal and discard it). After a wake-up, drain it with [`read_signal`] and reap every child
/// with `waitpid(WNOHANG)`: several exits may have been merged into one signal.
pub fn child_exit_signalfd() -> std::io::Result<OwnedFd> {
    // SAFETY: sigset manipulation on a local value; valid set; -1 creates a new fd.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGCHLD);
        let rc = libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
        if rc != 0 {
            return Err(std::io::Error::from_raw_os_error(rc));
        }
        let fd = libc::signalfd(-1, &set, libc::SFD_NONBLOCK | libc::SFD_CLOEXEC);
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(OwnedFd::from_raw_fd(fd))
    }
}

/// Blocks SIGUSR1 (a standby stage's promotion, see [`crate::Stage::standby`]) in the calling
/// thread and returns a non-blocking signalfd for it.
pub fn promotion_signalfd() -> std::io::Result<OwnedFd> {
    // SAFETY: sigset manipulation on a local value; valid set; -1 creates a new fd.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGUSR1);
        let rc = libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut());
        if rc != 0 {
            return Err(std::io::Error::from_raw_os_error(rc));
        }
        let fd = libc::signalfd(-1, &set, libc::SFD_NONBLOCK | libc::SFD_CLOEXEC);
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(OwnedFd::from_raw_fd(fd))
    }
}
