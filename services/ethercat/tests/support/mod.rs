//! Shared by the tests against the SubDevice emulator: the test robot (a 5-joint URDF), the
//! mixed topology of the issue (coupler, two drives, a two-axis drive, a fixed-PDO drive, an
//! I/O terminal) as a drive table and as emulator devices, the stage configuration, and an
//! in-process wire to an emulator thread.

#![allow(dead_code)]

pub mod veth;

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;
use touchplan_ecat_emu::bus::{Bus, Verdict};
use touchplan_ecat_emu::device::{DeviceSpec, TEST_VENDOR};
use touchplan_ecat_emu::runner::now_ns;
use touchplan_ethercat::backend::ethercrab::Wire;

/// Joints of the test robot.
pub const JOINTS: usize = 5;
/// Encoder counts per rad of every test drive.
pub const COUNTS: f64 = 10_000.0;

/// A chain of `n` revolute joints about z, 0.1 m apart, +-3 rad, 2 rad/s.
pub fn urdf(n: usize) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<robot name=\"test\">\n<link name=\"base_link\"/>\n",
    );
    let mut parent = "base_link".to_string();
    for i in 1..=n {
        let child = format!("link{i}");
        s += &format!(
            "<joint name=\"joint{i}\" type=\"revolute\"><parent link=\"{parent}\"/><child link=\"{child}\"/>\
             <origin xyz=\"0.1 0 0\" rpy=\"0 0 0\"/><axis xyz=\"0 0 1\"/>\
             <limit lower=\"-3.0\" upper=\"3.0\" effort=\"10\" velocity=\"2.0\"/></joint>\n<link name=\"{child}\"/>\n"
        );
        parent = child;
    }
    s += &format!(
        "<joint name=\"tip\" type=\"fixed\"><parent link=\"{parent}\"/><child link=\"tool0\"/><origin xyz=\"0.1 0 0\" rpy=\"0 0 0\"/></joint>\n<link name=\"tool0\"/>\n</robot>\n"
    );
    s
}

/// The emulated bus of the issue's topology.
pub fn devices() -> Vec<DeviceSpec> {
    let mut b = DeviceSpec::drive("EMU-DRIVE-B");
    b.has_abort_option = false; // 0x6007 is optional in CiA 402: this drive has none
    b.drift_ppm = 30.0;
    let mut a = DeviceSpec::drive("EMU-DRIVE-A");
    a.drift_ppm = -20.0;
    // the reference clock (the first with DC: the coupler) runs 50 ppm fast against the host:
    // the stage's cycle has to follow it
    let mut coupler = DeviceSpec::coupler("EMU-COUPLER");
    coupler.drift_ppm = 50.0;
    vec![
        coupler,
        a,
        b,
        DeviceSpec::drive("EMU-DRIVE-2AX").with_axes(2),
        DeviceSpec::drive("EMU-FIXED").fixed_pdo(),
        DeviceSpec::io("EMU-IO", 2),
    ]
}

