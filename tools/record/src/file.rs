//! The MCAP file: schemas and channels from the topic registry, the recording's context as
//! attachments and metadata ([`SampleFile`]), and the writer thread that turns queued samples
//! into messages.
//!
//! The recorder's log times are wall-clock nanoseconds (since 1970): the sample's
//! `header.t_produced_ns` (CLOCK_MONOTONIC, kept as it is in the payload) moved by the
//! wall-clock offset measured at the start (metadata `clock_offset_ns`); `publish_time` is the
//! receive time, moved the same. A [`SampleFile`] written by an in-process run takes the times
//! it is given (the lockstep experiment's: the virtual clock, offset 0).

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

/// An MCAP file of samples as the recorder writes it: schemas and channels from the topic
/// registry (JSON messages), the context's attachments and metadata, the URDF message once at
/// the first sample and frame transforms every `tf_every`-th joint state. The recorder's writer
/// thread writes through it; so do in-process runs that make their own samples (the lockstep
/// experiment: log and publish times the virtual clock's), so that both give the same file.
///
/// ```no_run
/// use touchplan_ipc::{JointState, Namespace, registry};
/// use touchplan_record::context::ContextBuilder;
/// use touchplan_record::file::SampleFile;
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let ns = Namespace::new("touchplan")?;
/// let ctx = ContextBuilder::default().build(ns.as_str())?;
/// let topics: Vec<_> = registry::TOPICS.iter().collect();
/// let mut f = SampleFile::create("run.mcap".as_ref(), &ns, &topics, &ctx, true, 10, 0)?;
/// let js = registry::info(&touchplan_ipc::topics::JOINT_STATE).expect("registered");
/// let sample = registry::RawSample::new(js, &JointState::default()).expect("its type");
/// f.write(&sample, 1_000_000, 1_000_000)?;
/// let written = f.finish()?;
/// assert_eq!(written.per_topic[js.index()], 1);
/// # Ok(()) }
/// ```
pub struct SampleFile {
    writer: McapWriter,
    path: std::path::PathBuf,
    ids: ChannelIds,
    transforms: Option<Transforms>,
    tf_every: u64,
    urdf_pending: Option<u16>,
    buf: Vec<u8>,
    joint_states: u64,
    written: Written,
}

impl SampleFile {
    /// Creates `path` (and its directory) and writes the context (attachments, the `touchplan`
    /// metadata record, dated `now_wall_ns`) and a channel per topic of `topics` (frame
    /// transforms and the URDF too with a robot model in `ctx`); zstd chunks if `compress`.
    pub fn create(
        path: &Path,
        ns: &Namespace,
        topics: &[&'static TopicInfo],
        ctx: &Context,
        compress: bool,
        tf_every: u64,
        now_wall_ns: u64,
    ) -> Result<Self, RecordError> {
        let mut writer = open_writer(path, compress)?;
        write_context(&mut writer, path, ctx, now_wall_ns)?;
        let ids = add_channels(&mut writer, path, ns, topics, ctx)?;
        Ok(Self {
            writer,
            path: path.to_path_buf(),
            urdf_pending: ids.urdf,
            ids,
            transforms: ctx.robot.clone().map(Transforms::new),
            tf_every: tf_every.max(1),
            buf: Vec::with_capacity(4096),
            joint_states: 0,
            written: Written {
                per_topic: vec![0; TOPICS.len()],
                transforms: 0,
                urdf: 0,
            },
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `sample` as a message of its topic's channel (sequence its `header.seq`), at
    /// `log_time` and `publish_time` (ns, the file's clock); a topic without a channel is
    /// skipped. The URDF message goes out before the first message, frame transforms after
    /// every `tf_every`-th joint state (at its times).
    pub fn write(
        &mut self,
        sample: &RawSample,
        log_time: u64,
        publish_time: u64,
    ) -> Result<(), RecordError> {
        let t = sample.topic();
        let Some(channel_id) = self.ids.topics[t.index()] else {
            return Ok(());
        };
        let path = self.path.as_path();
        let bad = |e: serde_json::Error| RecordError::Mcap {
            path: path.to_path_buf(),
            reason: format!("{}: {e}", t.key),
        };
        self.buf.clear();
        sample.write_json(&mut self.buf).map_err(bad)?;
        let h = sample.header();
        // The URDF once, at the time of the first message: the recording opens in 3D with the
        // same layout as the live view (its URDF layer reads this topic).
        if let (Some(id), Some(tfs)) = (self.urdf_pending.take(), &self.transforms) {
            let msg = serde_json::to_vec(&context::urdf_message(&tfs.robot().urdf)).map_err(bad)?;
            self.writer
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
            self.written.urdf += 1;
        }
        self.writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id,
                    sequence: h.seq as u32,
                    log_time,
                    publish_time,
                },
                &self.buf,
            )
            .map_err(mcap_err(path))?;
        self.written.per_topic[t.index()] += 1;
        if let (Some(tf_id), Some(tfs), Some(js)) =
            (self.ids.tf, &self.transforms, sample.get::<JointState>())
        {
            self.joint_states += 1;
            if (self.joint_states - 1).is_multiple_of(self.tf_every)
                && let Some(v) = tfs.of(&js, log_time)
            {
                self.buf.clear();
                serde_json::to_writer(&mut self.buf, &v).map_err(bad)?;
                self.writer
                    .write_to_known_channel(
                        &MessageHeader {
                            channel_id: tf_id,
                            sequence: self.written.transforms as u32,
                            log_time,
                            publish_time,
                        },
                        &self.buf,
                    )
                    .map_err(mcap_err(path))?;
                self.written.transforms += 1;
            }
        }
        Ok(())
    }

    /// Messages written so far per registry topic (by index).
    pub fn written(&self) -> &Written {
        &self.written
    }

    /// Writes the summary section and closes the file.
    pub fn finish(mut self) -> Result<Written, RecordError> {
        self.writer.finish().map_err(mcap_err(&self.path))?;
        Ok(self.written)
    }
}

/// What a [`SampleFile`] wrote.
#[derive(Debug, Clone, Default)]
pub struct Written {
    /// Messages per registry topic (by index).
    pub per_topic: Vec<u64>,
    /// Frame-transform messages.
    pub transforms: u64,
    /// URDF messages (one with a robot model).
    pub urdf: u64,
}

/// The writer thread: every queued sample becomes a message (log time its `header.t_produced_ns`
/// or else the receive time, publish time the receive time, both on the wall clock).
pub(crate) fn write_loop(
    mut file: SampleFile,
    clock: WallClock,
    rx: Receiver<Envelope>,
) -> Result<Written, RecordError> {
    for env in rx {
        let h = env.sample.header();
        let stamp = if h.t_produced_ns != 0 {
            h.t_produced_ns
        } else {
            env.recv_ns
        };
        let log_time = clock.of(stamp);
        let publish_time = clock.of(env.recv_ns).max(log_time);
        file.write(&env.sample, log_time, publish_time)?;
    }
    file.finish()
}
