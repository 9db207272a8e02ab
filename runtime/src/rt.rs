//! Real-time settings of a process: SCHED_FIFO priority, CPU affinity, mlockall.
//!
//! Each needs a capability on target (CAP_SYS_NICE for the first two, CAP_IPC_LOCK for the last);
//! a failure is an error the caller decides about (the supervisor's launch file says whether a
//! stage may run without them).

use serde::Deserialize;

/// Real-time settings, as in the launch and stage configuration files.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RtSettings {
    /// SCHED_FIFO priority 1..=99; none = the normal scheduler.
    #[serde(default)]
    pub fifo_priority: Option<u8>,
    /// CPUs to pin to; empty = no pinning.
    #[serde(default)]
    pub cpu_affinity: Vec<usize>,
    /// Lock all current and future memory (no page faults in the loop).
    #[serde(default)]
    pub mlockall: bool,
    /// Hold `/dev/cpu_dma_latency` at this many microseconds while the process runs (0 keeps
    /// the CPUs out of deep idle states, as cyclictest does); none = leave it.
    #[serde(default)]
    pub cpu_dma_latency_us: Option<u32>,
    /// Poll without blocking for up to this many microseconds before every blocking wait
    /// (`touchplan_runtime::waiter`, "The optional spin before blocking": its CPU cost); for stages
    /// on isolated CPUs only. Passed to a stage as `TOUCHPLAN_SPIN_US`; none or 0 = no spin.
    #[serde(default)]
    pub spin_us: Option<u32>,
}

/// Holds a `/dev/cpu_dma_latency` request while alive (the kernel drops it on close).
#[derive(Debug)]
pub struct CpuDmaLatency(#[allow(dead_code)] std::fs::File);

impl CpuDmaLatency {
    /// Requests a maximum wake-up latency of `us` microseconds from the CPU idle governor.
    pub fn hold(us: u32) -> std::io::Result<Self> {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")?;
        f.write_all(&us.to_ne_bytes())?;
        Ok(Self(f))
    }
}

/// Errors applying real-time settings.
#[derive(Debug, thiserror::Error)]
pub enum RtError {
    /// An invalid priority.
    #[error("fifo_priority {0} is out of range 1..=99")]
    Priority(u8),
    /// A system call failed (often: a missing capability).
    #[error("{what} failed: {source}")]
    Os {
        /// What was being set.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
}

impl RtSettings {
    /// Applies the settings to the calling process (thread for the priority). Keep the returned
    /// guard alive as long as the settings should hold.
    pub fn apply(&self) -> Result<RtGuard, RtError> {
        if let Some(p) = self.fifo_priority {
            if !(1..=99).contains(&p) {
                return Err(RtError::Priority(p));
            }
            let param = libc::sched_param {
                sched_priority: i32::from(p),
            };
            // SAFETY: valid param for pid 0 (this process).
            if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
                return Err(RtError::Os {
                    what: "sched_setscheduler(SCHED_FIFO)",
                    source: std::io::Error::last_os_error(),
                });
            }
        }
        if !self.cpu_affinity.is_empty() {
            // SAFETY: cpu_set_t manipulation on a local value.
            let rc = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_ZERO(&mut set);
                for &cpu in &self.cpu_affinity {
                    libc::CPU_SET(cpu, &mut set);
                }
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
            };
            if rc != 0 {
                return Err(RtError::Os {
                    what: "sched_setaffinity",
                    source: std::io::Error::last_os_error(),
                });
            }
        }
        if self.mlockall {
            // SAFETY: plain syscall.
            if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
                return Err(RtError::Os {
                    what: "mlockall",
                    source: std::io::Error::last_os_error(),
                });
            }
        }
        let dma = match self.cpu_dma_latency_us {
            Some(us) => Some(CpuDmaLatency::hold(us).map_err(|source| RtError::Os {
                what: "/dev/cpu_dma_latency",
                source,
            })?),
            None => None,
        };
        Ok(RtGuard { _dma: dma })
    }
}

/// Keeps what [`RtSettings::apply`] set up that lasts only while held (the CPU latency request).
#[derive(Debug)]
#[must_use = "dropping the guard releases the /dev/cpu_dma_latency request"]
pub struct RtGuard {
    _dma: Option<CpuDmaLatency>,
}

impl RtGuard {
    /// A guard that holds nothing.
    pub fn none() -> Self {
        Self { _dma: None }
    }
}
