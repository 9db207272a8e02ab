//! The MCAP file: schemas and channels from the topic registry, the recording's context as
//! attachments and metadata, and the writer thread that turns queued samples into messages.
//!
//! Log times are wall-clock nanoseconds (since 1970): the sample's `header.t_produced_ns`
//! (CLOCK_MONOTONIC, kept as it is in the payload) moved by the wall-clock offset measured at
//! the start (metadata `clock_offset_ns`); `publish_time` is the receive time, moved the same.

use crate::context::{self, Context};
use crate::recorder::RecordError;
use crate::tf::{self, Transforms};
use mcap::records::MessageHeader;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::mpsc::Receiver;
use touchplan_ipc::registry::{RawSample, TOPICS, TopicInfo};
use touchplan_ipc::{JointState, Namespace};

pub(crate) type McapWriter = mcap::Writer<BufWriter<File>>;

/// One copied sample on its way to the writer.
pub(crate) struct Envelope {
    /// CLOCK_MONOTONIC when it was received (ns).
    pub recv_ns: u64,
    /// The sample.
    pub sample: RawSample,
}

pub(crate) fn mcap_err(path: &Path) -> impl Fn(mcap::McapError) -> RecordError + '_ {
    move |e| RecordError::Mcap {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// Creates the file (and its directory).
pub(crate) fn open_writer(path: &Path, compress: bool) -> Result<McapWriter, RecordError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| RecordError::Output {
            path: path.to_path_buf(),
            source,
        })?;
    }
    let file = File::create(path).map_err(|source| RecordError::Output {
        path: path.to_path_buf(),
        source,
    })?;
    mcap::WriteOptions::new()
        .compression(compress.then_some(mcap::Compression::Zstd))
        .profile("")
        .library(concat!("touchplan-record ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::with_capacity(1 << 20, file))
        .map_err(mcap_err(path))
}

/// Converts CLOCK_MONOTONIC stamps to wall-clock log times.
#[derive(Debug, Clone, Copy)]
pub(crate) struct WallClock {
    /// CLOCK_REALTIME - CLOCK_MONOTONIC (ns).
    pub offset_ns: i128,
}

impl WallClock {
    /// The wall-clock time of a monotonic stamp (0 stays 0).
    pub fn of(&self, monotonic_ns: u64) -> u64 {
        if monotonic_ns == 0 {
            return 0;
        }
        u64::try_from(i128::from(monotonic_ns) + self.offset_ns).unwrap_or(0)
    }
}

/// Writes the attachments and the `touchplan` metadata record.
pub(crate) fn write_context(
    w: &mut McapWriter,
    path: &Path,
    ctx: &Context,
    now_wall_ns: u64,
) -> Result<(), RecordError> {
    for a in &ctx.attachments {
        w.attach(&mcap::Attachment {
            log_time: now_wall_ns,
            create_time: now_wall_ns,
            name: a.name.clone(),
            media_type: a.media_type.clone(),
            data: Cow::Borrowed(&a.data),
        })
        .map_err(mcap_err(path))?;
    }
    w.write_metadata(&mcap::records::Metadata {
        name: "touchplan".into(),
        metadata: ctx.metadata.clone(),
    })
    .map_err(mcap_err(path))
}

/// The MCAP channel ids: per registry topic (by index), the transforms and the URDF channel.
pub(crate) struct ChannelIds {
    pub topics: Vec<Option<u16>>,
    pub tf: Option<u16>,
    pub urdf: Option<u16>,
}

/// Adds schema and channel of every recorded topic (and the transforms channel with a robot).
pub(crate) fn add_channels(
    w: &mut McapWriter,
    path: &Path,
    ns: &Namespace,
    topics: &[&'static TopicInfo],
    ctx: &Context,
) -> Result<ChannelIds, RecordError> {
    let mut ids = ChannelIds {
        topics: vec![None; TOPICS.len()],
        tf: None,
        urdf: None,
    };
    let bad = |what: String| RecordError::Mcap {
        path: path.to_path_buf(),
        reason: what,
    };
    for &t in topics {
        let mut schema = t.schema();
        if t.is::<JointState>()
            && let (Some(robot), Some(m)) = (&ctx.robot, schema.as_object_mut())
        {
            m.insert(
                "$comment".into(),
                serde_json::json!(format!("joints in order: {}", robot.joint_names.join(", "))),
            );
        }
        let schema =
            serde_json::to_vec(&schema).map_err(|e| bad(format!("schema of {}: {e}", t.key)))?;
        let sid = w
            .add_schema(t.type_name, "jsonschema", &schema)
            .map_err(mcap_err(path))?;
        let mut meta = BTreeMap::from([
            ("namespace".to_string(), ns.to_string()),
            ("service".to_string(), t.name(ns)),
            ("type_name".to_string(), t.type_name.to_string()),
        ]);
        if let (true, Some(robot)) = (t.is::<JointState>(), &ctx.robot) {
            meta.insert(
                "joint_names".into(),
                serde_json::to_string(&robot.joint_names).unwrap_or_default(),
            );
        }
        ids.topics[t.index()] = Some(
            w.add_channel(sid, t.suffix, "json", &meta)
                .map_err(mcap_err(path))?,
        );
    }
    if ctx.robot.is_some() {
        let schema = serde_json::to_vec(&tf::schema()).map_err(|e| bad(format!("tf: {e}")))?;
        let sid = w
            .add_schema(tf::SCHEMA_NAME, "jsonschema", &schema)
            .map_err(mcap_err(path))?;
        ids.tf = Some(
            w.add_channel(sid, tf::TOPIC, "json", &BTreeMap::new())
                .map_err(mcap_err(path))?,
        );
        let schema =
            serde_json::to_vec(&context::urdf_schema()).map_err(|e| bad(format!("urdf: {e}")))?;
        let sid = w
            .add_schema(context::URDF_SCHEMA_NAME, "jsonschema", &schema)
            .map_err(mcap_err(path))?;
        ids.urdf = Some(
            w.add_channel(sid, context::URDF_TOPIC, "json", &BTreeMap::new())
                .map_err(mcap_err(path))?,
        );
    }
    Ok(ids)
}

/// What the writer thread needs besides the queue.
pub(crate) struct WriteJob {
    pub writer: McapWriter,
    pub ids: ChannelIds,
    pub clock: WallClock,
    pub transforms: Option<Transforms>,
    /// Frame transforms for every this many joint states.
    pub tf_every: u64,
}

/// What the writer thread wrote.
pub(crate) struct Written {
    /// Messages per registry topic (by index).
    pub per_topic: Vec<u64>,
    /// Frame-transform messages.
    pub transforms: u64,
    /// URDF messages (one with a robot model).
    pub urdf: u64,
}

/// The writer thread: every queued sample becomes a message; every `tf_every`-th joint state
/// also a frame-transforms message.
pub(crate) fn write_loop(
    mut job: WriteJob,
    path: &Path,
    rx: Receiver<Envelope>,
) -> Result<Written, RecordError> {
    let mut written = Written {
        per_topic: vec![0; TOPICS.len()],
        transforms: 0,
        urdf: 0,
    };
    let mut urdf_pending = job.ids.urdf;
    let mut buf = Vec::with_capacity(4096);
    let mut joint_states = 0u64;
    let bad = |t: &TopicInfo, e: serde_json::Error| RecordError::Mcap {
        path: path.to_path_buf(),
        reason: format!("{}: {e}", t.key),
    };
    for env in rx {
        let t = env.sample.topic();
        let Some(channel_id) = job.ids.topics[t.index()] else {
            continue;
        };
        buf.clear();
        env.sample.write_json(&mut buf).map_err(|e| bad(t, e))?;
        let h = env.sample.header();
        let stamp = if h.t_produced_ns != 0 {
            h.t_produced_ns
        } else {
            env.recv_ns
        };
        let log_time = job.clock.of(stamp);
        let publish_time = job.clock.of(env.recv_ns).max(log_time);
        // The URDF once, at the time of the first message: the recording opens in 3D with the
        // same layout as the live view (its URDF layer reads this topic).
        if let (Some(id), Some(tfs)) = (urdf_pending.take(), &job.transforms) {
            let msg = serde_json::to_vec(&context::urdf_message(&tfs.robot().urdf))
                .map_err(|e| bad(t, e))?;
            job.writer
                .write_to_known_channel(
                    &MessageHeader {
                        channel_id: id,
                        sequence: 0,
                        log_time,
                        publish_time: log_time,
                    },
                    &msg,
                )
                .map_err(mcap_err(path))?;
            written.urdf += 1;
        }
        job.writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id,
                    sequence: h.seq as u32,
                    log_time,
                    publish_time,
                },
                &buf,
            )
            .map_err(mcap_err(path))?;
        written.per_topic[t.index()] += 1;
        if let (Some(tf_id), Some(tfs), Some(js)) =
            (job.ids.tf, &job.transforms, env.sample.get::<JointState>())
        {
            joint_states += 1;
            if (joint_states - 1).is_multiple_of(job.tf_every.max(1))
                && let Some(v) = tfs.of(&js, log_time)
            {
                buf.clear();
                serde_json::to_writer(&mut buf, &v).map_err(|e| bad(t, e))?;
                job.writer
                    .write_to_known_channel(
                        &MessageHeader {
                            channel_id: tf_id,
                            sequence: written.transforms as u32,
                            log_time,
                            publish_time,
                        },
                        &buf,
                    )
                    .map_err(mcap_err(path))?;
                written.transforms += 1;
            }
        }
    }
    job.writer.finish().map_err(mcap_err(path))?;
    Ok(written)
}
