//! The services are owner-only: with a stage running as root in a sandbox (the simulator,
//! which owns `bus/process_data_in`, `power/relay_state` and listens to `sim/control`), another
//! user (`nobody`, via util-linux `setpriv`) cannot list the iceoryx2 root, cannot open any
//! shared-memory segment of the sandbox (EACCES), and a touchplan binary started as that user
//! with the same root, prefix and namespace refuses to run; one started with a root of its own
//! cannot reach the running stage's services either, and the stage keeps running throughout.
//! Every file below the root and every `/dev/shm` file of the sandbox belongs to the running
//! user and has no group or other permission bits; the root directory is 0700.
//!
//! Same user: a second publisher on a single-writer service is refused (`power/command`, the
//! dead-man refresh of the relay, and `bus/process_data_in`, the simulator's answer). The
//! joint-command case is `runtime/tests/roundtrip.rs::a_second_joint_command_publisher_is_refused_across_processes`.
//!
//! The cross-user tests need root (to become `nobody`), `setpriv` and the user `nobody`; they
//! print a notice and pass without checking anything if one is missing.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;
use touchplan_ipc::*;
use touchplan_tests::{Sandbox, until};

const IMPOSTOR: (&str, &str) = ("nobody", "nogroup");

/// `Some((uid, gid))` of the impostor if the cross-user tests can run, else prints why not.
fn impostor() -> Option<(u32, u32)> {
    // SAFETY: geteuid has no failure mode.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("NOTICE: not root: the cross-user tests are skipped");
        return None;
    }
    if Command::new("setpriv").arg("--version").output().is_err() {
        eprintln!("NOTICE: setpriv (util-linux) is missing: the cross-user tests are skipped");
        return None;
    }
    let id = |flag: &str, name: &str| -> Option<u32> {
        let o = Command::new("id").args([flag, name]).output().ok()?;
        String::from_utf8_lossy(&o.stdout).trim().parse().ok()
    };
    let Some(uid) = id("-u", IMPOSTOR.0) else {
        eprintln!(
            "NOTICE: no user {}: the cross-user tests are skipped",
            IMPOSTOR.0
        );
        return None;
    };
    let gid = id("-g", IMPOSTOR.0).unwrap_or(uid);
    Some((uid, gid))
}

/// `setpriv` as the impostor, with the group of the same name if it exists.
fn as_impostor(program: &str) -> Command {
    let group = if Command::new("getent")
        .args(["group", IMPOSTOR.1])
        .output()
        .is_ok_and(|o| o.status.success())
    {
        IMPOSTOR.1
    } else {
        IMPOSTOR.0
    };
    let mut c = Command::new("setpriv");
    c.arg(format!("--reuid={}", IMPOSTOR.0))
        .arg(format!("--regid={group}"))
        .arg("--clear-groups")
        .arg("--")
        .arg(program)
        .stdin(Stdio::null());
    c
}

fn output(mut c: Command) -> Output {
    c.output().expect("run the impostor")
}

/// Every directory and file below `dir`, `dir` included.
fn tree(dir: &Path, out: &mut Vec<PathBuf>) {
    out.push(dir.to_path_buf());
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.filter_map(Result::ok) {
        let p = e.path();
        if p.is_dir() {
            tree(&p, out);
        } else {
            out.push(p);
        }
    }
}

/// Starts the simulator alone in `sb` and waits until it beats.
fn start_sim(sb: &mut Sandbox) {
    let mut c = sb.command("touchplan-sim");
    c.args(["--config", "config/sim/default.toml"]);
    sb.spawn("sim", c);
    let node = sb.node("wait");
    let beats = topics::HEARTBEAT
        .subscriber(&node, &sb.namespace, 64)
        .expect("heartbeat");
    until(Duration::from_secs(60), || {
        let mut seen = false;
        beats
            .for_each(|b| seen |= b.stage_name() == "sim")
            .expect("rx");
        seen.then_some(())
    })
    .expect("the simulator never sent a heartbeat");
    // Its publishers exist once it beats; give it a moment to create the rest of its ports.
    std::thread::sleep(Duration::from_millis(200));
}

