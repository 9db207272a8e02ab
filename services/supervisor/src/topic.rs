//! `touchplan topic list | echo NAME [-n N] | hz NAME | pub NAME JSON`: the services of a
//! namespace over the topic registry ([`touchplan_ipc::registry`]), JSON out and JSON in.
//!
//! A topic is named by its registry key (`joint_state`), its name below the namespace
//! (`ethercat/joint_state`) or its full name (`touchplan/ethercat/joint_state`). `echo` and
//! `hz` only open services that exist (they never create a stage's service) and say so at once
//! when one does not. `pub` reads one JSON object, strictly ([`touchplan_ipc::json`]: unknown
//! fields, wrong types, wrong lengths, unknown names are refused with the path of the value;
//! JSON has no NaN), and publishes it only on topics that admit external publishers
//! ([`touchplan_ipc::Producer::Any`]: goals, sim control, ...); the readers validate further (a
//! goal's acknowledgement is in `planner/status`).

use anyhow::{Context, bail};
use clap::Subcommand;
use std::io::Write as _;
use std::time::{Duration, Instant};
use touchplan_ipc::registry::{self, Open, TOPICS, TopicInfo};
use touchplan_ipc::{IoxNode, Namespace, Producer};
use touchplan_runtime::cli::CommonArgs;
use touchplan_runtime::signals;

/// `touchplan topic ...`.
#[derive(Subcommand, Debug)]
pub enum TopicCmd {
    /// Every topic of the registry: name, type, producer, QoS, and whether it is live.
    List {
        /// One JSON array instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Print the samples of a topic as JSON, one object per line.
    Echo {
        /// The topic (key, name below the namespace, or full name).
        name: String,
        /// Stop after this many samples.
        #[arg(short = 'n', long)]
        count: Option<u64>,
        /// Give up after this many seconds without the samples asked for.
        #[arg(long)]
        timeout: Option<f64>,
    },
    /// The rate of a topic, once a window.
    Hz {
        /// The topic (key, name below the namespace, or full name).
        name: String,
        /// Seconds per window.
        #[arg(long, default_value_t = 1.0)]
        window: f64,
        /// Stop after this many windows.
        #[arg(short = 'n', long)]
        count: Option<u64>,
    },
    /// Publish one sample given as JSON (only on topics that admit external publishers).
    Pub {
        /// The topic (key, name below the namespace, or full name).
        name: String,
        /// The sample as a JSON object (fields left out are zero; the header is stamped).
        json: String,
        /// Send it this many times.
        #[arg(long, default_value_t = 1)]
        times: u64,
        /// Seconds between two sends.
        #[arg(long, default_value_t = 0.1)]
        interval: f64,
        /// Seconds to keep the publisher after the last send, so that readers take it.
        #[arg(long, default_value_t = 0.5)]
        linger: f64,
    },
}

/// Runs `touchplan topic ...`.
pub fn run(common: &CommonArgs, cmd: &TopicCmd) -> anyhow::Result<()> {
    signals::block_termination_signals().context("blocking SIGTERM/SIGINT")?;
    let ns = common.namespace()?;
    let settings = touchplan_ipc::IoxSettings::from_env();
    let node = touchplan_runtime::create_node(&format!("topic-{}", std::process::id()), &settings)
        .context("creating the iceoryx2 node")?;
    match cmd {
        TopicCmd::List { json } => list(&node, &ns, *json),
        TopicCmd::Echo {
            name,
            count,
            timeout,
        } => echo(&node, &ns, find(name, &ns)?, *count, *timeout),
        TopicCmd::Hz {
            name,
            window,
            count,
        } => hz(&node, &ns, find(name, &ns)?, *window, *count),
        TopicCmd::Pub {
            name,
            json,
            times,
            interval,
            linger,
        } => publish(
            &node,
            &ns,
            find(name, &ns)?,
            json,
            *times,
            Duration::from_secs_f64(interval.max(0.0)),
            Duration::from_secs_f64(linger.max(0.0)),
        ),
    }
}

/// The registry topic named `name` in namespace `ns`.
pub fn find(name: &str, ns: &Namespace) -> anyhow::Result<&'static TopicInfo> {
    let prefix = format!("{}/", ns.as_str());
    let short = name.strip_prefix(&prefix).unwrap_or(name);
    registry::find(short).with_context(|| {
        let keys: Vec<&str> = TOPICS.iter().map(|t| t.key).collect();
        format!(
            "no topic {name:?} in the registry; the topics: {}",
            keys.join(", ")
        )
    })
}

fn producer(p: Producer) -> String {
    match p {
        Producer::Stage(s) => s.to_string(),
        Producer::Any => "any".to_string(),
    }
}

fn list(node: &IoxNode, ns: &Namespace, json: bool) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    for t in TOPICS {
        let status = t
            .status(node, ns)
            .with_context(|| format!("looking up {}", t.name(ns)))?;
        rows.push(serde_json::json!({
            "name": t.name(ns),
            "key": t.key,
            "type": t.type_name,
            "producer": producer(t.producer),
            "max_publishers": t.qos.max_publishers,
            "history": t.qos.history,
            "buffer": t.qos.subscriber_max_buffer,
            "exists": status.is_some(),
            "publishers": status.map(|s| s.publishers),
            "subscribers": status.map(|s| s.subscribers),
        }));
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    println!(
        "{:<40} {:<30} {:<10} {:>4} {:>4} {:>5}",
        "topic", "type", "producer", "pubs", "subs", "live"
    );
    for r in &rows {
        let n = |k: &str| r[k].as_u64().map_or("-".to_string(), |v| v.to_string());
        println!(
            "{:<40} {:<30} {:<10} {:>4} {:>4} {:>5}",
            r["name"].as_str().unwrap_or_default(),
            r["type"].as_str().unwrap_or_default(),
            r["producer"].as_str().unwrap_or_default(),
            n("publishers"),
            n("subscribers"),
            if r["exists"].as_bool() == Some(true) {
                "yes"
            } else {
                "no"
            }
        );
    }
    Ok(())
}

