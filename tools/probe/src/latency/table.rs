//! The latency report as a table.

use super::report::{LatencyReport, LatencyStats};

/// Prints the report as a table.
pub fn print_table(r: &LatencyReport) {
    let f = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
    println!(
        "namespace {}: {:.1} s observed, polled every {} us; all latencies in us",
        r.namespace, r.duration_s, r.poll_us
    );
    println!(
        "{:<36} {:<9} {:>8} {:>9} {:>9} {:>9} {:>9}",
        "hop", "stage", "count", "p50", "p99", "p99.9", "max"
    );
    let row = |l: &LatencyStats, mark: &str| {
        println!(
            "{:<36} {:<9} {:>8} {:>9} {:>9} {:>9} {:>9}{mark}",
            l.name,
            l.stage.as_deref().unwrap_or(""),
            l.count,
            f(l.p50_us),
            f(l.p99_us),
            f(l.p999_us),
            f(l.max_us)
        )
    };
    for l in &r.hops {
        row(l, "");
    }
    println!("end to end (from the tick of cycle k):");
    for l in &r.end_to_end {
        row(
            l,
            if l.name == r.headline {
                "  <- headline"
            } else {
                ""
            },
        );
    }
    row(&r.tactile_age, "  (age, not a hop)");
    row(&r.force_age, "  (age at use, not a hop)");
    let [l0, l1, l2, l3, stale] = r.force_lag;
    println!(
        "planner steps by their contact force's lag: k {l0}, k-1 {l1}, k-2 {l2}, older {l3}, none (stale) {stale}"
    );
    println!(
        "applied = the {} of the exchange that applied the command",
        r.applied_source.replace('_', " ")
    );
    println!(
        "commands: {} seen, {} applied at k+1, {} later, {} not applied",
        r.commands.seen,
        r.commands.applied_next_cycle,
        r.commands.applied_later,
        r.commands.not_applied
    );
    println!(
        "\n{:<18} {:<44} {:>8} {:>10} {:>6} {:>8}",
        "topic", "service", "count", "rate Hz", "gaps", "restarts"
    );
    for t in &r.topics {
        println!(
            "{:<18} {:<44} {:>8} {:>10} {:>6} {:>8}",
            t.name,
            t.service,
            t.count,
            f(t.rate_hz),
            t.gaps,
            t.restarts
        );
    }
    println!(
        "\n{:<12} {:>8} {:<9} {:>8} {:>7} {:>10} {:>10} {:>9} {:>9} {:>9}",
        "stage",
        "pid",
        "state",
        "cycles",
        "misses",
        "worst us",
        "restarts",
        "RSS KiB",
        "max KiB",
        "HWM KiB"
    );
    let k = |v: Option<u64>| v.map_or("-".to_string(), |v| v.to_string());
    for s in &r.stages {
        println!(
            "{:<12} {:>8} {:<9} {:>8} {:>7} {:>10.1} {:>10} {:>9} {:>9} {:>9}",
            s.name,
            s.pid,
            s.state,
            s.cycles,
            s.deadline_misses,
            s.worst_compute_us,
            s.restarts,
            k(s.rss_kib),
            k(s.rss_max_kib),
            k(s.rss_peak_kib)
        );
    }
    println!(
        "deadline misses during the run: joint state {} (in {} episodes), stages total {}; late samples {}, matching resets {}",
        r.deadline_misses.joint_state,
        r.deadline_misses.episodes,
        r.deadline_misses.stages_total,
        r.late_samples,
        r.matching_resets
    );
}
