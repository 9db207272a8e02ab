//! systemd's notification protocol (`sd_notify`), without libsystemd.
//!
//! Under a unit with `Type=notify` systemd sets `NOTIFY_SOCKET`; the supervisor sends `READY=1`
//! when every stage is Running and the relay energized, `WATCHDOG=1` from its watch (at half of
//! `WATCHDOG_USEC`, so a hung supervisor is killed by systemd: `WatchdogSec=`), `STATUS=...` on
//! changes and `STOPPING=1` at the end. Without `NOTIFY_SOCKET` every call does nothing.

use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

/// A connection to systemd's notification socket (or nothing).
pub struct Notifier {
    socket: Option<(UnixDatagram, std::os::unix::net::SocketAddr)>,
    watchdog: Option<Duration>,
    last_watchdog: Option<Instant>,
}

impl Notifier {
    /// From `NOTIFY_SOCKET` (a path, or `@name` for the abstract namespace) and `WATCHDOG_USEC`
    /// (honoured only when `WATCHDOG_PID` is unset or ours).
    pub fn from_env() -> Self {
        let socket = std::env::var_os("NOTIFY_SOCKET").and_then(|p| {
            let p = p.to_string_lossy().into_owned();
            let addr = if let Some(name) = p.strip_prefix('@') {
                use std::os::linux::net::SocketAddrExt;
                std::os::unix::net::SocketAddr::from_abstract_name(name.as_bytes()).ok()?
            } else {
                std::os::unix::net::SocketAddr::from_pathname(&p).ok()?
            };
            Some((UnixDatagram::unbound().ok()?, addr))
        });
        let ours = std::env::var("WATCHDOG_PID")
            .ok()
            .is_none_or(|p| p.parse::<u32>().ok() == Some(std::process::id()));
        let watchdog = std::env::var("WATCHDOG_USEC")
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            .filter(|&us| us > 0 && ours)
            .map(|us| Duration::from_micros(us / 2));
        Self {
            socket,
            watchdog,
            last_watchdog: None,
        }
    }

    /// Whether systemd listens.
    pub fn is_active(&self) -> bool {
        self.socket.is_some()
    }

    /// Sends one message (`KEY=value` lines).
    pub fn send(&self, message: &str) {
        if let Some((sock, addr)) = &self.socket {
            let _ = sock.send_to_addr(message.as_bytes(), addr);
        }
    }

    /// `READY=1` with a status line.
    pub fn ready(&self, status: &str) {
        self.send(&format!("READY=1\nSTATUS={status}"));
    }

    /// `STOPPING=1` with a status line.
    pub fn stopping(&self, status: &str) {
        self.send(&format!("STOPPING=1\nSTATUS={status}"));
    }

    /// `WATCHDOG=1`, at most every half watchdog period; call it from every healthy watch tick.
    pub fn watchdog(&mut self) {
        let Some(period) = self.watchdog else {
            return;
        };
        let now = Instant::now();
        if self
            .last_watchdog
            .is_none_or(|t| now.duration_since(t) >= period)
        {
            self.send("WATCHDOG=1");
            self.last_watchdog = Some(now);
        }
    }
}
