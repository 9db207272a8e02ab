//! Round trip of one iceoryx2 hop beside a Unix-domain-socket baseline, same payload, same run.
//!
//! The initiator (this process) re-executes its own binary as `ping-responder` in the same
//! iceoryx2 configuration and namespace, and echoes messages with it over four transports, one
//! after the other, in this fixed order (both sides know it):
//!
//! 1. `iceoryx2_event`: publish on `<ns>/probe/ping`, notify `<ns>/probe/ping/event`; the
//!    responder sleeps in its listener, receives, publishes on `<ns>/probe/pong` and notifies
//!    `<ns>/probe/pong/event`, on which the initiator sleeps. The stages' way of waking up.
//!    The iceoryx2 listener's own wait (`Listener::timed_wait`).
//! 2. `iceoryx2_epoll`: the same, but each side sleeps in touchplan's epoll
//!    [`Waiter`](touchplan_ipc::Waiter) with the listener attached and drains it with
//!    `try_wait`: exactly how the stages wake up. (iceoryx2 0.10's `timed_wait` makes seven
//!    system calls per wake-up: fcntl x2, setsockopt, recvfrom, and after it fcntl x2, recvfrom;
//!    this path makes three: epoll_wait, recvfrom x2.)
//! 3. `iceoryx2_busy`: the same publish-subscribe services, both sides spinning on `receive`
//!    (no events, no system call): the lower bound of a shared-memory hop.
//! 4. `uds_stream`: a `socketpair(AF_UNIX, SOCK_STREAM)`, blocking `write`/`read`.
//! 5. `uds_dgram`: a `socketpair(AF_UNIX, SOCK_DGRAM)`, blocking `send`/`recv`.
//!
//! Every message carries a 24-byte header (sequence number, send time, length, flags) and
//! `payload` bytes. The iceoryx2 sample type is [`ProbePing<N>`] with the smallest capacity `N`
//! (a power of two, 64..=65536) that holds the payload; each side writes a whole sample per
//! message (`24 + N` bytes, at most twice the socket's), the sockets copy `24 + payload` bytes
//! through the kernel twice. Each transport runs `warmup` round trips, then `count` timed ones,
//! then a stop message that moves both sides to the next transport.

use crate::stats::{Summary, summarize};
use anyhow::{Context, bail};
use serde::Serialize;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::net::{UnixDatagram, UnixStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use touchplan_ipc::iceoryx2::port::listener::Listener;
use touchplan_ipc::iceoryx2::port::notifier::Notifier;
use touchplan_ipc::iceoryx2::port::publisher::Publisher as IoxPublisher;
use touchplan_ipc::iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use touchplan_ipc::iceoryx2::prelude::*;
use touchplan_ipc::{IoxNode, Namespace, Service, monotonic_ns};

/// One ping or pong message on iceoryx2, `N` payload bytes of capacity.
///
/// iceoryx2 type name: `touchplan.ProbePing.v1` (for every capacity; the capacity is part of
/// the type's size, which iceoryx2 checks too).
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("touchplan.ProbePing.v1")]
pub struct ProbePing<const N: usize> {
    /// Round-trip number (the pong echoes it).
    pub seq: u64,
    /// CLOCK_MONOTONIC when the ping was sent (ns).
    pub t_sent_ns: u64,
    /// Valid bytes in `data`.
    pub len: u32,
    /// [`STOP`]: the last message of a transport.
    pub flags: u32,
    /// Payload.
    pub data: [u8; N],
}

/// `flags` of the last message of a transport.
pub const STOP: u32 = 1;
/// Header bytes of every message (seq, t_sent_ns, len, flags).
pub const HEADER_BYTES: usize = 24;
/// Largest payload.
pub const MAX_PAYLOAD: usize = 65536;
/// File descriptor of the stream socket in the responder.
pub const STREAM_FD: RawFd = 3;
/// File descriptor of the datagram socket in the responder.
pub const DGRAM_FD: RawFd = 4;

/// The transports, in the order they run (the `name` keys of the JSON output).
pub const TRANSPORTS: [&str; 5] = [
    "iceoryx2_event",
    "iceoryx2_epoll",
    "iceoryx2_busy",
    "uds_stream",
    "uds_dgram",
];

/// How an iceoryx2 side waits for the next message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// `Listener::timed_wait`.
    Listener,
    /// touchplan's epoll `Waiter` + `Listener::try_wait`.
    Epoll,
    /// Spinning on `receive`.
    Busy,
}

