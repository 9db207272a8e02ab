//! Two network namespaces joined by a veth pair, for tests of what crosses a network: this
//! process's (the machine's own) and a new one, `tpz-<pid>-<n>`, each with one end of the pair
//! and an address of a /24 of their own (`10.<a>.<b>.1` here, `.2` there). Created with `ip`
//! (iproute2), removed when the guard drops (also when a test fails and unwinds). Needs root.
//!
//! ```no_run
//! let link = touchplan_tests::netns::VethLink::create().expect("root and iproute2");
//! let mut cmd = link.command("python3"); // runs in the other namespace
//! cmd.args(["-c", "print('reaching', '1')"]).arg(link.here_addr());
//! ```

use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

static COUNTER: AtomicU32 = AtomicU32::new(0);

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

/// A namespace and the veth pair into it; removed on drop.
#[derive(Debug)]
pub struct VethLink {
    name: String,
    here_dev: String,
    here: String,
    there: String,
}

impl VethLink {
    /// Creates the namespace and the pair, both ends up with their addresses. An error says why
    /// it cannot (not root, no iproute2, no veth): tests print it and skip.
    pub fn create() -> Result<Self, String> {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let pid = std::process::id();
        let name = format!("tpz-{pid}-{n}");
        let here_dev = format!("tpz{}h{n}", pid % 1_000_000);
        let there_dev = format!("tpz{}t{n}", pid % 1_000_000);
        let (a, b) = (20 + n % 200, pid % 250);
        ip(&["netns", "add", &name])?;
        let link = Self {
            name,
            here_dev,
            here: format!("10.{a}.{b}.1"),
            there: format!("10.{a}.{b}.2"),
        };
        ip(&[
            "link",
            "add",
            &link.here_dev,
            "type",
            "veth",
            "peer",
            "name",
            &there_dev,
            "netns",
            &link.name,
        ])?;
        let (ns, here_cidr, there_cidr) = (
            link.name.as_str(),
            format!("{}/24", link.here),
            format!("{}/24", link.there),
        );
        ip(&["addr", "add", &here_cidr, "dev", &link.here_dev])?;
        ip(&["link", "set", &link.here_dev, "up"])?;
        ip(&["-n", ns, "addr", "add", &there_cidr, "dev", &there_dev])?;
        ip(&["-n", ns, "link", "set", &there_dev, "up"])?;
        ip(&["-n", ns, "link", "set", "lo", "up"])?;
        Ok(link)
    }

    /// The other namespace's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The address of this namespace's end.
    pub fn here_addr(&self) -> &str {
        &self.here
    }

    /// The address of the other namespace's end.
    pub fn there_addr(&self) -> &str {
        &self.there
    }

    /// `program` run in the other namespace (`ip netns exec`, which execs it: the child's pid
    /// is the program's).
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.name]).arg(program);
        c
    }
}

impl Drop for VethLink {
    fn drop(&mut self) {
        // Deleting either end removes the pair; deleting the namespace removes its end.
        let _ = ip(&["link", "del", &self.here_dev]);
        let _ = ip(&["netns", "del", &self.name]);
    }
}
