//! The last lines a stage printed: the supervisor reports them with the reason when the stage
//! fails, so "exited: exit status: 1" comes with "cannot open raw socket on enp2s0".

use std::collections::VecDeque;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// How many lines are kept per stage.
pub const TAIL_LINES: usize = 12;

/// A stage's newest output lines (shared with the threads that forward its output).
#[derive(Debug, Clone, Default)]
pub struct Tail(Arc<Mutex<VecDeque<String>>>);

impl Tail {
    /// Keeps `line` (the oldest goes past [`TAIL_LINES`]).
    pub fn push(&self, line: &str) {
        if let Ok(mut q) = self.0.lock() {
            if q.len() == TAIL_LINES {
                q.pop_front();
            }
            q.push_back(line.to_string());
        }
    }

    /// The kept lines, oldest first.
    pub fn lines(&self) -> Vec<String> {
        self.0
            .lock()
            .map(|q| q.iter().cloned().collect())
            .unwrap_or_default()
    }
}

/// The last `n` lines of a file (a stage's log file), oldest first; nothing if unreadable.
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
    fn keeps_the_newest_lines() {
        let t = Tail::default();
        for i in 0..20 {
            t.push(&format!("line {i}"));
        }
        let l = t.lines();
        assert_eq!(l.len(), TAIL_LINES);
        assert_eq!(l.first().map(String::as_str), Some("line 8"));
        assert_eq!(l.last().map(String::as_str), Some("line 19"));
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