const IOX_MODES: [(&str, Mode); 3] = [
    ("iceoryx2_event", Mode::Listener),
    ("iceoryx2_epoll", Mode::Epoll),
    ("iceoryx2_busy", Mode::Busy),
];

/// The iceoryx2 capacity used for `payload` bytes: the smallest power of two >= 64 that fits.
pub fn capacity_for(payload: usize) -> usize {
    payload.max(64).next_power_of_two()
}

static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP_REQUESTED.store(true, Ordering::Relaxed);
}

/// Installs SIGINT/SIGTERM handlers that make both sides end their loops cleanly.
pub fn install_stop_handlers() {
    // SAFETY: the handler only stores to an atomic (async-signal-safe).
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_signal as *const () as usize;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(libc::SIGINT, &sa, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &sa, std::ptr::null_mut());
    }
}

fn stop_requested() -> bool {
    STOP_REQUESTED.load(Ordering::Relaxed)
}

/// Options shared by both sides.
#[derive(Debug, Clone)]
pub struct PingOptions {
    /// Timed round trips per transport.
    pub count: usize,
    /// Untimed round trips first.
    pub warmup: usize,
    /// Payload bytes (after the 24-byte header).
    pub payload: usize,
    /// SCHED_FIFO priority of both sides.
    pub fifo: Option<u8>,
    /// CPU of the initiator and of the responder.
    pub cpus: Option<(usize, usize)>,
}

/// One transport's round trips.
#[derive(Debug, Clone, Serialize)]
pub struct TransportResult {
    /// Key, see [`TRANSPORTS`].
    pub name: String,
    /// Timed round trips.
    pub count: usize,
    /// Round-trip time percentiles (us).
    pub rtt_us: Summary,
    /// Why it did not run (then `count` is 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
}

/// The ratios asked for (each at p50).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Ratios {
    /// iceoryx2_event / uds_stream.
    pub event_over_uds_p50: Option<f64>,
    /// iceoryx2_epoll / uds_stream.
    pub epoll_over_uds_p50: Option<f64>,
    /// iceoryx2_busy / uds_stream.
    pub busy_over_uds_p50: Option<f64>,
    /// iceoryx2_event / uds_dgram.
    pub event_over_uds_dgram_p50: Option<f64>,
}

/// Everything `touchplan-probe ping` reports.
#[derive(Debug, Clone, Serialize)]
pub struct PingReport {
    /// Payload bytes per message.
    pub payload_bytes: usize,
    /// Bytes per socket message (header + payload).
    pub socket_message_bytes: usize,
    /// Bytes of one iceoryx2 sample (header + capacity).
    pub iceoryx2_sample_bytes: usize,
    /// Timed round trips per transport.
    pub count: usize,
    /// Untimed round trips per transport first.
    pub warmup: usize,
    /// SCHED_FIFO priority of both sides.
    pub fifo_priority: Option<u8>,
    /// CPUs of initiator and responder.
    pub cpus: Option<[usize; 2]>,
    /// Per transport, in [`TRANSPORTS`] order.
    pub transports: Vec<TransportResult>,
    /// Ratios at p50.
    pub ratios: Ratios,
}

fn rt_apply(fifo: Option<u8>, cpu: Option<usize>) -> anyhow::Result<touchplan_ipc::rt::RtGuard> {
    let rt = touchplan_ipc::rt::RtSettings {
        fifo_priority: fifo,
        cpu_affinity: cpu.into_iter().collect(),
        mlockall: fifo.is_some(),
        cpu_dma_latency_us: None,
    };
    rt.apply().context("applying --fifo/--cpu")
}

/// The iceoryx2 ports of one side.
struct IoxPorts<const N: usize> {
    _node: IoxNode,
    publisher: IoxPublisher<Service, ProbePing<N>, ()>,
    subscriber: IoxSubscriber<Service, ProbePing<N>, ()>,
    notifier: Notifier<Service>,
    listener: Listener<Service>,
    waiter: std::cell::RefCell<touchplan_ipc::Waiter>,
}

fn iox<T: std::fmt::Debug>(what: &str, name: &str) -> impl FnOnce(T) -> anyhow::Error {
    let m = format!("{what} {name}");
    move |e| anyhow::anyhow!("{m}: {e:?}")
}

