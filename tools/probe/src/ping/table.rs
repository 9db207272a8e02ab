//! The ping report as a table.

use super::*;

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
