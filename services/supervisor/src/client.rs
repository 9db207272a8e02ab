//! The `touchplan` commands that ask the running supervisor: `status`, `stop`, `restart`.
//!
//! Each first checks that a supervisor serves the namespace (its control service
//! `<ns>/supervisor/control` exists and has a server) and, if not, fails at once with
//! [`ClientError::NoSupervisor`], naming the namespace and the iceoryx2 root and prefix to
//! check, instead of waiting for an answer that cannot come. Output goes to a writer given by
//! the caller; a reader that went away (`touchplan status | head -1`) surfaces as an
//! [`std::io::ErrorKind::BrokenPipe`] error that [`is_broken_pipe`] recognizes, for a quiet exit.

use std::io::Write;
use std::time::{Duration, Instant};
use touchplan_ipc::control::{CONTROL_SERVICE, ControlClient, ControlError};
use touchplan_ipc::{ControlRequest, ControlResponse, IoxSettings, StageState, StageStatus};
use touchplan_runtime::cli::CommonArgs;

/// How long a command waits for the supervisor's answer (it answers within its 10 ms watch).
pub const CALL_TIMEOUT: Duration = Duration::from_secs(5);

/// How long `status` waits for the answer.
pub const STATUS_TIMEOUT: Duration = Duration::from_secs(2);

