//! The last lines a stage printed: the supervisor reports them with the reason when the stage
//! fails, so "exited: exit status: 1" comes with "cannot open raw socket on enp2s0".

use std::collections::VecDeque;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// How many lines are kept per stage (over all its instances and its standby).
pub const TAIL_LINES: usize = 48;

/// How many lines of one instance a failure report shows.
pub const REPORT_LINES: usize = 12;

/// A stage's newest output lines, each with the pid of the instance that printed it (shared
/// with the threads that forward its output): a failure report shows the failed instance's
/// own lines, not its predecessors' or its standby's.
#[derive(Debug, Clone, Default)]
pub struct Tail(Arc<Mutex<VecDeque<(u32, String)>>>);

impl Tail {
    /// Keeps `line` of instance `pid` (the oldest goes past [`TAIL_LINES`]).
    pub fn push(&self, pid: u32, line: &str) {
        if let Ok(mut q) = self.0.lock() {
            if q.len() == TAIL_LINES {
                q.pop_front();
            }
            q.push_back((pid, line.to_string()));
        }
    }

    /// The newest [`REPORT_LINES`] lines of instance `pid`, oldest first.
    pub fn lines_of(&self, pid: u32) -> Vec<String> {
        let Ok(q) = self.0.lock() else {
            return Vec::new();
        };
        let mut lines: Vec<String> = q
            .iter()
            .rev()
            .filter(|(p, _)| *p == pid)
            .take(REPORT_LINES)
            .map(|(_, l)| l.clone())
            .collect();
        lines.reverse();
        lines
    }
}

/// The last `n` lines of a file (a stage's log file), oldest first; nothing if unreadable.
/// (The file is shared by a stage's instances: its lines are not told apart by instance.)
pub fn file_tail(path: &Path, n: usize) -> Vec<String> {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else {
        return Vec::new();
    };
    // The end of the file is enough: at most 16 KiB.
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    let start = len.saturating_sub(16 * 1024);
    if f.seek(SeekFrom::Start(start)).is_err() {
        return Vec::new();
    }
    let mut buf = Vec::new();
    if f.read_to_end(&mut buf).is_err() {
        return Vec::new();
    }
    let text = String::from_utf8_lossy(&buf);
    let mut lines: Vec<&str> = text.lines().collect();
    if start > 0 && !lines.is_empty() {
        lines.remove(0); // a partial first line
    }
    let from = lines.len().saturating_sub(n);
    lines[from..].iter().map(|l| l.to_string()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_newest_lines_of_each_instance() {
        let t = Tail::default();
        for i in 0..20 {
            t.push(7, &format!("line {i}"));
            t.push(8, &format!("other {i}"));
        }
        let l = t.lines_of(7);
        assert_eq!(l.len(), REPORT_LINES);
        assert_eq!(l.first().map(String::as_str), Some("line 8"));
        assert_eq!(l.last().map(String::as_str), Some("line 19"));
        assert_eq!(t.lines_of(8).last().map(String::as_str), Some("other 19"));
        assert!(t.lines_of(9).is_empty(), "an instance that printed nothing");
    }

    #[test]
    fn reads_the_end_of_a_file() {
        let dir = std::env::temp_dir().join(format!("tp-tail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let p = dir.join("s.log");
        let text: String = (0..5000).map(|i| format!("row {i}\n")).collect();
        std::fs::write(&p, text).expect("write");
        assert_eq!(file_tail(&p, 2), vec!["row 4998", "row 4999"]);
        assert!(file_tail(&dir.join("none"), 2).is_empty());
        let _ = std::fs::remove_dir_all(dir);
    }
}
