//! The emulator on a thread of the calling process, inside a test's network namespace:
//! control commands through a channel, statistics back as JSON.

use crate::bus::{Bus, ETHERTYPE};
use crate::device::DeviceSpec;
use crate::net::RawSocket;
use crate::netns::Netns;
use crate::runner::{self, Control, RunOptions};
use std::io::Write;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::Duration;

/// A running emulator thread; stopped (and joined) on drop.
pub struct EmuThread {
    control: Sender<Control>,
    stats: Receiver<String>,
    thread: Option<std::thread::JoinHandle<Result<(), String>>>,
}

struct Lines(Sender<String>, Vec<u8>);

impl Write for Lines {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.1.extend_from_slice(b);
        while let Some(i) = self.1.iter().position(|c| *c == b'\n') {
            let line: Vec<u8> = self.1.drain(..=i).collect();
            let _ = self
                .0
                .send(String::from_utf8_lossy(&line).trim().to_string());
        }
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl EmuThread {
    /// Starts the emulator of `specs` on `interface` inside `ns` (None: the process's own
    /// namespace); returns once its socket is open.
    pub fn spawn(
        ns: Option<&Netns>,
        specs: Vec<DeviceSpec>,
        interface: &str,
        opts: RunOptions,
    ) -> Result<Self, String> {
        let (ctx, crx) = channel();
        let (stx, srx) = channel();
        let (ready_tx, ready_rx) = channel();
        let interface = interface.to_string();
        let ns_name = ns.map(|n| n.name().to_string());
        let enter = ns.map(|n| {
            let path = format!("/var/run/netns/{}", n.name());
            std::fs::File::open(&path).map_err(|e| format!("{path}: {e}"))
        });
        let enter = match enter {
            Some(Ok(f)) => Some(f),
            Some(Err(e)) => return Err(e),
            None => None,
        };
        let thread = std::thread::Builder::new()
            .name("ecat-emu".into())
            .spawn(move || {
                if let Some(f) = enter {
                    use std::os::fd::AsRawFd;
                    // SAFETY: a valid namespace descriptor; affects only this thread.
                    if unsafe { libc::setns(f.as_raw_fd(), libc::CLONE_NEWNET) } != 0 {
                        let e = format!("setns {ns_name:?}: {}", std::io::Error::last_os_error());
                        let _ = ready_tx.send(Err(e.clone()));
                        return Err(e);
                    }
                }
                if let Err(e) = runner::apply_rt(&opts) {
                    let _ = ready_tx.send(Err(e.clone()));
                    return Err(e);
                }
                let sock = match RawSocket::open(&interface, ETHERTYPE) {
                    Ok(s) => s,
                    Err(e) => {
                        let e = format!("raw socket on {interface}: {e}");
                        let _ = ready_tx.send(Err(e.clone()));
                        return Err(e);
                    }
                };
                let mut bus = Bus::new(&specs, runner::now_ns());
                let _ = ready_tx.send(Ok(()));
                let mut out = Lines(stx, Vec::new());
                runner::run(&mut bus, &sock, &crx, &mut out, opts).map_err(|e| e.to_string())
            })
            .map_err(|e| e.to_string())?;
        match ready_rx.recv_timeout(Duration::from_secs(10)) {
            Ok(Ok(())) => Ok(Self {
                control: ctx,
                stats: srx,
                thread: Some(thread),
            }),
            Ok(Err(e)) => Err(e),
            Err(_) => Err("the emulator did not start".into()),
        }
    }

    /// Sends a control command.
    pub fn send(&self, c: Control) {
        let _ = self.control.send(c);
    }

    /// The statistics now ([`runner::snapshot`]).
    pub fn stats(&self) -> serde_json::Value {
        while self.stats.try_recv().is_ok() {}
        self.send(Control::Stats);
        self.stats
            .recv_timeout(Duration::from_secs(5))
            .ok()
            .and_then(|l| serde_json::from_str(&l).ok())
            .unwrap_or(serde_json::Value::Null)
    }
}

impl Drop for EmuThread {
    fn drop(&mut self) {
        let _ = self.control.send(Control::Quit);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