impl<const N: usize> IoxPorts<N> {
    /// Ports of the initiator (`initiator = true`: publishes ping, subscribes pong) or the
    /// responder (the other way round).
    fn open(ns: &Namespace, initiator: bool) -> anyhow::Result<Self> {
        let settings = touchplan_ipc::IoxSettings::from_env();
        let node = touchplan_ipc::create_node(
            if initiator {
                "probe-ping"
            } else {
                "probe-pong"
            },
            &settings,
        )
        .context("creating the node")?;
        let ping = ns.join("probe/ping");
        let pong = ns.join("probe/pong");
        let (out, inp) = if initiator {
            (&ping, &pong)
        } else {
            (&pong, &ping)
        };
        let pubsub = |name: &str| {
            let sn = ServiceName::new(name).map_err(iox("service name", name))?;
            node.service_builder(&sn)
                .publish_subscribe::<ProbePing<N>>()
                .max_publishers(1)
                .max_subscribers(1)
                .history_size(0)
                .subscriber_max_buffer_size(4)
                .enable_safe_overflow(true)
                .open_or_create()
                .map_err(iox("cannot open", name))
        };
        let event = |name: &str| {
            let name = format!("{name}/event");
            let sn = ServiceName::new(&name).map_err(iox("service name", &name))?;
            node.service_builder(&sn)
                .event()
                .max_notifiers(1)
                .max_listeners(1)
                .open_or_create()
                .map_err(iox("cannot open", &name))
        };
        let publisher = pubsub(out)?
            .publisher_builder()
            .create()
            .map_err(iox("publisher on", out))?;
        let subscriber = pubsub(inp)?
            .subscriber_builder()
            .buffer_size(4)
            .create()
            .map_err(iox("subscriber on", inp))?;
        let notifier = event(out)?
            .notifier_builder()
            .create()
            .map_err(iox("notifier on", out))?;
        let listener = event(inp)?
            .listener_builder()
            .create()
            .map_err(iox("listener on", inp))?;
        let mut waiter = touchplan_ipc::Waiter::without_signals().context("epoll waiter")?;
        waiter.attach(&listener).context("attaching the listener")?;
        Ok(Self {
            _node: node,
            publisher,
            subscriber,
            notifier,
            listener,
            waiter: std::cell::RefCell::new(waiter),
        })
    }

    fn send(&self, msg: &ProbePing<N>, notify: bool) -> anyhow::Result<()> {
        let s = self
            .publisher
            .loan_uninit()
            .map_err(|e| anyhow::anyhow!("loan: {e:?}"))?;
        s.write_payload(*msg)
            .send()
            .map_err(|e| anyhow::anyhow!("send: {e:?}"))?;
        if notify {
            self.notifier
                .notify()
                .map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
        }
        Ok(())
    }

    /// Receives the next message, waiting as `mode` says. `None` when `timeout` passed or a
    /// stop was requested.
    fn recv(&self, mode: Mode, timeout: Duration) -> anyhow::Result<Option<ProbePing<N>>> {
        let t0 = Instant::now();
        let mut spins = 0u32;
        loop {
            if let Some(s) = self
                .subscriber
                .receive()
                .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
            {
                return Ok(Some(*s.payload()));
            }
            if mode == Mode::Epoll {
                let deadline = monotonic_ns() + 100_000_000;
                match self.waiter.borrow_mut().wait(Some(deadline))? {
                    touchplan_ipc::Wake::Ready(_) => {
                        self.listener
                            .try_wait(|_| {})
                            .map_err(|e| anyhow::anyhow!("listener try_wait: {e:?}"))?;
                    }
                    _ => {
                        if stop_requested() || t0.elapsed() >= timeout {
                            return Ok(None);
                        }
                    }
                }
            } else if mode == Mode::Listener {
                self.listener
                    .timed_wait(|_| {}, Duration::from_millis(100))
                    .map_err(|e| anyhow::anyhow!("listener wait: {e:?}"))?;
                if stop_requested() || t0.elapsed() >= timeout {
                    return Ok(None);
                }
            } else {
                std::hint::spin_loop();
                spins = spins.wrapping_add(1);
                if spins & 4095 == 0 && (stop_requested() || t0.elapsed() >= timeout) {
                    return Ok(None);
                }
            }
        }
    }
}