/// Errors of the client commands.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// No supervisor serves the namespace: nothing to ask.
    #[error(
        "no supervisor serves namespace {namespace:?}: {reason} (is `touchplan up` running? check \
         --namespace / TOUCHPLAN_NAMESPACE, and that TOUCHPLAN_IOX2_ROOT ({root}) and \
         TOUCHPLAN_IOX2_PREFIX ({prefix}) are the supervisor's)"
    )]
    NoSupervisor {
        /// The namespace asked.
        namespace: String,
        /// What was found instead.
        reason: String,
        /// The iceoryx2 root looked in.
        root: String,
        /// The iceoryx2 file prefix used.
        prefix: String,
    },
    /// The namespace or the iceoryx2 set-up is unusable.
    #[error(transparent)]
    Setup(#[from] anyhow::Error),
    /// The call failed (no answer in time, a port error).
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The supervisor refused the request; its reason.
    #[error("{0}")]
    Refused(String),
    /// Waiting for an outcome took too long.
    #[error("{0}")]
    Timeout(String),
    /// Writing the output failed (a closed pipe: [`is_broken_pipe`]).
    #[error("writing the output: {0}")]
    Output(#[from] std::io::Error),
}

/// Whether an error (anywhere in its chain) is a write to a closed pipe: the reader went away
/// (`touchplan status | head -1`), which is no failure of the command.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// A connection to the supervisor of a namespace.
pub struct Client {
    client: ControlClient,
    namespace: String,
    ns: touchplan_ipc::Namespace,
    settings: IoxSettings,
    // The node lives as long as the client (declared last: dropped last).
    node: touchplan_ipc::IoxNode,
}

impl Client {
    /// Connects to the supervisor of `common`'s namespace with the iceoryx2 settings of the
    /// environment; fails at once with [`ClientError::NoSupervisor`] when none serves it.
    pub fn connect(common: &CommonArgs) -> Result<Self, ClientError> {
        Self::connect_with(common, IoxSettings::from_env())
    }

    /// [`Client::connect`] with explicit iceoryx2 settings.
    pub fn connect_with(common: &CommonArgs, settings: IoxSettings) -> Result<Self, ClientError> {
        use touchplan_ipc::iceoryx2::prelude::{MessagingPattern, ServiceName};
        use touchplan_ipc::iceoryx2::service::Service as _;
        let ns = common.namespace().map_err(anyhow::Error::from)?;
        let full = ns.join(CONTROL_SERVICE);
        let none = |reason: String| ClientError::NoSupervisor {
            namespace: ns.to_string(),
            reason,
            root: settings.root.display().to_string(),
            prefix: settings.prefix.clone(),
        };
        // Look first: opening would create the service, and a call would wait for nobody.
        let config = settings
            .config()
            .map_err(|e| anyhow::anyhow!("iceoryx2 configuration: {e}"))?;
        let name =
            ServiceName::new(&full).map_err(|e| anyhow::anyhow!("service name {full}: {e:?}"))?;
        let exists =
            touchplan_ipc::Service::does_exist(&name, &config, MessagingPattern::RequestResponse)
                .map_err(|e| anyhow::anyhow!("looking up {full}: {e:?}"))?;
        if !exists {
            return Err(none(format!("its control service {full} does not exist")));
        }
        // A new node removes dead nodes first: a killed supervisor's server goes with them.
        let node = touchplan_runtime::create_node("touchplan-cli", &settings)
            .map_err(|e| anyhow::anyhow!("creating the client's iceoryx2 node: {e}"))?;
        let client = ControlClient::open(&node, &ns).map_err(anyhow::Error::from)?;
        if client.servers() == 0 {
            return Err(none(format!(
                "its control service {full} has no server (the supervisor ended)"
            )));
        }
        Ok(Self {
            client,
            namespace: ns.to_string(),
            ns,
            settings,
            node,
        })
    }

    /// Sends a request and waits up to `timeout` for the answer; fails at once if the
    /// supervisor is gone.
    pub fn call(
        &self,
        request: ControlRequest,
        timeout: Duration,
    ) -> Result<ControlResponse, ClientError> {
        if self.client.servers() == 0 {
            return Err(ClientError::NoSupervisor {
                namespace: self.namespace.clone(),
                reason: "the supervisor ended".into(),
                root: self.settings.root.display().to_string(),
                prefix: self.settings.prefix.clone(),
            });
        }
        Ok(self.client.call(request, timeout)?)
    }

    /// The Zenoh bridge's newest counters, if a bridge runs in the namespace.
    pub fn bridge(&self) -> Option<touchplan_ipc::BridgeStatus> {
        crate::bridge::latest(&self.node, &self.ns)
    }

    /// The status table.
    pub fn status(&self) -> Result<ControlResponse, ClientError> {
        self.call(
            ControlRequest::new(ControlRequest::STATUS, ""),
            STATUS_TIMEOUT,
        )
    }
}

/// `touchplan status [--watch] [--json]`. `clear`: clear the screen between refreshes (only
/// when the output is a terminal).
pub fn status(
    common: &CommonArgs,
    watch: bool,
    interval: f64,
    json: bool,
    clear: bool,
    out: &mut impl Write,
) -> Result<(), ClientError> {
    let client = Client::connect(common)?;
    if !watch {
        print_table(out, &client.status()?, json)?;
        if let Some(b) = client.bridge() {
            crate::bridge::print(out, &b, json)?;
        }
        return Ok(out.flush()?);
    }
    touchplan_runtime::signals::block_termination_signals().map_err(anyhow::Error::from)?;
    let sig = touchplan_runtime::signals::termination_signalfd().map_err(anyhow::Error::from)?;
    loop {
        let r = client.status()?;
        if clear && !json {
            write!(out, "\x1b[2J\x1b[H")?; // clear the terminal
        }
        print_table(out, &r, json)?;
        if let Some(b) = client.bridge() {
            crate::bridge::print(out, &b, json)?;
        }
        if !clear && !json {
            writeln!(out)?;
        }
        out.flush()?;
        let t0 = Instant::now();
        while t0.elapsed().as_secs_f64() < interval {
            if touchplan_runtime::signals::read_signal(&sig).is_some() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// `touchplan power on`: asks the supervisor to clear a latched cut and energize again, then
/// waits (at most `timeout` s) until the relay is energized.
pub fn power_on(
    common: &CommonArgs,
    timeout: f64,
    out: &mut impl Write,
) -> Result<(), ClientError> {
    let client = Client::connect(common)?;
    let r = client.call(
        ControlRequest::new(ControlRequest::POWER_ON, ""),
        CALL_TIMEOUT,
    )?;
    if r.ok == 0 {
        return Err(ClientError::Refused(r.message().to_string()));
    }
    writeln!(out, "{}", r.message())?;
    let t0 = Instant::now();
    loop {
        let r = client.status()?;
        if r.energized != 0 {
            writeln!(out, "energized after {:.2} s", t0.elapsed().as_secs_f64())?;
            return Ok(out.flush()?);
        }
        if t0.elapsed().as_secs_f64() > timeout {
            return Err(ClientError::Refused(format!(
                "power not on after {timeout} s: {}",
                r.message()
            )));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `touchplan stop`: asks the supervisor to stop and waits (at most `timeout` s) until it is
/// gone.
pub fn stop(common: &CommonArgs, timeout: f64, out: &mut impl Write) -> Result<(), ClientError> {
    let client = Client::connect(common)?;
    let r = client.call(ControlRequest::new(ControlRequest::STOP, ""), CALL_TIMEOUT)?;
    let pid = r.supervisor_pid;
    writeln!(out, "stopping (supervisor pid {pid})")?;
    out.flush()?;
    let t0 = Instant::now();
    while process_alive(pid) {
        if t0.elapsed().as_secs_f64() > timeout {
            return Err(ClientError::Timeout(format!(
                "the supervisor (pid {pid}) did not end within {timeout} s"
            )));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    writeln!(out, "stopped after {:.2} s", t0.elapsed().as_secs_f64())?;
    Ok(out.flush()?)
}

/// `touchplan restart STAGE`: asks for the restart, says so with the old pid, then waits (at
/// most `timeout` s) until a new instance is up (Ready, Running or Degraded) and prints its pid.
pub fn restart(
    common: &CommonArgs,
    stage: &str,
    timeout: f64,
    out: &mut impl Write,
) -> Result<(), ClientError> {
    let client = Client::connect(common)?;
    let r = client.call(
        ControlRequest::new(ControlRequest::RESTART, stage),
        CALL_TIMEOUT,
    )?;
    if r.ok == 0 {
        return Err(ClientError::Refused(r.message().to_string()));
    }
    let old = find(&r, stage).map_or(0, |s| s.pid);
    writeln!(out, "{}", r.message())?;
    out.flush()?;
    let t0 = Instant::now();
    let mut last = None;
    loop {
        let r = client.status()?;
        if let Some(s) = find(&r, stage) {
            if s.pid != 0 && s.pid != old && up(s) {
                writeln!(
                    out,
                    "{stage} is back: pid {} {} (was {}), after {:.2} s",
                    s.pid,
                    state_name(s.pid, s.state),
                    if old == 0 {
                        "not running".to_string()
                    } else {
                        format!("pid {old}")
                    },
                    t0.elapsed().as_secs_f64()
                )?;
                return Ok(out.flush()?);
            }
            last = Some(*s);
        }
        if t0.elapsed().as_secs_f64() > timeout {
            let how = last.map_or_else(String::new, |s| {
                format!(
                    " (now: pid {}, {}, note {:?})",
                    s.pid,
                    state_name(s.pid, s.state),
                    s.last_error()
                )
            });
            return Err(ClientError::Timeout(format!(
                "{stage} was not back within {timeout} s{how}"
            )));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn find<'a>(r: &'a ControlResponse, stage: &str) -> Option<&'a StageStatus> {
    r.stages().iter().find(|s| s.stage_name() == stage)
}

/// Set up and serving: Ready (waiting for its inputs), Running or Degraded.
fn up(s: &StageStatus) -> bool {
    matches!(
        StageState::from_code(s.state),
        Some(StageState::Ready | StageState::Running | StageState::Degraded)
    )
}

/// Whether a process exists and is not a zombie (an exited process its parent has not reaped
/// yet counts as gone).
pub fn process_alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // "pid (comm) S ...": the state follows the last ')'.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

/// The pid of a stage's warm standby (0: none).
///
/// The stage's warm standby (0: none).
pub fn standby_pid(s: &StageStatus) -> u32 {
    s.standby_pid
}

/// A pid for the table: the number, or `-` for none.
fn pid_cell(pid: u32) -> String {
    if pid == 0 {
        "-".to_string()
    } else {
        pid.to_string()
    }
}

/// Writes the status table (or one JSON line with `json`).
pub fn print_table(out: &mut impl Write, r: &ControlResponse, json: bool) -> std::io::Result<()> {
    print_table_with(out, r, json, standby_pid)
}

/// [`print_table`] with the standby pid of each stage from `standby`.
pub fn print_table_with(
    out: &mut impl Write,
    r: &ControlResponse,
    json: bool,
    standby: impl Fn(&StageStatus) -> u32,
) -> std::io::Result<()> {
    if json {
        let stages: Vec<String> = r
            .stages()
            .iter()
            .map(|s| {
                format!(
                    "{{\"stage\":{:?},\"state\":{:?},\"pid\":{},\"standby_pid\":{},\"restarts\":{},\"cycles\":{},\"deadline_misses\":{},\"worst_compute_us\":{:.1},\"uptime_s\":{:.3},\"error_code\":{},\"forged_heartbeats\":{},\"last_error\":{:?}}}",
                    s.stage_name(),
                    state_name(s.pid, s.state),
                    s.pid,
                    standby(s),
                    s.restarts,
                    s.cycles,
                    s.deadline_misses,
                    s.worst_compute_ns as f64 / 1e3,
                    s.uptime_ns as f64 / 1e9,
                    s.error_code,
                    s.forged,
                    s.last_error()
                )
            })
            .collect();
        return writeln!(
            out,
            "{{\"supervisor_pid\":{},\"state\":{:?},\"energized\":{},\"uptime_s\":{:.3},\"max_refresh_gap_ms\":{:.3},\"message\":{:?},\"stages\":[{}]}}",
            r.supervisor_pid,
            state_name(r.supervisor_pid, r.state),
            r.energized != 0,
            r.uptime_ns as f64 / 1e9,
            r.max_refresh_gap_ns as f64 / 1e6,
            r.message(),
            stages.join(",")
        );
    }
    writeln!(
        out,
        "supervisor pid {}  {}  power {} (largest refresh gap {:.1} ms){}",
        r.supervisor_pid,
        state_name(r.supervisor_pid, r.state),
        if r.energized != 0 { "ON" } else { "off" },
        r.max_refresh_gap_ns as f64 / 1e6,
        if r.message().is_empty() {
            String::new()
        } else {
            format!("  ({})", r.message())
        }
    )?;
    writeln!(
        out,
        "{:<12} {:<9} {:>8} {:>8} {:>8} {:>10} {:>8} {:>10} {:>6}  last note",
        "stage", "state", "pid", "standby", "restarts", "cycles", "misses", "worst us", "error"
    )?;
    for s in r.stages() {
        writeln!(
            out,
            "{:<12} {:<9} {:>8} {:>8} {:>8} {:>10} {:>8} {:>10.1} {:>6}  {}",
            s.stage_name(),
            state_name(s.pid, s.state),
            pid_cell(s.pid),
            pid_cell(standby(s)),
            s.restarts,
            s.cycles,
            s.deadline_misses,
            s.worst_compute_ns as f64 / 1e3,
            s.error_code,
            if s.forged > 0 {
                format!(
                    "{} [{} forged heartbeats ignored]",
                    s.last_error(),
                    s.forged
                )
            } else {
                s.last_error().to_string()
            }
        )?;
    }
    Ok(())
}

/// A state's name for the table (`stopped` without a process).
pub fn state_name(pid: u32, code: u32) -> &'static str {
    if pid == 0 {
        return "stopped";
    }
    StageState::from_code(code).map_or("?", StageState::as_str)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn response() -> ControlResponse {
        let mut r = ControlResponse {
            ok: 1,
            supervisor_pid: 4242,
            energized: 1,
            state: StageState::Running as u32,
            count: 2,
            ..Default::default()
        };
        for (i, (name, pid)) in [("filter", 100u32), ("planner", 0)].iter().enumerate() {
            let s = &mut r.stages[i];
            s.name[..name.len()].copy_from_slice(name.as_bytes());
            s.pid = *pid;
            s.state = StageState::Running as u32;
            s.restarts = i as u32;
        }
        r
    }

    #[test]
    fn the_table_shows_standbys_and_no_pid_as_a_dash() {
        let r = response();
        let mut out = Vec::new();
        print_table_with(&mut out, &r, false, |s| {
            if s.stage_name() == "filter" { 101 } else { 0 }
        })
        .expect("write");
        let text = String::from_utf8(out).expect("utf-8");
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[0].contains("supervisor pid 4242") && lines[0].contains("power ON"));
        assert!(lines[1].contains("standby"), "{text}");
        let filter: Vec<&str> = lines[2].split_whitespace().collect();
        assert_eq!(
            &filter[..5],
            ["filter", "running", "100", "101", "0"],
            "{text}"
        );
        let planner: Vec<&str> = lines[3].split_whitespace().collect();
        assert_eq!(
            &planner[..5],
            ["planner", "stopped", "-", "-", "1"],
            "{text}"
        );
    }

    #[test]
    fn the_json_table_parses_and_has_the_standby_pid() {
        let r = response();
        let mut out = Vec::new();
        print_table_with(&mut out, &r, true, |_| 7).expect("write");
        let text = String::from_utf8(out).expect("utf-8");
        assert_eq!(text.lines().count(), 1, "one line: {text}");
        let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
        assert_eq!(v["supervisor_pid"], 4242);
        assert_eq!(v["stages"][0]["stage"], "filter");
        assert_eq!(v["stages"][0]["standby_pid"], 7);
        assert_eq!(v["stages"][1]["state"], "stopped");
    }

    /// A writer whose reader went away.
    struct Closed;
    impl Write for Closed {
        fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
            Err(std::io::ErrorKind::BrokenPipe.into())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_closed_pipe_is_recognized_through_the_error_chain() {
        let e = print_table(&mut Closed, &response(), false).expect_err("broken pipe");
        let wrapped = anyhow::Error::from(ClientError::Output(e)).context("touchplan status");
        assert!(is_broken_pipe(&wrapped));
        let other = anyhow::Error::from(ClientError::Refused("no".into()));
        assert!(!is_broken_pipe(&other));
        let denied =
            anyhow::Error::from(std::io::Error::from(std::io::ErrorKind::PermissionDenied));
        assert!(!is_broken_pipe(&denied));
    }

    #[test]
    fn only_live_processes_count_as_alive() {
        assert!(process_alive(std::process::id()));
        assert!(!process_alive(u32::MAX - 1));
    }
}
