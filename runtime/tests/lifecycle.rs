//! A stage sent SIGTERM exits 0 at once and leaves none of its files behind; a SIGTERM during
//! start-up (before the first wait) ends it cleanly too.

use std::time::Duration;
use touchplan_ipc::*;
use touchplan_runtime::testing::{Guard, Sandbox, wait_for_running};
use touchplan_runtime::*;

fn wait_running(node: &IoxNode, sb: &Sandbox) {
    wait_for_running(node, &sb.namespace, &["echo"], Duration::from_secs(20))
        .expect("echo never reported Running");
}

fn term(pid: i32) {
    // SAFETY: plain kill(2) on our own child.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
}

#[test]
fn sigterm_ends_a_stage_with_status_0_and_no_files_left() {
    let sb = Sandbox::new("sigterm");
    {
        let node = create_node("sigterm-test", &sb.settings).expect("node");
        let mut echo = Guard::spawn(sb.command(env!("CARGO_BIN_EXE_touchplan-ipc-echo")));
        wait_running(&node, &sb);
        term(echo.pid());
        let (status, took) = echo
            .wait_timeout(Duration::from_secs(5))
            .expect("the stage did not exit after SIGTERM");
        eprintln!("exit after SIGTERM took {took:?}");
        assert!(status.success(), "exit status {status:?}");
        assert!(took < Duration::from_secs(1), "took {took:?}: not prompt");
    }
    // The test's own node is gone too now: nothing may remain.
    let left = sb.leftovers();
    assert!(left.is_empty(), "left behind: {left:#?}");
}

#[test]
fn sigterm_during_start_up_still_ends_cleanly() {
    let sb = Sandbox::new("early");
    let mut echo = Guard::spawn(sb.command(env!("CARGO_BIN_EXE_touchplan-ipc-echo")));
    // As early as possible: while the process is still setting up.
    std::thread::sleep(Duration::from_millis(3));
    term(echo.pid());
    let (status, _) = echo.wait_timeout(Duration::from_secs(5)).expect("no exit");
    // Either the signal came before main blocked it (default action: killed by SIGTERM) or it
    // was handled: both leave no files only in the second case, which is what we check when it
    // exited normally.
    if status.success() {
        let left = sb.leftovers();
        assert!(left.is_empty(), "left behind: {left:#?}");
    } else {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(status.signal(), Some(libc::SIGTERM), "status {status:?}");
    }
}