/// Reads exactly `buf.len()` bytes from a stream with a read timeout set, retrying on timeouts
/// until `deadline` or a stop request.
fn read_full(s: &mut UnixStream, buf: &mut [u8], patience: Duration) -> anyhow::Result<bool> {
    let t0 = Instant::now();
    let mut got = 0;
    while got < buf.len() {
        match s.read(&mut buf[got..]) {
            Ok(0) => bail!("the peer closed the stream socket"),
            Ok(n) => got += n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                if stop_requested() || t0.elapsed() >= patience {
                    return Ok(false);
                }
            }
            Err(e) => return Err(e).context("reading the stream socket"),
        }
    }
    Ok(true)
}

fn recv_dgram(
    s: &UnixDatagram,
    buf: &mut [u8],
    patience: Duration,
) -> anyhow::Result<Option<usize>> {
    let t0 = Instant::now();
    loop {
        match s.recv(buf) {
            Ok(n) => return Ok(Some(n)),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                if stop_requested() || t0.elapsed() >= patience {
                    return Ok(None);
                }
            }
            Err(e) => return Err(e).context("receiving on the datagram socket"),
        }
    }
}

fn put_header(buf: &mut [u8], seq: u64, t: u64, len: u32, flags: u32) {
    buf[0..8].copy_from_slice(&seq.to_ne_bytes());
    buf[8..16].copy_from_slice(&t.to_ne_bytes());
    buf[16..20].copy_from_slice(&len.to_ne_bytes());
    buf[20..24].copy_from_slice(&flags.to_ne_bytes());
}

fn header_of(buf: &[u8]) -> (u64, u32) {
    let seq = u64::from_ne_bytes(buf[0..8].try_into().expect("8 bytes"));
    let flags = u32::from_ne_bytes(buf[20..24].try_into().expect("4 bytes"));
    (seq, flags)
}

/// How long a side waits for its peer before giving up.
const PATIENCE: Duration = Duration::from_secs(5);

// ---------------------------------------------------------------------------------------------
// Initiator

/// The responder process: terminated (SIGTERM, then SIGKILL) when dropped, however the run ends.
struct Responder(Option<std::process::Child>);

impl Responder {
    fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let child = self.0.as_mut()?;
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if let Ok(Some(st)) = child.try_wait() {
                self.0 = None;
                return Some(st);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        None
    }
}

