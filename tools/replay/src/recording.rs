//! Reading a recording: the `touchplan` metadata record, the attachments, and the messages of
//! the registry's topics in file order, decoded into the contract types (strictly: a message
//! that does not read back is an error naming the topic and the message).

use crate::ReplayError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use touchplan_ipc::registry::{RawSample, TOPICS, TopicInfo};

/// A recording, as far as a replay needs it.
pub struct Recording {
    /// The file.
    pub path: PathBuf,
    /// The `touchplan` metadata record (empty if there is none).
    pub metadata: BTreeMap<String, String>,
    /// Attachments by name.
    pub attachments: BTreeMap<String, Vec<u8>>,
    /// Messages per registry topic (by index).
    pub counts: Vec<u64>,
}

/// One message of a registry topic.
pub struct Message {
    /// Its sample.
    pub sample: RawSample,
    /// Its log time (ns).
    pub log_time: u64,
}

impl Recording {
    /// Whether the recording was made in lockstep (metadata `clock` = `lockstep`).
    pub fn lockstep(&self) -> bool {
        self.metadata.get("clock").map(String::as_str) == Some("lockstep")
    }

    /// The messages recorded on `topic`.
    pub fn count(&self, topic: &'static TopicInfo) -> u64 {
        self.counts[topic.index()]
    }
}

fn bad(path: &Path, reason: impl Into<String>) -> ReplayError {
    ReplayError::Recording {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// Reads `path`: metadata, attachments, and every message of `topics` (in file order) handed
/// to `each`; messages of other channels are counted only.
pub fn read(
    path: &Path,
    topics: &[&'static TopicInfo],
    mut each: impl FnMut(Message) -> Result<(), ReplayError>,
) -> Result<Recording, ReplayError> {
    let bytes = std::fs::read(path).map_err(|e| bad(path, e.to_string()))?;
    let summary = mcap::read::Summary::read(&bytes)
        .map_err(|e| bad(path, format!("not an MCAP file: {e}")))?;
    let mut metadata = BTreeMap::new();
    let mut attachments = BTreeMap::new();
    if let Some(s) = &summary {
        for i in &s.metadata_indexes {
            let m = mcap::read::metadata(&bytes, i).map_err(|e| bad(path, e.to_string()))?;
            if m.name == "touchplan" {
                metadata = m.metadata;
            }
        }
        for i in &s.attachment_indexes {
            let a = mcap::read::attachment(&bytes, i).map_err(|e| bad(path, e.to_string()))?;
            attachments.insert(a.name, a.data.into_owned());
        }
    }
    let mut counts = vec![0u64; TOPICS.len()];
    // per MCAP channel id: the registry topic, once looked up (None: not one of ours)
    let mut channels: BTreeMap<u16, Option<&'static TopicInfo>> = BTreeMap::new();
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| bad(path, e.to_string()))?;
    for (n, msg) in stream.enumerate() {
        let msg = msg.map_err(|e| bad(path, format!("message {n}: {e}")))?;
        let topic = *channels.entry(msg.channel.id).or_insert_with(|| {
            TOPICS.iter().find(|t| {
                t.suffix == msg.channel.topic
                    && msg
                        .channel
                        .schema
                        .as_ref()
                        .is_none_or(|s| s.name == t.type_name)
            })
        });
        let Some(topic) = topic else {
            continue;
        };
        counts[topic.index()] += 1;
        if !topics.contains(&topic) {
            continue;
        }
        let value: serde_json::Value = serde_json::from_slice(&msg.data)
            .map_err(|e| bad(path, format!("{} message {n}: {e}", topic.suffix)))?;
        let sample = topic
            .sample_from_json(&value)
            .map_err(|e| bad(path, format!("{} message {n}: {e}", topic.suffix)))?;
        each(Message {
            sample,
            log_time: msg.log_time,
        })?;
    }
    Ok(Recording {
        path: path.to_path_buf(),
        metadata,
        attachments,
        counts,
    })
}
