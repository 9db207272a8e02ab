//! Resource faults: `/dev/shm` (nearly) full. Each case runs `touchplan up` in a mount namespace
//! of its own (`unshare --mount`) whose `/dev/shm` is a small tmpfs, so the host's is untouched
//! and the tests run in parallel.
//!
//! What was found here: iceoryx2 keeps its segments as sparse files, so a full tmpfs showed up
//! as a SIGBUS (of the supervisor itself with 64 KiB, of the ethercat stage with 256 KiB),
//! leaving files behind. Now every node creation checks the free space
//! (`touchplan_runtime::shm::ensure_free`) and every stage gives its segments their memory before
//! it reports Ready (`touchplan_runtime::shm::populate`): a clear error at start, never a SIGBUS.

use std::process::{Command, Stdio};
use std::time::Duration;
use touchplan_tests::{Sandbox, bin, repo_root, until};

fn can_unshare() -> bool {
    // SAFETY: geteuid has no failure mode.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("NOTICE: not root: the /dev/shm tests are skipped");
        return false;
    }
    let ok = Command::new("unshare")
        .args(["--mount", "--propagation", "private", "true"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!("NOTICE: unshare --mount does not work here: the /dev/shm tests are skipped");
    }
    ok
}

/// `touchplan up --duration 5` with a `/dev/shm` of `size`; returns (success, stderr).
fn up_with_shm(sb: &Sandbox, size: &str) -> (bool, String) {
    let touchplan = bin("touchplan");
    let script = format!(
        "mount -t tmpfs -o size={size},mode=1777 tmpfs /dev/shm && exec {} up config/launch/sim.toml --duration 5",
        touchplan.display()
    );
    // The base sandbox's command: its environment, any program.
    let mut cmd = (**sb).command("unshare");
    cmd.args(["--mount", "--propagation", "private", "sh", "-c", &script])
        .current_dir(repo_root())
        .env("TOUCHPLAN_LOG", "warn")
        .env_remove("RUST_BACKTRACE")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().expect("spawn unshare");
    let mut stderr = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut s);
        s
    });
    let status = until(Duration::from_secs(120), || child.try_wait().ok().flatten());
    let Some(status) = status else {
        let _ = child.kill();
        let _ = child.wait();
        panic!("touchplan up did not end within 120 s");
    };
    (status.success(), reader.join().expect("stderr reader"))
}

#[test]
fn a_full_dev_shm_stops_the_start_with_a_clear_error() {
    if !can_unshare() {
        return;
    }
    let sb = Sandbox::new("shm-full");
    let (ok, log) = up_with_shm(&sb, "256k");
    assert!(!ok, "touchplan up succeeded without shared memory:\n{log}");
    assert!(
        log.contains("/dev/shm has 256 KiB free") && log.contains("enlarge /dev/shm"),
        "no clear error:\n{log}"
    );
    assert!(!log.contains("SIGBUS"), "{log}");
    let left = sb.leftovers();
    assert!(left.is_empty(), "left behind: {left:#?}");
}

#[test]
fn a_nearly_full_dev_shm_fails_the_stage_that_does_not_fit_and_cuts_power() {
    if !can_unshare() {
        return;
    }
    let sb = Sandbox::new("shm-nearly-full");
    // Room for the supervisor and the first stages, not for all nine processes.
    let (ok, log) = up_with_shm(&sb, "7m");
    eprintln!("{log}");
    assert!(!ok, "touchplan up succeeded in a 7 MiB /dev/shm");
    assert!(
        log.contains("KiB free of 7168 KiB"),
        "no clear error:\n{log}"
    );
    assert!(
        log.contains("giving up, power cut") || log.contains("power cut: critical stage"),
        "no power cut:\n{log}"
    );
    assert!(!log.contains("SIGBUS"), "a SIGBUS after all:\n{log}");
    let left = sb.leftovers();
    assert!(left.is_empty(), "left behind: {left:#?}");
}

#[test]
fn a_roomy_dev_shm_of_its_own_runs_the_pipeline() {
    if !can_unshare() {
        return;
    }
    let sb = Sandbox::new("shm-roomy");
    let (ok, log) = up_with_shm(&sb, "32m");
    assert!(ok, "the pipeline failed in a 32 MiB /dev/shm:\n{log}");
    let left = sb.leftovers();
    assert!(left.is_empty(), "left behind: {left:#?}");
}