impl Drop for Responder {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_ref() {
            // SAFETY: signalling our own child.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
        if self.wait_exit(Duration::from_secs(2)).is_none()
            && let Some(mut c) = self.0.take()
        {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn socketpair(kind: libc::c_int) -> anyhow::Result<(OwnedFd, OwnedFd)> {
    let mut fds = [0; 2];
    // SAFETY: valid array of two ints.
    let rc = unsafe {
        libc::socketpair(
            libc::AF_UNIX,
            kind | libc::SOCK_CLOEXEC,
            0,
            fds.as_mut_ptr(),
        )
    };
    if rc != 0 {
        return Err(std::io::Error::last_os_error()).context("socketpair");
    }
    // SAFETY: fresh descriptors.
    Ok(unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) })
}

fn dup_high(fd: &OwnedFd) -> anyhow::Result<OwnedFd> {
    // SAFETY: duplicating a descriptor we own; the result is checked.
    let n = unsafe { libc::fcntl(fd.as_raw_fd(), libc::F_DUPFD_CLOEXEC, 10) };
    if n < 0 {
        return Err(std::io::Error::last_os_error()).context("fcntl(F_DUPFD_CLOEXEC)");
    }
    // SAFETY: fresh descriptor.
    Ok(unsafe { OwnedFd::from_raw_fd(n) })
}

/// Whether busy polling must be skipped (both sides would spin on one CPU).
fn busy_skip_reason(opts: &PingOptions) -> Option<String> {
    // SAFETY: plain query.
    let cpus = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if cpus < 2 {
        return Some("one CPU: two spinning processes would take turns by time slice".into());
    }
    if let Some((a, b)) = opts.cpus
        && a == b
    {
        return Some(format!(
            "both sides on CPU {a}: two spinning processes would take turns by time slice"
        ));
    }
    None
}

/// Runs the whole comparison (spawns the responder from `exe`).
pub fn run(
    ns: &Namespace,
    exe: &std::path::Path,
    opts: &PingOptions,
) -> anyhow::Result<PingReport> {
    if opts.payload > MAX_PAYLOAD {
        bail!("--payload {} is larger than {MAX_PAYLOAD}", opts.payload);
    }
    if opts.count == 0 {
        bail!("--count must be at least 1");
    }
    let cap = capacity_for(opts.payload);
    macro_rules! dispatch {
        ($($n:literal),*) => {
            match cap {
                $( $n => run_n::<$n>(ns, exe, opts), )*
                _ => bail!("no capacity for payload {}", opts.payload),
            }
        };
    }
    dispatch!(
        64, 128, 256, 512, 1024, 2048, 4096, 8192, 16384, 32768, 65536
    )
}

fn run_n<const N: usize>(
    ns: &Namespace,
    exe: &std::path::Path,
    opts: &PingOptions,
) -> anyhow::Result<PingReport> {
    install_stop_handlers();
    let ports = IoxPorts::<N>::open(ns, true).context("opening the ping services")?;
    let (stream_mine, stream_theirs) = socketpair(libc::SOCK_STREAM)?;
    let (dgram_mine, dgram_theirs) = socketpair(libc::SOCK_DGRAM)?;
    let busy_skip = busy_skip_reason(opts);

    let mut cmd = std::process::Command::new(exe);
    cmd.arg("ping-responder")
        .arg("--namespace")
        .arg(ns.as_str())
        .arg("--payload")
        .arg(opts.payload.to_string());
    if let Some(p) = opts.fifo {
        cmd.arg("--fifo").arg(p.to_string());
    }
    if let Some((_, b)) = opts.cpus {
        cmd.arg("--cpu").arg(b.to_string());
    }
    if busy_skip.is_some() {
        cmd.arg("--skip-busy");
    }
    // Copies numbered 10 and up, so that dup2 to 3 and 4 below never meets one of them.
    let stream_theirs = dup_high(&stream_theirs)?;
    let dgram_theirs = dup_high(&dgram_theirs)?;
    let (s_fd, d_fd) = (stream_theirs.as_raw_fd(), dgram_theirs.as_raw_fd());
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(move || {
            // dup2 clears close-on-exec on the new descriptors.
            if libc::dup2(s_fd, STREAM_FD) < 0 || libc::dup2(d_fd, DGRAM_FD) < 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The responder ends when we do, however we end.
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            let mut set: libc::sigset_t = std::mem::zeroed();
            libc::sigemptyset(&mut set);
            libc::sigaddset(&mut set, libc::SIGTERM);
            libc::sigaddset(&mut set, libc::SIGINT);
            libc::pthread_sigmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut());
            Ok(())
        });
    }
    let mut responder = Responder(Some(cmd.spawn().context("starting the responder")?));
    drop(stream_theirs);
    drop(dgram_theirs);
    let mut stream = UnixStream::from(stream_mine);
    let dgram = UnixDatagram::from(dgram_mine);
    stream.set_read_timeout(Some(Duration::from_millis(100)))?;
    dgram.set_read_timeout(Some(Duration::from_millis(100)))?;

    // The responder says it is ready (its ports exist) with one byte on the stream.
    let mut ready = [0u8; 1];
    if !read_full(&mut stream, &mut ready, Duration::from_secs(20))? {
        bail!("the responder did not get ready within 20 s");
    }
    let _rt = rt_apply(opts.fifo, opts.cpus.map(|c| c.0))?;

    let mut results = Vec::new();
    let mut samples = Vec::with_capacity(opts.count);
    let mut msg = ProbePing::<N> {
        seq: 0,
        t_sent_ns: 0,
        len: opts.payload as u32,
        flags: 0,
        data: [0; N],
    };
    for (i, b) in msg.data[..opts.payload].iter_mut().enumerate() {
        *b = i as u8;
    }
    let total = opts.warmup + opts.count;

    // 1 to 3: iceoryx2 with events (two ways to wait), then busy polling.
    for (name, mode) in IOX_MODES {
        let event = mode != Mode::Busy;
        if !event && let Some(why) = &busy_skip {
            results.push(TransportResult {
                name: name.into(),
                count: 0,
                rtt_us: Summary::default(),
                skipped: Some(why.clone()),
            });
            continue;
        }
        samples.clear();
        for seq in 0..=total as u64 {
            msg.seq = seq;
            msg.flags = if seq == total as u64 { STOP } else { 0 };
            let t0 = monotonic_ns();
            msg.t_sent_ns = t0;
            ports.send(&msg, event)?;
            let pong = ports
                .recv(mode, PATIENCE)?
                .with_context(|| format!("{name}: no pong for round trip {seq}"))?;
            let t1 = monotonic_ns();
            if pong.seq != seq || pong.len != msg.len {
                bail!(
                    "{name}: pong {} (len {}) for ping {seq}",
                    pong.seq,
                    pong.len
                );
            }
            if seq >= opts.warmup as u64 && seq < total as u64 {
                samples.push((t1 - t0) as f64 / 1e3);
            }
        }
        results.push(TransportResult {
            name: name.into(),
            count: samples.len(),
            rtt_us: summarize(&samples),
            skipped: None,
        });
    }

    // 4: stream socket.
    let len = HEADER_BYTES + opts.payload;
    let mut out = vec![0u8; len];
    let mut back = vec![0u8; len.max(HEADER_BYTES + 1)];
    out[HEADER_BYTES..].copy_from_slice(&msg.data[..opts.payload]);
    samples.clear();
    for seq in 0..=total as u64 {
        let flags = if seq == total as u64 { STOP } else { 0 };
        let t0 = monotonic_ns();
        put_header(&mut out, seq, t0, opts.payload as u32, flags);
        stream.write_all(&out).context("uds_stream: write")?;
        if !read_full(&mut stream, &mut back[..len], PATIENCE)? {
            bail!("uds_stream: no answer for round trip {seq}");
        }
        let t1 = monotonic_ns();
        if header_of(&back).0 != seq {
            bail!("uds_stream: answer {} for {seq}", header_of(&back).0);
        }
        if seq >= opts.warmup as u64 && seq < total as u64 {
            samples.push((t1 - t0) as f64 / 1e3);
        }
    }
    results.push(TransportResult {
        name: "uds_stream".into(),
        count: samples.len(),
        rtt_us: summarize(&samples),
        skipped: None,
    });

    // 5: datagram socket.
    samples.clear();
    for seq in 0..=total as u64 {
        let flags = if seq == total as u64 { STOP } else { 0 };
        let t0 = monotonic_ns();
        put_header(&mut out, seq, t0, opts.payload as u32, flags);
        dgram.send(&out).context("uds_dgram: send")?;
        let n = recv_dgram(&dgram, &mut back, PATIENCE)?
            .with_context(|| format!("uds_dgram: no answer for round trip {seq}"))?;
        let t1 = monotonic_ns();
        if n != len || header_of(&back).0 != seq {
            bail!(
                "uds_dgram: answer {} ({n} bytes) for {seq}",
                header_of(&back).0
            );
        }
        if seq >= opts.warmup as u64 && seq < total as u64 {
            samples.push((t1 - t0) as f64 / 1e3);
        }
    }
    results.push(TransportResult {
        name: "uds_dgram".into(),
        count: samples.len(),
        rtt_us: summarize(&samples),
        skipped: None,
    });
    drop(_rt);

    match responder.wait_exit(Duration::from_secs(5)) {
        Some(st) if st.success() => {}
        Some(st) => bail!("the responder ended with {st}"),
        None => bail!("the responder did not exit after the last transport"),
    }

    let p50 = |name: &str| {
        results
            .iter()
            .find(|r| r.name == name && r.count > 0)
            .map(|r| r.rtt_us.p50)
    };
    let ratio = |a: &str, b: &str| match (p50(a), p50(b)) {
        (Some(x), Some(y)) if y > 0.0 => Some(x / y),
        _ => None,
    };
    Ok(PingReport {
        payload_bytes: opts.payload,
        socket_message_bytes: len,
        iceoryx2_sample_bytes: std::mem::size_of::<ProbePing<N>>(),
        count: opts.count,
        warmup: opts.warmup,
        fifo_priority: opts.fifo,
        cpus: opts.cpus.map(|(a, b)| [a, b]),
        ratios: Ratios {
            event_over_uds_p50: ratio("iceoryx2_event", "uds_stream"),
            epoll_over_uds_p50: ratio("iceoryx2_epoll", "uds_stream"),
            busy_over_uds_p50: ratio("iceoryx2_busy", "uds_stream"),
            event_over_uds_dgram_p50: ratio("iceoryx2_event", "uds_dgram"),
        },
        transports: results,
    })
}