/// The simulator's heartbeat still arrives (the stage was not disturbed).
fn still_beating(sb: &Sandbox) -> bool {
    let node = sb.node("check");
    let beats = topics::HEARTBEAT
        .subscriber(&node, &sb.namespace, 64)
        .expect("heartbeat");
    until(Duration::from_secs(5), || {
        let mut seen = false;
        beats
            .for_each(|b| seen |= b.stage_name() == "sim")
            .expect("rx");
        seen.then_some(())
    })
    .is_some()
}

#[test]
fn files_are_owner_only() {
    let mut sb = Sandbox::new("perm");
    start_sim(&mut sb);
    // SAFETY: geteuid has no failure mode.
    let me = unsafe { libc::geteuid() };

    let root = std::fs::metadata(&sb.settings.root).expect("root exists");
    assert!(root.is_dir());
    assert_eq!(root.uid(), me, "root directory owner");
    assert_eq!(
        root.permissions().mode() & 0o777,
        0o700,
        "root directory mode {:o}",
        root.permissions().mode()
    );

    let mut all = Vec::new();
    tree(&sb.settings.root, &mut all);
    let shm = sb.settings.shm_files();
    assert!(
        !shm.is_empty(),
        "no /dev/shm segment with prefix {}",
        sb.settings.prefix
    );
    let files_below_root = all.iter().filter(|p| p.is_file()).count();
    assert!(files_below_root > 0, "no files below the root");
    let mut loose = Vec::new();
    let mut vanished = 0usize;
    for p in all.iter().chain(&shm) {
        // A running pipeline creates and removes files (a sample's segment, a stage's lock)
        // between the listing and the stat: a file that is gone cannot be loose.
        let m = match std::fs::symlink_metadata(p) {
            Ok(m) => m,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                vanished += 1;
                continue;
            }
            Err(e) => panic!("stat {}: {e}", p.display()),
        };
        let mode = m.permissions().mode();
        // Directories below the 0700 root are unreachable for others whatever their bits; files
        // (and /dev/shm segments, which sit in a world-writable directory) must be owner-only.
        let must_be_tight = m.is_file() || p.starts_with("/dev/shm");
        if m.uid() != me || (must_be_tight && mode & 0o077 != 0) {
            loose.push(format!(
                "{} uid {} mode {:o}",
                p.display(),
                m.uid(),
                mode & 0o7777
            ));
        }
    }
    eprintln!(
        "{} entries below {} and {} /dev/shm segments checked ({vanished} gone before the stat)",
        all.len(),
        sb.settings.root.display(),
        shm.len()
    );
    assert!(loose.is_empty(), "not owner-only:\n{}", loose.join("\n"));
}

