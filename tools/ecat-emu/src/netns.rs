//! A network namespace with a veth pair in it, for tests: the main device on one end, the
//! emulator on the other, nothing else on the wire. Created with `ip` (iproute2), removed when
//! the guard drops (also when a test fails and unwinds). Names are unique per process and
//! call (`tpec-<pid>-<n>`), so tests run in parallel.
//!
//! ```no_run
//! let ns = touchplan_ecat_emu::netns::Netns::create().expect("root and iproute2");
//! let mut cmd = ns.command("touchplan-ecat-emu"); // runs inside the namespace
//! cmd.args(["--interface", ns.subdevice_end()]);
//! ```

use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// The main device's end of the veth pair (inside the namespace).
pub const MAIN_END: &str = "ecm0";
/// The emulator's end.
pub const SUBDEVICE_END: &str = "ecs0";

/// A namespace with a veth pair; removed on drop.
#[derive(Debug)]
pub struct Netns {
    name: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("cannot run `ip` (iproute2): {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "`ip {}` failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

impl Netns {
    /// Creates `tpec-<pid>-<n>` with the veth pair up. An error says why it cannot (not root,
    /// no iproute2, no veth): tests print it and skip.
    pub fn create() -> Result<Self, String> {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let name = format!("tpec-{}-{n}", std::process::id());
        ip(&["netns", "add", &name])?;
        let ns = Self { name };
        let n = ns.name.as_str();
        ip(&[
            "-n",
            n,
            "link",
            "add",
            MAIN_END,
            "type",
            "veth",
            "peer",
            "name",
            SUBDEVICE_END,
        ])?;
        for dev in [MAIN_END, SUBDEVICE_END, "lo"] {
            ip(&["-n", n, "link", "set", dev, "up"])?;
        }
        // No IPv6 chatter (router solicitations) on the wire.
        for dev in [MAIN_END, SUBDEVICE_END] {
            let _ = Command::new("ip")
                .args(["netns", "exec", n, "sysctl", "-qw"])
                .arg(format!("net.ipv6.conf.{dev}.disable_ipv6=1"))
                .output();
        }
        Ok(ns)
    }

    /// The namespace's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The main device's interface.
    pub fn main_end(&self) -> &'static str {
        MAIN_END
    }

    /// The emulator's interface.
    pub fn subdevice_end(&self) -> &'static str {
        SUBDEVICE_END
    }

    /// Moves the calling thread into the namespace (`setns`; the other threads of the process
    /// stay where they are). Sockets opened afterwards belong to the namespace.
    pub fn enter_current_thread(&self) -> Result<(), String> {
        let path = format!("/var/run/netns/{}", self.name);
        let f = std::fs::File::open(&path).map_err(|e| format!("{path}: {e}"))?;
        use std::os::fd::AsRawFd;
        // SAFETY: a valid descriptor of a network namespace; affects only this thread.
        let r = unsafe { libc::setns(f.as_raw_fd(), libc::CLONE_NEWNET) };
        if r != 0 {
            return Err(format!("setns {path}: {}", std::io::Error::last_os_error()));
        }
        Ok(())
    }

    /// A command that runs `program` inside the namespace (`ip netns exec`).
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.name]).arg(program);
        c
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        // Deleting the namespace removes the veth pair with it.
        let _ = ip(&["netns", "del", &self.name]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn create_and_remove() {
        let ns = match Netns::create() {
            Ok(ns) => ns,
            Err(e) => {
                eprintln!("SKIP: cannot create a network namespace here: {e}");
                return;
            }
        };
        let name = ns.name().to_string();
        let out = ns
            .command("ip")
            .args(["-o", "link"])
            .output()
            .expect("ip link");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains(MAIN_END) && text.contains(SUBDEVICE_END),
            "{text}"
        );
        drop(ns);
        let list = Command::new("ip")
            .args(["netns", "list"])
            .output()
            .expect("list");
        assert!(!String::from_utf8_lossy(&list.stdout).contains(&name));
    }
}