/// The drive table of [`devices`].
pub fn drive_table(watchdog_ms: f64, dc: bool) -> String {
    let dc = if dc {
        "dc = { shift_ns = 300000 }\n"
    } else {
        ""
    };
    let v = TEST_VENDOR;
    format!(
        r#"
[[subdevice]]
name = "coupler"
kind = "coupler"
vendor_id = {v}
product_code = 0x1100
[[subdevice]]
name = "digital io"
kind = "io"
position = 5
input_bytes = 2
output_bytes = 2
io = [ {{ name = "io_in0", direction = "input", byte = 0 }}, {{ name = "io_in1_bit3", direction = "input", byte = 1, bit = 3 }} ]

[[drive]]
joint = "joint1"
bus_position = 0
counts_per_unit = {COUNTS}
sm_watchdog_ms = {watchdog_ms}
abort_connection_option = 1
subdevice = {{ position = 1 }}
{dc}
[[drive]]
joint = "joint2"
bus_position = 1
counts_per_unit = {COUNTS}
sm_watchdog_ms = {watchdog_ms}
subdevice = {{ vendor_id = {v}, product_code = 0x402, instance = 1 }}
{dc}
[[drive]]
joint = "joint3"
bus_position = 2
counts_per_unit = {COUNTS}
sign = -1
sm_watchdog_ms = {watchdog_ms}
abort_connection_option = 1
subdevice = {{ vendor_id = {v}, product_code = 0x10402 }}
{dc}
[[drive]]
joint = "joint4"
bus_position = 3
axis = 1
counts_per_unit = {COUNTS}
sm_watchdog_ms = {watchdog_ms}
abort_connection_option = 1
subdevice = {{ vendor_id = {v}, product_code = 0x10402 }}
{dc}
[[drive]]
joint = "joint5"
bus_position = 4
counts_per_unit = {COUNTS}
sm_watchdog_ms = {watchdog_ms}
subdevice = {{ position = 4 }}
[drive.pdo]
assignment = "fixed"
outputs = [ {{ index = 0x6040, bits = 16 }}, {{ index = 0x607A, bits = 32 }}, {{ index = 0x60FF, bits = 32 }}, {{ index = 0x6071, bits = 16 }}, {{ index = 0x6060, bits = 8 }} ]
inputs = [ {{ index = 0x6041, bits = 16 }}, {{ index = 0x6064, bits = 32 }}, {{ index = 0x606C, bits = 32 }}, {{ index = 0x6077, bits = 16 }}, {{ index = 0x6061, bits = 8 }}, {{ index = 0x603F, bits = 16 }} ]
"#
    )
}

/// Writes the URDF, the drive table and the stage configuration into `dir`; returns the
/// configuration's path.
pub fn write_config(dir: &Path, interface: &str, mode: &str, dc: bool, extra: &str) -> PathBuf {
    std::fs::create_dir_all(dir).expect("dir");
    let urdf_path = dir.join("robot.urdf");
    std::fs::write(&urdf_path, urdf(JOINTS)).expect("urdf");
    let drives = dir.join("drives.toml");
    std::fs::write(&drives, drive_table(50.0, dc)).expect("drives");
    let cfg = dir.join("ethercat.toml");
    // 200 ms unless `extra` says otherwise: the tests' stage runs without real-time priority
    let bus_lost = if extra.contains("bus_lost_ms") {
        ""
    } else {
        "bus_lost_ms = 200\n"
    };
    std::fs::write(
        &cfg,
        format!(
            r#"backend = "ethercrab"
cycle_period_us = 1000
mode = "{mode}"
miss_limit = 3
hold_ramp_s = 0.1
fault_reset_retries = 3
{bus_lost}drives = "{}"
{extra}
[robot]
urdf = "{}"
base_link = "base_link"
tip_link = "tool0"

[ethercrab]
interface = "{interface}"
startup_pdu_timeout_ms = 300
mailbox_timeout_ms = 1000
cycle_timeout_us = 900
reinit_interval_ms = 200
dc_static_sync_iterations = 200
dc_start_delay_ms = 50
dc_frame_phase_us = 0
"#,
            drives.display(),
            urdf_path.display()
        ),
    )
    .expect("config");
    cfg
}

/// Frame buffers that circulate between the two ends (so the main device's end allocates
/// nothing once warm: the backend's cyclic path can be checked for allocations).
#[derive(Default)]
pub struct Pool(Mutex<Vec<Vec<u8>>>);

impl Pool {
    fn with(n: usize) -> Arc<Self> {
        Arc::new(Self(Mutex::new(
            (0..n).map(|_| Vec::with_capacity(2048)).collect(),
        )))
    }
    fn take(&self) -> Vec<u8> {
        self.0
            .lock()
            .expect("pool")
            .pop()
            .unwrap_or_else(|| Vec::with_capacity(2048))
    }
    fn give(&self, mut v: Vec<u8>) {
        v.clear();
        self.0.lock().expect("pool").push(v);
    }
}