#[test]
fn another_user_cannot_open_the_services() {
    let Some((uid, gid)) = impostor() else {
        return;
    };
    let mut sb = Sandbox::new("impostor");
    start_sim(&mut sb);
    let root = sb.settings.root.display().to_string();

    // 1. The root directory cannot be listed.
    let mut ls = as_impostor("ls");
    ls.arg(&root);
    let o = output(ls);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("Permission denied"),
        "nobody listed {root}: {o:?}"
    );

    // 2. No file below the root and no segment in /dev/shm can be opened, for reading or
    //    writing: open() fails with EACCES (strerror "Permission denied").
    let mut targets: Vec<PathBuf> = sb.settings.root_files();
    targets.extend(sb.settings.shm_files());
    assert!(!targets.is_empty());
    // (Collected, and asserted at the end, so that one open file does not hide the rest.)
    let mut opened = Vec::new();
    for t in &targets {
        for script in ["exec 3< \"$1\"", "exec 3>> \"$1\""] {
            let mut sh = as_impostor("/bin/sh");
            sh.args(["-c", script, "sh"]).arg(t);
            let o = output(sh);
            let err = String::from_utf8_lossy(&o.stderr);
            if o.status.success() || !err.contains("Permission denied") {
                opened.push(format!("{} ({script}): {o:?}", t.display()));
            }
        }
    }
    eprintln!(
        "nobody: {} of {} files and segments of the sandbox could be opened",
        opened.len() / 2,
        targets.len()
    );

    // 3. A touchplan binary as nobody with the same root, prefix and namespace refuses: the
    //    root belongs to another user.
    let echo = touchplan_tests::bin("touchplan-ipc-echo");
    let mut imp = as_impostor(&echo.to_string_lossy());
    imp.env("TOUCHPLAN_IOX2_ROOT", &sb.settings.root)
        .env("TOUCHPLAN_IOX2_PREFIX", &sb.settings.prefix)
        .env("TOUCHPLAN_NAMESPACE", sb.namespace.as_str())
        .env("TOUCHPLAN_LOG", "warn");
    let o = output(imp);
    let err = String::from_utf8_lossy(&o.stderr);
    eprintln!("impostor with the sandbox's root: {:?}\n{err}", o.status);
    assert!(!o.status.success(), "the impostor ran: {err}");
    assert!(
        err.contains(&root) && (err.contains("owned by uid") || err.contains("Permission denied")),
        "the refusal does not say why: {err}"
    );

    // 4. As nobody with a root of its own (same prefix and namespace): it cannot reach the
    //    running stage's services. It may start (in a world of its own) or fail on the
    //    segments it cannot open; either way the simulator is undisturbed.
    let own = sb.dir.join("nobody-root");
    std::fs::create_dir(&own).expect("own root");
    std::os::unix::fs::chown(&own, Some(uid), Some(gid)).expect("chown");
    std::fs::set_permissions(&own, std::fs::Permissions::from_mode(0o700)).expect("chmod");
    let shm_before: Vec<PathBuf> = sb.settings.shm_files();
    let mut imp = as_impostor(&echo.to_string_lossy());
    imp.env("TOUCHPLAN_IOX2_ROOT", &own)
        .env("TOUCHPLAN_IOX2_PREFIX", &sb.settings.prefix)
        .env("TOUCHPLAN_NAMESPACE", sb.namespace.as_str())
        .env("TOUCHPLAN_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut child = imp.spawn().expect("spawn impostor");
    let pid = child.id();
    let exited = until(Duration::from_secs(3), || child.try_wait().ok().flatten());
    if exited.is_none() {
        // Still running in a world of its own: it must not see the simulator's heartbeat.
        // SAFETY: signalling our own child.
        unsafe { libc::kill(pid as i32, libc::SIGTERM) };
    }
    let o = child.wait_with_output().expect("impostor output");
    eprintln!(
        "impostor with a root of its own: {:?} (ran {}): {}",
        o.status,
        if exited.is_none() { ">= 3 s" } else { "< 3 s" },
        String::from_utf8_lossy(&o.stderr).trim()
    );
    for seg in &shm_before {
        let m = std::fs::metadata(seg).expect("the stage's segments are still there");
        assert_eq!(m.uid(), 0, "{} changed owner", seg.display());
    }
    // Segments the impostor created (if any) are its own, and it could not take ours over.
    for seg in sb.settings.shm_files() {
        if !shm_before.contains(&seg) {
            let m = std::fs::metadata(&seg).expect("stat");
            eprintln!(
                "impostor segment {} uid {} mode {:o}",
                seg.display(),
                m.uid(),
                m.permissions().mode() & 0o777
            );
            let _ = std::fs::remove_file(&seg);
        }
    }
    assert!(
        still_beating(&sb),
        "the simulator was disturbed by the impostor"
    );
    assert!(sb.is_alive("sim"), "the simulator died");
    assert!(opened.is_empty(), "nobody opened:\n{}", opened.join("\n"));
}

#[test]
fn a_second_publisher_on_single_writer_services_is_refused() {
    let mut sb = Sandbox::new("single");
    start_sim(&mut sb);
    let node = sb.node("second");
    // The simulator is the one writer of its answers on the bus.
    let e = topics::PROCESS_DATA_IN
        .publisher(&node, &sb.namespace)
        .err()
        .expect("a second process-data-in publisher was admitted");
    let msg = e.to_string();
    assert!(msg.contains("bus/process_data_in"), "{msg}");
    // power/command: one supervisor refreshes the relay; a second writer (a second supervisor,
    // or a tool of the same user) is refused while the first exists.
    let first = topics::POWER_COMMAND
        .publisher(&node, &sb.namespace)
        .expect("first power publisher");
    let other = sb.node("other");
    let e = topics::POWER_COMMAND
        .publisher(&other, &sb.namespace)
        .err()
        .expect("a second power/command publisher was admitted");
    assert!(e.to_string().contains("power/command"), "{e}");
    drop(first);
    // ... and admitted once the first is gone.
    assert!(
        topics::POWER_COMMAND
            .publisher(&other, &sb.namespace)
            .is_ok()
    );
}

