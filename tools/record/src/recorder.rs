//! The recorder: a receiving thread that copies samples out of iceoryx2 into a bounded queue,
//! and a writer thread that serializes them to JSON (and joint states to frame transforms) and
//! writes the MCAP file.
//!
//! The receiving thread only ever opens existing services (it never creates one, so it cannot
//! pre-empt a stage's QoS) and retries the missing ones every [`RecorderBuilder::retry`]; it
//! subscribes with the largest buffer the contract allows and polls every
//! [`RecorderBuilder::poll_period`]. With safe overflow a slow recorder loses its own oldest
//! samples and never blocks a stage; it counts those losses per publisher through the header's
//! `seq` ("gaps"). When the writer falls behind and the queue is full, the receiving thread drops
//! the sample and counts it ("dropped") instead of waiting: disk I/O never stalls the receiving.

use crate::context::{ContextBuilder, ContextError, wall_clock_offset_ns};
use crate::file::{self, Envelope, WallClock, Written};
use crate::receive::{RxConfig, RxStats, receive_loop};
use crate::summary::{ChannelStats, Summary};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::sync_channel;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use touchplan_ipc::registry::{TOPICS, TopicInfo};
use touchplan_ipc::{IoxSettings, Namespace, monotonic_ns};

/// Errors of the recorder.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The output file could not be created.
    #[error("cannot create {path}: {source}")]
    Output {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Writing the MCAP file failed.
    #[error("writing {path}: {reason}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// mcap's error.
        reason: String,
    },
    /// The iceoryx2 node could not be created.
    #[error("recorder node: {0}")]
    Node(String),
    /// No output file was given to the builder.
    #[error("no output file: call RecorderBuilder::output")]
    NoOutput,
    /// A recorder thread panicked or could not be started.
    #[error("recorder thread: {0}")]
    Thread(String),
    /// The recording's context (URDF, launch file, configurations) could not be gathered.
    #[error(transparent)]
    Context(#[from] ContextError),
}

/// Builds and starts a recorder.
///
/// ```no_run
/// use touchplan_record::Recorder;
/// use touchplan_ipc::Namespace;
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let rec = Recorder::builder(Namespace::default())
///     .output("/tmp/run.mcap")
///     .launch("config/launch/sim.toml")
///     .start()?;
/// std::thread::sleep(std::time::Duration::from_secs(5));
/// let summary = rec.stop()?;
/// println!("{summary}");
/// # Ok(()) }
/// ```
#[derive(Debug, Clone)]
pub struct RecorderBuilder {
    namespace: Namespace,
    output: Option<PathBuf>,
    topics: Vec<&'static TopicInfo>,
    settings: Option<IoxSettings>,
    queue: usize,
    poll: Duration,
    retry: Duration,
    compress: bool,
    context: ContextBuilder,
    tf_every: u64,
    lockstep: Option<String>,
    metadata: Vec<(String, String)>,
}

/// Entry point: [`Recorder::builder`].
#[derive(Debug)]
pub struct Recorder;

impl Recorder {
    /// A recorder of every topic of the registry in `namespace`.
    pub fn builder(namespace: Namespace) -> RecorderBuilder {
        RecorderBuilder {
            namespace,
            output: None,
            topics: TOPICS.iter().collect(),
            settings: None,
            queue: 16_384,
            poll: Duration::from_micros(500),
            retry: Duration::from_millis(100),
            compress: true,
            context: ContextBuilder::default(),
            tf_every: 10,
            lockstep: None,
            metadata: Vec::new(),
        }
    }
}

impl RecorderBuilder {
    /// The MCAP file to write (created or truncated).
    pub fn output(mut self, path: impl Into<PathBuf>) -> Self {
        self.output = Some(path.into());
        self
    }

    /// Record only these topics (default: every topic of the registry).
    pub fn topics(mut self, topics: &[&'static TopicInfo]) -> Self {
        let mut v = topics.to_vec();
        v.sort_by_key(|t| t.index());
        v.dedup_by_key(|t| t.index());
        self.topics = v;
        self
    }

    /// iceoryx2 root and prefix (default: [`IoxSettings::from_env`]).
    pub fn iox_settings(mut self, settings: IoxSettings) -> Self {
        self.settings = Some(settings);
        self
    }

    /// The robot model (attached; joint names and frame transforms from it). Default:
    /// `config/robot/crops9.urdf` if it exists.
    pub fn urdf(mut self, path: impl Into<PathBuf>) -> Self {
        self.context.urdf = Some(path.into());
        self.context.no_urdf = false;
        self
    }

    /// No robot model (no joint names, no frame transforms).
    pub fn no_urdf(mut self) -> Self {
        self.context.no_urdf = true;
        self
    }

    /// The launch file of the run: attached with every configuration it names (`--config`).
    pub fn launch(mut self, path: impl Into<PathBuf>) -> Self {
        self.context.launch = Some(path.into());
        self
    }

    /// The directory the launch file's relative paths start from (where `touchplan up` runs;
    /// default: the working directory).
    pub fn run_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.context.run_dir = Some(dir.into());
        self
    }

