//! [`CandumpReplay`]: frames from a recorded `candump -L` log.

use std::path::Path;
use std::time::{Duration, Instant};

use super::{CanSource, SourceError};
use crate::frame::RawFrame;

/// How fast a log is replayed.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Pacing {
    /// Every `recv` returns the next frame at once.
    #[default]
    AsFastAsPossible,
    /// Frames come out at their recorded times relative to the first, divided by `speed`
    /// (1.0 = real time, 2.0 = twice as fast).
    Timestamps {
        /// Speed-up factor (> 0).
        speed: f64,
    },
}

/// Options of a replay.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ReplayOptions {
    /// Pacing of the frames.
    pub pacing: Pacing,
    /// Replay only records of this device (e.g. `can0`); all when `None`.
    pub device: Option<String>,
}

/// Replays a `candump -L` log in order (parsed with `socketcan::dump::Reader`).
///
/// The log is parsed completely when opened (a parse error names the file and line), so
/// `recv` does no I/O and no allocation. At the end `recv` returns
/// [`SourceError::EndOfLog`].
///
/// ```
/// use std::time::Duration;
/// use touchplan_tactile::source::{CanSource, CandumpReplay, ReplayOptions};
/// let log = "(0.000000) can0 310#0102030405060708\n(0.004000) can0 311#R\n";
/// let mut replay = CandumpReplay::from_text(log, "inline", ReplayOptions::default())?;
/// let first = replay.recv(Duration::ZERO)?.expect("a frame");
/// assert_eq!(first.id, 0x310);
/// assert!(replay.recv(Duration::ZERO)?.expect("a frame").remote);
/// assert!(replay.recv(Duration::ZERO).is_err());
/// # Ok::<(), touchplan_tactile::source::SourceError>(())
/// ```
#[derive(Clone, Debug)]
pub struct CandumpReplay {
    frames: Vec<(u64, RawFrame)>,
    next: usize,
    pacing: Pacing,
    /// Wall-clock start and the log time of the first frame.
    start: Option<(Instant, u64)>,
}

impl CandumpReplay {
    /// Reads and parses a log file.
    pub fn open(path: &Path, options: ReplayOptions) -> Result<Self, SourceError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SourceError::LogRead {
            file: file.clone(),
            source,
        })?;
        Self::from_text(&text, &file, options)
    }

    /// Parses log text; `file` names the source in errors. Empty lines are skipped.
    pub fn from_text(text: &str, file: &str, options: ReplayOptions) -> Result<Self, SourceError> {
        let mut frames = Vec::new();
        for (n, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let parse_err = |reason: String| SourceError::LogParse {
                file: file.to_owned(),
                line: n + 1,
                reason,
            };
            let mut reader = socketcan::dump::Reader::from_reader(line.as_bytes());
            let record = reader
                .next_record()
                .map_err(|e| parse_err(e.to_string()))?
                .ok_or_else(|| parse_err("empty record".into()))?;
            if options
                .device
                .as_deref()
                .is_some_and(|d| d != record.device)
            {
                continue;
            }
            frames.push((record.t_us, RawFrame::from_socketcan(&record.frame)));
        }
        let pacing = match options.pacing {
            Pacing::Timestamps { speed } if !(speed.is_finite() && speed > 0.0) => {
                Pacing::AsFastAsPossible
            }
            p => p,
        };
        Ok(Self {
            frames,
            next: 0,
            pacing,
            start: None,
        })
    }

    /// Number of frames in the log (after the device filter).
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// `true` if the log has no frames.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Frames not yet returned.
    pub fn remaining(&self) -> usize {
        self.frames.len() - self.next
    }

    /// Starts again from the first frame.
    pub fn rewind(&mut self) {
        self.next = 0;
        self.start = None;
    }
}

impl CanSource for CandumpReplay {
    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, SourceError> {
        let Some(&(t_us, frame)) = self.frames.get(self.next) else {
            return Err(SourceError::EndOfLog);
        };
        if let Pacing::Timestamps { speed } = self.pacing {
            let now = Instant::now();
            let (t0, log0) = *self.start.get_or_insert((now, t_us));
            let offset = Duration::from_secs_f64(t_us.saturating_sub(log0) as f64 * 1e-6 / speed);
            let due = t0 + offset;
            if due > now {
                let wait = due - now;
                if wait > timeout {
                    std::thread::sleep(timeout);
                    return Ok(None);
                }
                std::thread::sleep(wait);
            }
        }
        self.next += 1;
        Ok(Some(frame))
    }
}
