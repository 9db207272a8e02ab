//! The 1 kHz clock beside `cyclictest`.
//!
//! Both measure the same thing: how late a thread wakes after an absolute-time timer expiry.
//! cyclictest (Debian `rt-tests`) uses `clock_nanosleep(TIMER_ABSTIME)`; touchplan uses a
//! `timerfd` in an epoll set (the stages' [`touchplan_runtime::Waiter`]). Run one after the other in
//! one command, for the same time, with the same memory locking, they give the ratio that says
//! how much touchplan's clock costs over the machine's own scheduling latency.

use crate::stats::{Summary, summarize};
use anyhow::{Context, bail};
use serde::Serialize;
use std::process::Command;
use std::time::Duration;
use touchplan_runtime::{PeriodicTimer, Waiter, Wake};

/// One measurement run.
#[derive(Debug, Clone, Serialize)]
pub struct ClockRun {
    /// `touchplan-timer` or `cyclictest`.
    pub tool: &'static str,
    /// SCHED_FIFO priority used, if any.
    pub fifo_priority: Option<u8>,
    /// Wake-up delay after the scheduled expiry (us).
    pub wakeup_us: Summary,
    /// Time between successive wake-ups (us); not reported by cyclictest.
    pub period_us: Option<Summary>,
    /// Expiries that were missed entirely (overruns) or wake-ups later than one period.
    pub late_wakeups: u64,
    /// Achieved wake-up rate (Hz); not reported by cyclictest.
    pub rate_hz: Option<f64>,
}

/// Runs touchplan's timer for `duration` at `period`, optionally under SCHED_FIFO.
pub fn run_timer(
    duration: Duration,
    period: Duration,
    fifo: Option<u8>,
) -> anyhow::Result<ClockRun> {
    let _guard = SchedGuard::enter(fifo)?;
    let n = (duration.as_nanos() / period.as_nanos()).max(1) as usize;
    let mut wake = Vec::with_capacity(n);
    let mut woke_at = Vec::with_capacity(n);
    let mut missed = 0u64;
    let timer = PeriodicTimer::new(period)?;
    let mut waiter = Waiter::without_signals()?;
    let token = waiter.attach(&timer)?;
    let period_ns = period.as_nanos() as u64;
    let mut late = 0u64;
    while wake.len() < n {
        match waiter.wait(None)? {
            Wake::Ready(r) if r.contains(token) => {
                if let Some(t) = timer.try_tick()? {
                    missed += t.missed;
                    let lat = t.latency_ns();
                    if lat > period_ns {
                        late += 1;
                    }
                    wake.push(lat as f64 / 1e3);
                    woke_at.push(t.woke_ns);
                }
            }
            _ => {}
        }
    }
    let periods: Vec<f64> = woke_at
        .windows(2)
        .map(|w| (w[1] - w[0]) as f64 / 1e3)
        .collect();
    let span_s = (woke_at[woke_at.len() - 1] - woke_at[0]) as f64 / 1e9;
    Ok(ClockRun {
        tool: "touchplan-timer",
        fifo_priority: fifo,
        wakeup_us: summarize(&wake),
        period_us: Some(summarize(&periods)),
        late_wakeups: late + missed,
        rate_hz: Some((woke_at.len() - 1) as f64 / span_s),
    })
}

/// Runs `cyclictest` for `duration` at `period` and parses its per-sample output.
pub fn run_cyclictest(
    duration: Duration,
    period: Duration,
    fifo: Option<u8>,
) -> anyhow::Result<ClockRun> {
    let loops = (duration.as_nanos() / period.as_nanos()).max(1);
    let mut cmd = Command::new("cyclictest");
    cmd.args(["-m", "-q", "-v", "-t", "1"])
        .arg(format!("-i{}", period.as_micros()))
        .arg(format!("-l{loops}"));
    if let Some(p) = fifo {
        cmd.arg(format!("-p{p}"));
    }
    let out = cmd
        .output()
        .context("running cyclictest (Debian package rt-tests: apt-get install rt-tests)")?;
    if !out.status.success() {
        bail!(
            "cyclictest failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let mut wake = Vec::new();
    for line in text.lines() {
        // verbose lines: "       0:      12:      53" (thread: loop: latency us)
        let parts: Vec<&str> = line.split(':').map(str::trim).collect();
        if parts.len() == 3
            && let (Ok(_), Ok(_), Ok(lat)) = (
                parts[0].parse::<u64>(),
                parts[1].parse::<u64>(),
                parts[2].parse::<f64>(),
            )
        {
            wake.push(lat);
        }
    }
    if wake.is_empty() {
        bail!("could not parse any sample from cyclictest's output");
    }
    let period_us = period.as_micros() as f64;
    let late = wake.iter().filter(|&&l| l > period_us).count() as u64;
    Ok(ClockRun {
        tool: "cyclictest",
        fifo_priority: fifo,
        wakeup_us: summarize(&wake),
        period_us: None,
        late_wakeups: late,
        rate_hz: None,
    })
}

/// Switches the calling thread to SCHED_FIFO (and locks memory) for the guard's lifetime.
struct SchedGuard {
    restore: Option<(i32, libc::sched_param)>,
    _dma: Option<touchplan_runtime::rt::CpuDmaLatency>,
}

impl SchedGuard {
    fn enter(fifo: Option<u8>) -> anyhow::Result<Self> {
        // SAFETY: plain syscall, as cyclictest -m does.
        unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        // cyclictest holds /dev/cpu_dma_latency at 0 while it runs (no deep C-states); do the same
        // so that both measure the same machine state.
        let dma = touchplan_runtime::rt::CpuDmaLatency::hold(0).ok();
        let Some(p) = fifo else {
            return Ok(Self {
                restore: None,
                _dma: dma,
            });
        };
        // SAFETY: querying and setting this thread's scheduler; results checked.
        unsafe {
            let policy = libc::sched_getscheduler(0);
            let mut old: libc::sched_param = std::mem::zeroed();
            libc::sched_getparam(0, &mut old);
            let param = libc::sched_param {
                sched_priority: i32::from(p),
            };
            if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) != 0 {
                bail!(
                    "SCHED_FIFO {p}: {} (needs root or CAP_SYS_NICE)",
                    std::io::Error::last_os_error()
                );
            }
            Ok(Self {
                restore: Some((policy, old)),
                _dma: dma,
            })
        }
    }
}

impl Drop for SchedGuard {
    fn drop(&mut self) {
        if let Some((policy, param)) = self.restore {
            // SAFETY: restoring the previous scheduler of this thread.
            unsafe { libc::sched_setscheduler(0, policy, &param) };
        }
    }
}