    /// One more file to attach.
    pub fn attach(mut self, path: impl Into<PathBuf>) -> Self {
        self.context.extra.push(path.into());
        self
    }

    /// Frame transforms for every `n`-th joint state (default 10: 100 Hz at 1 kHz).
    pub fn transforms_every(mut self, n: u64) -> Self {
        self.tf_every = n.max(1);
        self
    }

    /// Capacity of the queue between the receiving and the writing thread, in samples
    /// (default 16384, about 2 s of a whole pipeline).
    pub fn queue_capacity(mut self, n: usize) -> Self {
        self.queue = n.max(1);
        self
    }

    /// How often the receiving thread drains its subscribers (default 0.5 ms; the process-data
    /// services allow a buffer of 2 samples at 1 kHz).
    pub fn poll_period(mut self, period: Duration) -> Self {
        self.poll = period;
        self
    }

    /// How often services that do not exist yet are looked for again (default 100 ms).
    pub fn retry(mut self, period: Duration) -> Self {
        self.retry = period;
        self
    }

    /// Records a lockstep run as its observer `name` (the launch's `[clock] observers` must
    /// name it): the pipeline waits for the recorder after every cycle, so nothing is lost on
    /// any host; messages are logged at their virtual times (`log_time` = the header's
    /// `t_produced_ns`, metadata `clock` = `lockstep`). [`RecorderHandle::end_at`] ends it at a
    /// virtual time.
    pub fn lockstep_observer(mut self, name: &str) -> Self {
        self.lockstep = Some(name.to_string());
        self
    }

    /// One more entry of the `touchplan` metadata record (e.g. what `touchplan replay` reads:
    /// `controller`, `planner_config`).
    pub fn metadata(mut self, key: &str, value: impl Into<String>) -> Self {
        self.metadata.push((key.to_string(), value.into()));
        self
    }

    /// zstd-compress the chunks (default on).
    pub fn compress(mut self, on: bool) -> Self {
        self.compress = on;
        self
    }

    /// Reads the context, creates the file, writes attachments, metadata, schemas and channels,
    /// and starts both threads.
    pub fn start(self) -> Result<RecorderHandle, RecordError> {
        let path = self.output.clone().ok_or(RecordError::NoOutput)?;
        let mut ctx = self.context.build(self.namespace.as_str())?;
        for (k, v) in &self.metadata {
            ctx.metadata.insert(k.clone(), v.clone());
        }
        let (clock, start_wall) = match self.lockstep {
            // virtual times as they are: the same log times on any host
            Some(_) => {
                ctx.metadata.insert("clock".into(), "lockstep".into());
                ctx.metadata.insert(
                    "log_time".into(),
                    "virtual time of the lockstep clock: log_time = publish_time = the sample's \
                     header.t_produced_ns, the virtual time of its cycle"
                        .into(),
                );
                (WallClock { offset_ns: 0 }, 0)
            }
            None => {
                let clock = WallClock {
                    offset_ns: wall_clock_offset_ns(),
                };
                (clock, clock.of(monotonic_ns()))
            }
        };
        ctx.metadata
            .insert("clock_offset_ns".into(), clock.offset_ns.to_string());
        ctx.metadata
            .insert("start_time_ns".into(), start_wall.to_string());
        let sample_file = file::SampleFile::create(
            &path,
            &self.namespace,
            &self.topics,
            &ctx,
            self.compress,
            self.tf_every,
            start_wall,
        )?;

        let (tx, rx) = sync_channel::<Envelope>(self.queue);
        let stop = Arc::new(AtomicBool::new(false));
        let live: Arc<Vec<AtomicU64>> =
            Arc::new(TOPICS.iter().map(|_| AtomicU64::new(0)).collect());

        let writer_thread = std::thread::Builder::new()
            .name("record-writer".into())
            .spawn(move || file::write_loop(sample_file, clock, rx))
            .map_err(|e| RecordError::Thread(e.to_string()))?;

        let (ready_tx, ready_rx) = sync_channel::<Result<(), String>>(1);
        let settings = self.settings.clone().unwrap_or_else(IoxSettings::from_env);
        let end_ns = Arc::new(AtomicU64::new(0));
        let left = Arc::new(AtomicBool::new(false));
        let rx_cfg = RxConfig {
            namespace: self.namespace.clone(),
            topics: self.topics.clone(),
            settings,
            poll: self.poll,
            retry: self.retry,
            lockstep: (self.lockstep.clone()).map(|n| (n, end_ns.clone(), left.clone())),
        };
        let (stop2, live2) = (stop.clone(), live.clone());
        let receiver = std::thread::Builder::new()
            .name("record-receive".into())
            .spawn(move || receive_loop(rx_cfg, tx, stop2, live2, ready_tx))
            .map_err(|e| RecordError::Thread(e.to_string()))?;
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = receiver.join();
                let _ = writer_thread.join();
                return Err(RecordError::Node(e));
            }
            Err(_) => {
                let _ = writer_thread.join();
                return Err(RecordError::Thread(
                    "the receiving thread ended during start-up".into(),
                ));
            }
        }
        Ok(RecorderHandle {
            path,
            stop,
            live,
            started: Instant::now(),
            start_wall_ns: start_wall,
            end_ns,
            left,
            receiver: Some(receiver),
            writer: Some(writer_thread),
        })
    }
}

