//! The Zenoh bridge's counters under `touchplan status`: read from its `bridge/status` topic
//! (history 1, so a late reader gets the newest), only if the topic exists: the status command
//! never creates a stage's service, and a pipeline without a bridge shows nothing extra.

use std::io::Write;
use std::time::{Duration, Instant};
use touchplan_ipc::registry::{self, Open};
use touchplan_ipc::{BridgeStatus, IoxNode, Namespace, topics};

/// How long to wait for the newest status (the bridge publishes one every 100 ms).
pub const WAIT: Duration = Duration::from_millis(300);

/// The newest `bridge/status`, if a bridge publishes one in `ns`.
pub fn latest(node: &IoxNode, ns: &Namespace) -> Option<BridgeStatus> {
    let topic = registry::info(&topics::BRIDGE_STATUS)?;
    let sub = topic.subscribe(node, ns, 4, Open::Existing).ok()??;
    let t0 = Instant::now();
    let mut newest = None;
    while t0.elapsed() < WAIT {
        while let Ok(Some(s)) = sub.receive() {
            newest = s.get::<BridgeStatus>();
        }
        if newest.is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    newest
}

/// The bridge's lines of the status table (or one JSON line with `json`).
pub fn print(out: &mut impl Write, s: &BridgeStatus, json: bool) -> std::io::Result<()> {
    if json {
        let keys: Vec<String> = s
            .keys()
            .iter()
            .map(|k| {
                format!(
                    "{{\"key\":{:?},\"rate_hz\":{},\"published\":{},\"dropped\":{},\"skipped\":{}}}",
                    k.key_name(),
                    k.rate_hz,
                    k.published,
                    k.dropped,
                    k.skipped
                )
            })
            .collect();
        return writeln!(
            out,
            "{{\"bridge\":{{\"peers\":{},\"published\":{},\"dropped\":{},\"lost\":{},\"remote_writes\":{},\"rejected\":{},\"goals_relayed\":{},\"acks\":{},\"keys\":[{}]}}}}",
            s.peers,
            s.published,
            s.dropped,
            s.lost,
            s.remote_writes,
            s.rejected,
            s.goals_relayed,
            s.acks,
            keys.join(",")
        );
    }
    writeln!(
        out,
        "bridge: {} Zenoh peers, {} published, {} dropped, {} lost, remote writes {} ({} rejected), \
         goals relayed {}, acks {}",
        s.peers,
        s.published,
        s.dropped,
        s.lost,
        s.remote_writes,
        s.rejected,
        s.goals_relayed,
        s.acks
    )?;
    for k in s.keys() {
        let rate = if k.rate_hz > 0.0 {
            format!("{} Hz", k.rate_hz)
        } else {
            "every sample".into()
        };
        writeln!(
            out,
            "  {:<24} {:>12} {:>10} published {:>8} dropped {:>10} skipped",
            k.key_name(),
            rate,
            k.published,
            k.dropped,
            k.skipped
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use touchplan_ipc::{BridgeKey, write_text};

    fn status() -> BridgeStatus {
        let mut s = BridgeStatus {
            count: 1,
            peers: 2,
            published: 10,
            dropped: 3,
            rejected: 4,
            remote_writes: 5,
            ..Default::default()
        };
        let mut k = BridgeKey {
            rate_hz: 100.0,
            published: 10,
            dropped: 3,
            ..Default::default()
        };
        write_text(&mut k.name, "joint_state:json");
        s.keys[0] = k;
        s
    }

    #[test]
    fn the_counters_are_printed_per_key() {
        let mut out = Vec::new();
        print(&mut out, &status(), false).expect("write");
        let text = String::from_utf8(out).expect("utf8");
        assert!(text.contains("10 published, 3 dropped"), "{text}");
        assert!(text.contains("remote writes 5 (4 rejected)"), "{text}");
        assert!(text.contains("joint_state:json"), "{text}");
        let mut out = Vec::new();
        print(&mut out, &status(), true).expect("write");
        let v: serde_json::Value = serde_json::from_slice(&out).expect("JSON");
        assert_eq!(v["bridge"]["rejected"], 4);
        assert_eq!(v["bridge"]["keys"][0]["key"], "joint_state:json");
        assert_eq!(v["bridge"]["keys"][0]["dropped"], 3);
    }
}