/// A subscriber on an existing service, or the error that says it does not exist.
fn subscribe(
    node: &IoxNode,
    ns: &Namespace,
    t: &'static TopicInfo,
) -> anyhow::Result<registry::DynSubscriber> {
    t.subscribe(node, ns, t.qos.subscriber_max_buffer, Open::Existing)
        .with_context(|| format!("opening {}", t.name(ns)))?
        .with_context(|| {
            format!(
                "service {} does not exist: is a pipeline running in namespace {ns}? \
                 (check --namespace, TOUCHPLAN_IOX2_ROOT and TOUCHPLAN_IOX2_PREFIX)",
                t.name(ns)
            )
        })
}

fn interrupted(fd: &std::os::fd::OwnedFd) -> bool {
    signals::read_signal(fd).is_some()
}

fn echo(
    node: &IoxNode,
    ns: &Namespace,
    t: &'static TopicInfo,
    count: Option<u64>,
    timeout: Option<f64>,
) -> anyhow::Result<()> {
    let sub = subscribe(node, ns, t)?;
    let sigfd = signals::termination_signalfd().context("signalfd")?;
    let deadline = timeout.map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    let mut out = std::io::stdout().lock();
    let mut buf = Vec::with_capacity(4096);
    let mut printed = 0u64;
    while count.is_none_or(|n| printed < n) {
        match sub.receive()? {
            Some(s) => {
                buf.clear();
                s.write_json(&mut buf)?;
                buf.push(b'\n');
                if out.write_all(&buf).is_err() {
                    return Ok(()); // the reader went away (a closed pipe)
                }
                printed += 1;
            }
            None => {
                out.flush().ok();
                if interrupted(&sigfd) {
                    break;
                }
                if deadline.is_some_and(|d| Instant::now() >= d) {
                    bail!(
                        "{}: {printed} of {} samples within {:.1} s",
                        t.name(ns),
                        count.map_or("the".to_string(), |n| n.to_string()),
                        timeout.unwrap_or_default()
                    );
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }
    out.flush().ok();
    Ok(())
}

fn hz(
    node: &IoxNode,
    ns: &Namespace,
    t: &'static TopicInfo,
    window: f64,
    count: Option<u64>,
) -> anyhow::Result<()> {
    let sub = subscribe(node, ns, t)?;
    let sigfd = signals::termination_signalfd().context("signalfd")?;
    let window = Duration::from_secs_f64(window.max(0.01));
    let mut windows = 0u64;
    while count.is_none_or(|n| windows < n) {
        let t0 = Instant::now();
        let (mut n, mut first, mut last) = (0u64, 0u64, 0u64);
        while t0.elapsed() < window {
            while let Some(s) = sub.receive()? {
                let p = s.header().t_produced_ns;
                if n == 0 {
                    first = p;
                }
                last = p;
                n += 1;
            }
            if interrupted(&sigfd) {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let received = n as f64 / t0.elapsed().as_secs_f64();
        let produced =
            (n > 1 && last > first).then(|| (n - 1) as f64 / ((last - first) as f64 / 1e9));
        println!(
            "{}",
            serde_json::json!({
                "topic": t.name(ns),
                "samples": n,
                "rate_hz": received,
                "producer_rate_hz": produced,
            })
        );
        windows += 1;
    }
    Ok(())
}

fn publish(
    node: &IoxNode,
    ns: &Namespace,
    t: &'static TopicInfo,
    text: &str,
    times: u64,
    interval: Duration,
    linger: Duration,
) -> anyhow::Result<()> {
    if !t.admits_external_publishers() {
        let open: Vec<&str> = TOPICS
            .iter()
            .filter(|t| t.admits_external_publishers())
            .map(|t| t.key)
            .collect();
        bail!(
            "{} is published by the {} stage only: refused (topics that admit external \
             publishers: {})",
            t.name(ns),
            producer(t.producer),
            open.join(", ")
        );
    }
    let value: serde_json::Value = serde_json::from_str(text)
        .with_context(|| format!("{}: the sample is not JSON", t.name(ns)))?;
    let sample = t
        .sample_from_json(&value)
        .with_context(|| format!("{}: bad {} sample", t.name(ns), t.type_name))?;
    if t.status(node, ns)?.is_none() {
        bail!(
            "service {} does not exist: is a pipeline running in namespace {ns}?",
            t.name(ns)
        );
    }
    let mut publisher = t
        .publisher(node, ns)
        .with_context(|| format!("publishing on {}", t.name(ns)))?;
    for i in 0..times {
        if i > 0 {
            std::thread::sleep(interval);
        }
        publisher.send(&sample)?;
    }
    eprintln!(
        "published {times} {} on {} ({} subscribers)",
        t.type_name,
        t.name(ns),
        publisher.subscribers()
    );
    std::thread::sleep(linger);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_are_found_by_key_suffix_and_full_name() {
        let ns = Namespace::new("robot1").expect("ns");
        let js = find("joint_state", &ns).expect("key");
        assert!(std::ptr::eq(
            find("ethercat/joint_state", &ns).expect("suffix"),
            js
        ));
        assert!(std::ptr::eq(
            find("robot1/ethercat/joint_state", &ns).expect("full"),
            js
        ));
        let e = find("nope", &ns).expect_err("unknown").to_string();
        assert!(
            e.contains("no topic \"nope\"") && e.contains("joint_state"),
            "{e}"
        );
    }
}
