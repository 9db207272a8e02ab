//! RSS of the stages' processes from `/proc`.

use super::matcher::StageEntry;

/// Reads `VmRSS` and `VmHWM` (KiB) of a process from `/proc/<pid>/status`.
pub fn read_rss(pid: u32) -> Option<(u64, u64)> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |key: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
    };
    Some((field("VmRSS:")?, field("VmHWM:").unwrap_or(0)))
}

impl StageEntry {
    /// Refreshes the RSS readings from `/proc` (keeps the last ones if the process is gone).
    pub fn refresh_rss(&mut self) {
        if let Some((rss, hwm)) = read_rss(self.pid) {
            self.rss_kib = Some(rss);
            self.rss_peak_kib = Some(hwm);
            self.rss_max_kib = Some(self.rss_max_kib.unwrap_or(0).max(rss));
        }
    }
}