/// A running recorder. [`RecorderHandle::stop`] ends it and finalizes the file; dropping it does
/// the same, ignoring errors.
pub struct RecorderHandle {
    path: PathBuf,
    stop: Arc<AtomicBool>,
    live: Arc<Vec<AtomicU64>>,
    started: Instant,
    start_wall_ns: u64,
    end_ns: Arc<AtomicU64>,
    left: Arc<AtomicBool>,
    receiver: Option<JoinHandle<Vec<RxStats>>>,
    writer: Option<JoinHandle<Result<Written, RecordError>>>,
}

impl RecorderHandle {
    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Samples of `topic` received so far (live).
    pub fn received(&self, topic: &'static TopicInfo) -> u64 {
        self.live
            .get(topic.index())
            .map_or(0, |c| c.load(Ordering::Relaxed))
    }

    /// A lockstep observer ends at the first done tick at or after virtual time `t_ns`: that
    /// cycle is the last one recorded; then it leaves the clock ([`RecorderHandle::has_left`]).
    pub fn end_at(&self, t_ns: u64) {
        self.end_ns.store(t_ns.max(1), Ordering::Release);
    }

    /// Whether the lockstep observer has recorded its last cycle and left the clock.
    pub fn has_left(&self) -> bool {
        self.left.load(Ordering::Acquire)
    }

    /// Stops receiving, writes what is queued, finalizes the MCAP file (summary section) and
    /// returns the per-topic counts.
    pub fn stop(mut self) -> Result<Summary, RecordError> {
        self.finish()
    }

    fn finish(&mut self) -> Result<Summary, RecordError> {
        self.stop.store(true, Ordering::Release);
        let rx = self
            .receiver
            .take()
            .map(|h| h.join())
            .transpose()
            .map_err(|_| RecordError::Thread("the receiving thread panicked".into()))?
            .unwrap_or_default();
        let written = self
            .writer
            .take()
            .map(|h| h.join())
            .transpose()
            .map_err(|_| RecordError::Thread("the writer thread panicked".into()))?
            .transpose()?;
        let per_topic = |i: usize| written.as_ref().map_or(0, |w| w.per_topic[i]);
        let channels = rx
            .into_iter()
            .map(|s| ChannelStats {
                topic: s.topic,
                received: s.received,
                written: per_topic(s.topic.index()),
                gaps: s.gaps,
                dropped: s.dropped,
                publishers: s.publishers.len(),
                opened: s.opened,
                last_error: s.last_error,
            })
            .collect();
        Ok(Summary {
            path: self.path.clone(),
            elapsed: self.started.elapsed(),
            start_wall_ns: self.start_wall_ns,
            channels,
            transforms: written.as_ref().map_or(0, |w| w.transforms),
            urdf: written.as_ref().map_or(0, |w| w.urdf),
        })
    }
}

impl Drop for RecorderHandle {
    fn drop(&mut self) {
        if self.receiver.is_some() || self.writer.is_some() {
            let _ = self.finish();
        }
    }
}