// ---------------------------------------------------------------------------------------------
// Responder

/// The responder side (hidden subcommand `ping-responder`): echoes until each transport's stop
/// message, in [`TRANSPORTS`] order, then exits. Expects the stream socket on fd [`STREAM_FD`]
/// and the datagram socket on fd [`DGRAM_FD`].
pub fn respond(
    ns: &Namespace,
    payload: usize,
    fifo: Option<u8>,
    cpu: Option<usize>,
    skip_busy: bool,
) -> anyhow::Result<()> {
    let cap = capacity_for(payload);
    macro_rules! dispatch {
        ($($n:literal),*) => {
            match cap {
                $( $n => respond_n::<$n>(ns, payload, fifo, cpu, skip_busy), )*
                _ => bail!("no capacity for payload {payload}"),
            }
        };
    }
    dispatch!(
        64, 128, 256, 512, 1024, 2048, 4096, 8192, 16384, 32768, 65536
    )
}

fn respond_n<const N: usize>(
    ns: &Namespace,
    payload: usize,
    fifo: Option<u8>,
    cpu: Option<usize>,
    skip_busy: bool,
) -> anyhow::Result<()> {
    install_stop_handlers();
    // SAFETY: the initiator placed the sockets on these descriptors for us alone.
    let (mut stream, dgram) = unsafe {
        (
            UnixStream::from_raw_fd(STREAM_FD),
            UnixDatagram::from_raw_fd(DGRAM_FD),
        )
    };
    stream.set_read_timeout(Some(Duration::from_millis(100)))?;
    dgram.set_read_timeout(Some(Duration::from_millis(100)))?;
    let ports = IoxPorts::<N>::open(ns, false).context("opening the pong services")?;
    let _rt = rt_apply(fifo, cpu)?;
    stream.write_all(b"R").context("signalling ready")?;

    for (_, mode) in IOX_MODES {
        let event = mode != Mode::Busy;
        if !event && skip_busy {
            continue;
        }
        loop {
            let Some(ping) = ports.recv(mode, PATIENCE)? else {
                bail!("no ping within {PATIENCE:?} (or stopped)");
            };
            ports.send(&ping, event)?;
            if ping.flags & STOP != 0 {
                break;
            }
        }
    }
    let len = HEADER_BYTES + payload;
    let mut buf = vec![0u8; len.max(HEADER_BYTES + 1)];
    loop {
        if !read_full(&mut stream, &mut buf[..len], PATIENCE)? {
            bail!("uds_stream: no ping within {PATIENCE:?} (or stopped)");
        }
        stream.write_all(&buf[..len]).context("uds_stream: write")?;
        if header_of(&buf).1 & STOP != 0 {
            break;
        }
    }
    loop {
        let n = recv_dgram(&dgram, &mut buf, PATIENCE)?
            .with_context(|| format!("uds_dgram: no ping within {PATIENCE:?} (or stopped)"))?;
        dgram.send(&buf[..n]).context("uds_dgram: send")?;
        if header_of(&buf).1 & STOP != 0 {
            break;
        }
    }
    Ok(())
}

