//! What a recording holds: per channel the samples received and written, and the losses.

use std::path::PathBuf;
use std::time::Duration;
use touchplan_ipc::registry::TopicInfo;

/// Counts of one channel (a registry topic).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelStats {
    /// The topic.
    pub topic: &'static TopicInfo,
    /// Samples taken out of iceoryx2.
    pub received: u64,
    /// Messages written to the file.
    pub written: u64,
    /// Samples the recorder missed: gaps in the publishers' `header.seq` (the recorder's
    /// iceoryx2 buffer overflowed; the stages were never blocked).
    pub gaps: u64,
    /// Samples received but dropped because the writer's queue was full.
    pub dropped: u64,
    /// Publishers seen.
    pub publishers: usize,
    /// Whether the service was found and subscribed to.
    pub opened: bool,
    /// The last problem opening or receiving, if any.
    pub last_error: Option<String>,
}

/// The result of a recording.
#[derive(Debug, Clone)]
pub struct Summary {
    /// The MCAP file.
    pub path: PathBuf,
    /// From start to stop.
    pub elapsed: Duration,
    /// Wall-clock time of the start (ns since 1970).
    pub start_wall_ns: u64,
    /// Per topic, in registry order.
    pub channels: Vec<ChannelStats>,
    /// Frame-transform messages written (`/tf`).
    pub transforms: u64,
    /// URDF messages written (`/robot_description`: one with a robot model and any sample).
    pub urdf: u64,
}

impl Summary {
    /// The counts of one topic (None if it was not recorded).
    pub fn channel(&self, topic: &TopicInfo) -> Option<&ChannelStats> {
        self.channels.iter().find(|s| std::ptr::eq(s.topic, topic))
    }

    /// Messages written, all channels.
    pub fn total_written(&self) -> u64 {
        self.channels.iter().map(|s| s.written).sum()
    }

    /// Samples lost, all channels (gaps + dropped).
    pub fn total_lost(&self) -> u64 {
        self.channels.iter().map(|s| s.gaps + s.dropped).sum()
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} ({:.1} s)",
            self.path.display(),
            self.elapsed.as_secs_f64()
        )?;
        writeln!(
            f,
            "{:<18} {:>9} {:>9} {:>7} {:>8} {:>5}",
            "channel", "written", "rate/s", "gaps", "dropped", "pubs"
        )?;
        let secs = self.elapsed.as_secs_f64().max(1e-9);
        for s in &self.channels {
            let note = if s.opened {
                String::new()
            } else {
                "  (service never appeared)".to_string()
            };
            writeln!(
                f,
                "{:<18} {:>9} {:>9.1} {:>7} {:>8} {:>5}{note}",
                s.topic.key,
                s.written,
                s.written as f64 / secs,
                s.gaps,
                s.dropped,
                s.publishers
            )?;
            if let Some(e) = &s.last_error {
                writeln!(f, "{:<18} last problem: {e}", "")?;
            }
        }
        write!(
            f,
            "total: {} messages, {} lost; {} frame transforms",
            self.total_written(),
            self.total_lost(),
            self.transforms
        )
    }
}