/// 100 starts while a process of another user watches `/dev/shm` and the directory that holds
/// the iceoryx2 root, and tries to open every new touchplan file the moment it appears: it opens
/// none. Every binary sets umask 077 before iceoryx2 creates anything, so even iceoryx2's
/// per-domain `global_mgmt` segment (created 0666 and tightened afterwards) is never accessible
/// (before that, `nobody` opened it read-write in 2 of 5 starts). Each start is
/// `touchplan-ipc-echo` (a stage that opens every topic of the contract) in a domain of its own
/// (its own prefix), so every start creates a fresh `global_mgmt`, node and service files.
/// `TOUCHPLAN_SNOOP_STARTS=N` changes the number of starts.
#[test]
fn another_user_opens_no_file_while_touchplan_starts() {
    let Some(_) = impostor() else {
        return;
    };
    let starts: usize = std::env::var("TOUCHPLAN_SNOOP_STARTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100);
    let sb = Sandbox::new("snoop");
    // The sandbox directory is listable by others (the root inside it stays 0700).
    std::fs::set_permissions(&sb.dir, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    let prefix = format!("sn{}x", std::process::id());
    // Every start's domain leaves its `global_mgmt` segment: removed at the end, however it ends.
    struct Sweep(String);
    impl Drop for Sweep {
        fn drop(&mut self) {
            if let Ok(rd) = std::fs::read_dir("/dev/shm") {
                for e in rd.flatten() {
                    if e.file_name().to_string_lossy().starts_with(&self.0) {
                        let _ = std::fs::remove_file(e.path());
                    }
                }
            }
        }
    }
    let _sweep = Sweep(prefix.clone());
    let mut snoop = as_impostor(&touchplan_tests::bin("touchplan-test-snoop").to_string_lossy());
    snoop
        .args(["--dir", "/dev/shm", "--dir"])
        .arg(&sb.dir)
        .args(["--dir"])
        .arg(&sb.settings.root)
        .args(["--prefix", &prefix, "--prefix", "iox2"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let snoop = snoop.spawn().expect("start the snoop");
    let guard = touchplan_runtime::testing::Guard(Some(snoop));
    std::thread::sleep(Duration::from_millis(300)); // its watches are set
    for i in 0..starts {
        let p = format!("{prefix}{i:03}_");
        let mut echo = sb.command("touchplan-ipc-echo");
        echo.env("TOUCHPLAN_IOX2_PREFIX", &p)
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        let mut child = echo.spawn().expect("start echo");
        // Running once its segments exist (a few dozen), then a clean stop.
        let settings = touchplan_ipc::IoxSettings {
            prefix: p.clone(),
            ..sb.settings.clone()
        };
        until(Duration::from_secs(20), || {
            (settings.shm_files().len() >= 10).then_some(())
        })
        .unwrap_or_else(|| panic!("start {i}: echo created no segments"));
        std::thread::sleep(Duration::from_millis(20));
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let _ = child.wait();
    }
    let mut guard = guard;
    let snoop = guard.0.take().expect("snoop");
    // SAFETY: signalling our own child (setpriv execs the snoop in its place).
    unsafe { libc::kill(snoop.id() as i32, libc::SIGTERM) };
    let out = snoop.wait_with_output().expect("snoop output");
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!(
        "snoop after {starts} starts: {}",
        text.lines().next().unwrap_or("")
    );
    let field = |name: &str| -> usize {
        text.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{name}=")))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| {
                panic!(
                    "snoop printed no {name}: {text} {}",
                    String::from_utf8_lossy(&out.stderr)
                )
            })
    };
    // Not vacuous: it watched /dev/shm and saw the files appear (at least one per start).
    assert!(field("watched") >= 1, "the snoop watched nothing");
    assert!(
        field("seen") >= starts,
        "the snoop saw only {} files",
        field("seen")
    );
    assert_eq!(
        field("opened"),
        0,
        "another user opened touchplan files:\n{text}"
    );
}