/// Prints the report as a table.
pub fn print_table(r: &PingReport) {
    println!(
        "round trips: {} per transport after {} warm-up, payload {} bytes (socket message {} bytes, iceoryx2 sample {} bytes), fifo {}, cpus {}",
        r.count,
        r.warmup,
        r.payload_bytes,
        r.socket_message_bytes,
        r.iceoryx2_sample_bytes,
        r.fifo_priority.map_or("none".into(), |p| p.to_string()),
        r.cpus
            .map_or("any".into(), |c| format!("{},{}", c[0], c[1])),
    );
    println!(
        "{:<16} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "transport", "count", "p50 us", "p90", "p99", "p99.9", "max"
    );
    for t in &r.transports {
        if let Some(why) = &t.skipped {
            println!("{:<16} skipped: {why}", t.name);
            continue;
        }
        let s = &t.rtt_us;
        println!(
            "{:<16} {:>7} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.1}",
            t.name, t.count, s.p50, s.p90, s.p99, s.p999, s.max
        );
    }
    let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
    println!(
        "p50 ratios: iceoryx2_event/uds_stream {}, iceoryx2_epoll/uds_stream {}, iceoryx2_busy/uds_stream {}, iceoryx2_event/uds_dgram {}",
        f(r.ratios.event_over_uds_p50),
        f(r.ratios.epoll_over_uds_p50),
        f(r.ratios.busy_over_uds_p50),
        f(r.ratios.event_over_uds_dgram_p50)
    );
}
