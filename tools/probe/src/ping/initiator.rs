//! The initiator: spawns the responder, runs every transport in order, summarizes.

use super::ports::IoxPorts;
use super::sockets::*;
use super::*;

/// The responder process: terminated (SIGTERM, then SIGKILL) when dropped, however the run ends.
pub(super) struct Responder(Option<std::process::Child>);

impl Responder {
    pub(super) fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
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

/// Whether busy polling must be skipped (both sides would spin on one CPU).
pub(super) fn busy_skip_reason(opts: &PingOptions) -> Option<String> {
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

pub(super) fn run_n<const N: usize>(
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