/// A queue of frames with a condition variable.
pub struct Queue {
    q: Mutex<VecDeque<Vec<u8>>>,
    cv: Condvar,
}

impl Default for Queue {
    fn default() -> Self {
        Self {
            q: Mutex::new(VecDeque::with_capacity(256)),
            cv: Condvar::new(),
        }
    }
}

impl Queue {
    fn push(&self, f: Vec<u8>) {
        self.q.lock().expect("queue").push_back(f);
        self.cv.notify_all();
    }
    fn pop(&self) -> Option<Vec<u8>> {
        self.q.lock().expect("queue").pop_front()
    }
    fn wait(&self, deadline_ns: u64) -> bool {
        let mut q = self.q.lock().expect("queue");
        loop {
            if !q.is_empty() {
                return true;
            }
            let now = now_ns();
            if now >= deadline_ns {
                return false;
            }
            q = self
                .cv
                .wait_timeout(q, Duration::from_nanos(deadline_ns - now))
                .expect("queue")
                .0;
        }
    }
}

/// The main device's end of an in-process wire.
pub struct MemWire {
    to_emu: Arc<Queue>,
    from_emu: Arc<Queue>,
    pool: Arc<Pool>,
}

impl Wire for MemWire {
    fn send(&self, frame: &[u8]) -> std::io::Result<()> {
        let mut v = self.pool.take();
        v.extend_from_slice(frame);
        self.to_emu.push(v);
        Ok(())
    }
    fn try_recv(&self, buf: &mut [u8]) -> std::io::Result<Option<usize>> {
        Ok(self.from_emu.pop().map(|f| {
            let n = f.len().min(buf.len());
            buf[..n].copy_from_slice(&f[..n]);
            self.pool.give(f);
            n
        }))
    }
    fn wait_readable(&self, deadline_ns: u64) -> std::io::Result<bool> {
        Ok(self.from_emu.wait(deadline_ns))
    }
}

/// An emulator thread on the other end of a [`MemWire`].
pub struct MemEmulator {
    /// The emulated bus (lock it to inject faults or read counters).
    pub bus: Arc<Mutex<Bus>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl MemEmulator {
    /// Starts the emulator; returns it and the wire to give the backend.
    pub fn start(specs: &[DeviceSpec]) -> (Self, MemWire) {
        let bus = Arc::new(Mutex::new(Bus::new(specs, now_ns())));
        let to_emu = Arc::new(Queue::default());
        let from_emu = Arc::new(Queue::default());
        let pool = Pool::with(256);
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (bus, to_emu, from_emu, stop) =
                (bus.clone(), to_emu.clone(), from_emu.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut held: Vec<(u64, Vec<u8>)> = Vec::new();
                while !stop.load(Ordering::Relaxed) {
                    let next = held.iter().map(|h| h.0).min().unwrap_or(u64::MAX);
                    let now = now_ns();
                    to_emu.wait(next.min(now + 1_000_000));
                    let now = now_ns();
                    held.retain(|(due, f)| {
                        if *due <= now {
                            from_emu.push(f.clone());
                            false
                        } else {
                            true
                        }
                    });
                    let mut b = bus.lock().expect("bus");
                    b.tick(now);
                    while let Some(mut f) = to_emu.pop() {
                        match b.process(&mut f, now_ns()) {
                            Verdict::Drop => {}
                            Verdict::Reply { delay_us: 0 } => from_emu.push(f),
                            Verdict::Reply { delay_us } => held.push((now + delay_us * 1000, f)),
                        }
                    }
                }
            })
        };
        (
            Self {
                bus,
                stop,
                thread: Some(thread),
            },
            MemWire {
                to_emu,
                from_emu,
                pool,
            },
        )
    }
}

impl Drop for MemEmulator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A temporary directory removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    /// `/tmp/<prefix>-<pid>-<n>`.
    pub fn new(prefix: &str) -> Self {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let p = std::env::temp_dir().join(format!(
            "{prefix}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("temp dir");
        Self(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
