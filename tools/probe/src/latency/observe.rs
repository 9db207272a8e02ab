//! The observer: subscribers on every topic of the registry, drained on a timer, fed to the
//! [`Matcher`].

use super::HEADLINE;
use super::matcher::Matcher;
use super::report::LatencyReport;

/// Options of [`observe`].
#[derive(Debug, Clone)]
pub struct ObserveOptions {
    /// Stop after this long; `None`: until SIGINT/SIGTERM.
    pub duration: Option<std::time::Duration>,
    /// How often the subscribers are drained.
    pub poll: std::time::Duration,
    /// Wait at most this long for the namespace to have a joint state service.
    pub wait_for: std::time::Duration,
    /// Print a summary line to stderr every second.
    pub progress: bool,
}

impl Default for ObserveOptions {
    fn default() -> Self {
        Self {
            duration: None,
            poll: std::time::Duration::from_micros(500),
            wait_for: std::time::Duration::from_secs(10),
            progress: true,
        }
    }
}

fn service_exists(
    name: &str,
    config: &touchplan_ipc::iceoryx2::config::Config,
) -> anyhow::Result<bool> {
    use touchplan_ipc::iceoryx2::prelude::{MessagingPattern, ServiceName};
    use touchplan_ipc::iceoryx2::service::Service as _;
    let sn = ServiceName::new(name).map_err(|e| anyhow::anyhow!("service name {name}: {e:?}"))?;
    touchplan_ipc::Service::does_exist(&sn, config, MessagingPattern::PublishSubscribe)
        .map_err(|e| anyhow::anyhow!("looking up {name}: {e:?}"))
}

/// Observes namespace `ns` as a pure subscriber and returns the report. Termination signals
/// must be blocked by the caller ([`touchplan_runtime::signals::block_termination_signals`], first
/// thing in `main`); SIGINT/SIGTERM end the observation early with a report.
pub fn observe(
    ns: &touchplan_ipc::Namespace,
    settings: &touchplan_ipc::IoxSettings,
    opts: &ObserveOptions,
) -> anyhow::Result<LatencyReport> {
    use anyhow::Context;
    use touchplan_ipc::registry::{Open, TOPIC_COUNT, TOPICS};
    use touchplan_ipc::{monotonic_ns, topics};
    use touchplan_runtime::{PeriodicTimer, Waiter, Wake};

    let mut waiter = Waiter::new().context("creating the waiter")?;
    // The namespace must be live: the ethercat stage's joint state service exists. The observer
    // then opens every topic (open_or_create: a missing stage's service is created with the
    // contract's QoS and removed again with the observer's node).
    let config = settings.config().context("iceoryx2 configuration")?;
    let js_name = topics::JOINT_STATE.name(ns);
    let t_wait = std::time::Instant::now();
    while !service_exists(&js_name, &config)? {
        if t_wait.elapsed() >= opts.wait_for {
            anyhow::bail!(
                "no live pipeline in namespace {ns}: service {js_name} does not exist after {:.1} s \
                 (check --namespace, TOUCHPLAN_IOX2_ROOT and TOUCHPLAN_IOX2_PREFIX)",
                opts.wait_for.as_secs_f64()
            );
        }
        if let Wake::Terminate(_) = waiter.wait(Some(monotonic_ns() + 50_000_000))? {
            anyhow::bail!("interrupted while waiting for namespace {ns}");
        }
    }
    let node =
        touchplan_runtime::create_node("probe", settings).context("creating the probe node")?;
    // Every topic of the registry, with the largest buffer its QoS allows (clamped).
    let mut subs = Vec::with_capacity(TOPICS.len());
    for t in TOPICS {
        let sub = t
            .subscribe(&node, ns, 256, Open::OrCreate)?
            .with_context(|| format!("{} did not open", t.name(ns)))?;
        subs.push((t.index(), sub));
    }
    let names: Vec<String> = TOPICS.iter().map(|t| t.name(ns)).collect();

    let timer = PeriodicTimer::new(opts.poll).context("poll timer")?;
    let token = waiter.attach(&timer)?;
    let start = monotonic_ns();
    let end = opts.duration.map(|d| start + d.as_nanos() as u64);
    let mut m = Matcher::new(start);
    let mut next_report = start + 1_000_000_000;
    let mut last_counts = [0u64; TOPIC_COUNT];
    let [js, pdo, _, tac, cf, jc] = m.pipeline_topics();
    let mut last_misses = 0u64;
    loop {
        match waiter.wait(end)? {
            Wake::Terminate(_) | Wake::Deadline => break,
            Wake::Ready(r) if r.contains(token) => {
                timer.try_tick()?;
            }
            Wake::Ready(_) => {}
        }
        for (index, sub) in &subs {
            while let Some(s) = sub.receive()? {
                m.sample(*index, &s);
            }
        }
        m.advance();
        let now = monotonic_ns();
        if now >= next_report {
            next_report += 1_000_000_000;
            for e in m.stages_mut() {
                e.refresh_rss();
            }
            if opts.progress {
                let rate = |i: usize| m.topics[i].count - last_counts[i];
                let h = m.headline();
                let misses = m.joint_state_misses();
                eprintln!(
                    "[{:>5.1} s] Hz: js {} pdo {} tactile {} cf {} jc {} | {HEADLINE} p99 {:.1} us max {:.1} us (n {}) | gaps {} | misses +{}",
                    (now - start) as f64 / 1e9,
                    rate(js),
                    rate(pdo),
                    rate(tac),
                    rate(cf),
                    rate(jc),
                    h.percentile(0.99) / 1e3,
                    h.max() as f64 / 1e3,
                    h.count(),
                    m.topics.iter().map(|t| t.gaps).sum::<u64>(),
                    misses - last_misses,
                );
                last_misses = misses;
                for (i, c) in last_counts.iter_mut().enumerate() {
                    *c = m.topics[i].count;
                }
            }
        }
        if end.is_some_and(|e| now >= e) {
            break;
        }
    }
    let stop = monotonic_ns();
    m.finish();
    for e in m.stages_mut() {
        e.refresh_rss();
    }
    Ok(m.report(
        ns.as_str(),
        (stop - start) as f64 / 1e9,
        opts.poll.as_micros() as u64,
        |i| names[i].clone(),
    ))
}
