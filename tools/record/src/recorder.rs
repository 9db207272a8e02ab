//! The recorder: a receiving thread that copies samples out of iceoryx2 into a bounded queue,
//! and a writer thread that serializes them to JSON and writes the MCAP file.
//!
//! The receiving thread only ever opens existing services (it never creates one, so it cannot
//! pre-empt a stage's QoS) and retries the missing ones every [`RecorderBuilder::retry`]; it
//! subscribes with the largest buffer the contract allows and polls every
//! [`RecorderBuilder::poll_period`]. With safe overflow a slow recorder loses its own oldest
//! samples and never blocks a stage; it counts those losses per publisher through the header's
//! `seq` ("gaps"). When the writer falls behind and the queue is full, the receiving thread drops
//! the sample and counts it ("dropped") instead of waiting: disk I/O never stalls the receiving.

use crate::channel::Channel;
use crate::json::{Payload, schema};
use crate::summary::{ChannelStats, Summary};
use mcap::records::MessageHeader;
use std::collections::{BTreeMap, HashMap};
use std::fmt::Debug;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use touchplan_ipc::iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use touchplan_ipc::iceoryx2::prelude::{PortFactory as _, ServiceName, ZeroCopySend};
use touchplan_ipc::iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use touchplan_ipc::iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use touchplan_ipc::*;

type McapWriter = mcap::Writer<BufWriter<File>>;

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
}

/// Builds and starts a recorder.
///
/// ```no_run
/// use touchplan_record::Recorder;
/// use touchplan_ipc::Namespace;
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let rec = Recorder::builder(Namespace::default())
///     .output("/tmp/run.mcap")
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
    channels: Vec<Channel>,
    settings: Option<IoxSettings>,
    queue: usize,
    poll: Duration,
    retry: Duration,
    compress: bool,
}

/// Entry point: [`Recorder::builder`].
#[derive(Debug)]
pub struct Recorder;

impl Recorder {
    /// A recorder of every channel of `namespace`.
    pub fn builder(namespace: Namespace) -> RecorderBuilder {
        RecorderBuilder {
            namespace,
            output: None,
            channels: Channel::ALL.to_vec(),
            settings: None,
            queue: 16_384,
            poll: Duration::from_micros(500),
            retry: Duration::from_millis(100),
            compress: true,
        }
    }
}

impl RecorderBuilder {
    /// The MCAP file to write (created or truncated).
    pub fn output(mut self, path: impl Into<PathBuf>) -> Self {
        self.output = Some(path.into());
        self
    }

    /// Record only these channels (default: all of [`Channel::ALL`]).
    pub fn topics(mut self, channels: &[Channel]) -> Self {
        let mut v = channels.to_vec();
        v.sort_unstable();
        v.dedup();
        self.channels = v;
        self
    }

    /// iceoryx2 root and prefix (default: [`IoxSettings::from_env`]).
    pub fn iox_settings(mut self, settings: IoxSettings) -> Self {
        self.settings = Some(settings);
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

    /// zstd-compress the chunks (default on).
    pub fn compress(mut self, on: bool) -> Self {
        self.compress = on;
        self
    }

    /// Creates the file, writes the schemas and channels, and starts both threads.
    pub fn start(self) -> Result<RecorderHandle, RecordError> {
        let path = self.output.clone().ok_or(RecordError::NoOutput)?;
        let mut writer = open_writer(&path, self.compress)?;
        let ids = add_channels(&mut writer, &path, &self.namespace, &self.channels)?;

        let (tx, rx) = sync_channel::<Envelope>(self.queue);
        let stop = Arc::new(AtomicBool::new(false));
        let live: Arc<[AtomicU64; 13]> = Arc::new(std::array::from_fn(|_| AtomicU64::new(0)));

        let wpath = path.clone();
        let writer_thread = std::thread::Builder::new()
            .name("record-writer".into())
            .spawn(move || write_loop(writer, &wpath, ids, rx))
            .map_err(|e| RecordError::Thread(e.to_string()))?;

        let (ready_tx, ready_rx) = sync_channel::<Result<(), String>>(1);
        let settings = self.settings.clone().unwrap_or_else(IoxSettings::from_env);
        let rx_cfg = RxConfig {
            namespace: self.namespace.clone(),
            channels: self.channels.clone(),
            settings,
            poll: self.poll,
            retry: self.retry,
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
    live: Arc<[AtomicU64; 13]>,
    started: Instant,
    receiver: Option<JoinHandle<Vec<RxStats>>>,
    writer: Option<JoinHandle<Result<[u64; 13], RecordError>>>,
}

impl RecorderHandle {
    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Samples of `channel` received so far (live).
    pub fn received(&self, channel: Channel) -> u64 {
        self.live[channel.index()].load(Ordering::Relaxed)
    }

    /// Stops receiving, writes what is queued, finalizes the MCAP file (summary section) and
    /// returns the per-channel counts.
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
            .transpose()?
            .unwrap_or([0; 13]);
        let channels = rx
            .into_iter()
            .map(|s| ChannelStats {
                channel: s.channel,
                received: s.received,
                written: written[s.channel.index()],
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
            channels,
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

/// One copied sample on its way to the writer.
struct Envelope {
    recv_ns: u64,
    payload: Payload,
}

fn mcap_err(path: &Path) -> impl Fn(mcap::McapError) -> RecordError + '_ {
    move |e| RecordError::Mcap {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

fn open_writer(path: &Path, compress: bool) -> Result<McapWriter, RecordError> {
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

/// Adds schema and channel of every recorded topic; returns the MCAP channel id per channel index.
fn add_channels(
    w: &mut McapWriter,
    path: &Path,
    ns: &Namespace,
    channels: &[Channel],
) -> Result<[Option<u16>; 13], RecordError> {
    let mut ids = [None; 13];
    for &c in channels {
        let schema = serde_json::to_vec(&schema(c)).map_err(|e| RecordError::Mcap {
            path: path.to_path_buf(),
            reason: format!("schema of {c}: {e}"),
        })?;
        let sid = w
            .add_schema(c.type_name(), "jsonschema", &schema)
            .map_err(mcap_err(path))?;
        let meta = BTreeMap::from([
            ("namespace".to_string(), ns.to_string()),
            ("service".to_string(), ns.join(c.topic())),
            ("type_name".to_string(), c.type_name().to_string()),
        ]);
        ids[c.index()] = Some(
            w.add_channel(sid, c.topic(), "json", &meta)
                .map_err(mcap_err(path))?,
        );
    }
    Ok(ids)
}

fn write_loop(
    mut w: McapWriter,
    path: &Path,
    ids: [Option<u16>; 13],
    rx: Receiver<Envelope>,
) -> Result<[u64; 13], RecordError> {
    let mut written = [0u64; 13];
    let mut buf = Vec::with_capacity(4096);
    for env in rx {
        let c = env.payload.channel();
        let Some(channel_id) = ids[c.index()] else {
            continue;
        };
        buf.clear();
        serde_json::to_writer(&mut buf, &env.payload.to_json()).map_err(|e| RecordError::Mcap {
            path: path.to_path_buf(),
            reason: format!("{c}: {e}"),
        })?;
        let h = env.payload.header();
        let log_time = if h.t_produced_ns != 0 {
            h.t_produced_ns
        } else {
            env.recv_ns
        };
        w.write_to_known_channel(
            &MessageHeader {
                channel_id,
                sequence: h.seq as u32,
                log_time,
                publish_time: env.recv_ns,
            },
            &buf,
        )
        .map_err(mcap_err(path))?;
        written[c.index()] += 1;
    }
    w.finish().map_err(mcap_err(path))?;
    drop(w);
    Ok(written)
}

struct RxConfig {
    namespace: Namespace,
    channels: Vec<Channel>,
    settings: IoxSettings,
    poll: Duration,
    retry: Duration,
}

/// What the receiving thread counted for one channel.
#[derive(Debug)]
struct RxStats {
    channel: Channel,
    received: u64,
    gaps: u64,
    dropped: u64,
    /// Newest `seq` per publisher (iceoryx2 unique publisher id).
    publishers: HashMap<u128, u64>,
    opened: bool,
    last_error: Option<String>,
}

impl RxStats {
    fn new(channel: Channel) -> Self {
        Self {
            channel,
            received: 0,
            gaps: 0,
            dropped: 0,
            publishers: HashMap::new(),
            opened: false,
            last_error: None,
        }
    }
}

/// Whether the writer is gone (the receiving loop then ends).
struct Disconnected;

trait Tap {
    fn is_open(&self) -> bool;
    fn try_open(&mut self, node: &IoxNode, ns: &Namespace, stats: &mut RxStats);
    fn drain(
        &mut self,
        tx: &SyncSender<Envelope>,
        stats: &mut RxStats,
        live: &AtomicU64,
    ) -> Result<(), Disconnected>;
}

struct TopicTap<T: Debug + ZeroCopySend + 'static> {
    channel: Channel,
    wrap: fn(T) -> Payload,
    factory: Option<PortFactory<Service, T, ()>>,
    sub: Option<IoxSubscriber<Service, T, ()>>,
}

impl<T: Debug + ZeroCopySend + Copy + HasHeader + 'static> TopicTap<T> {
    fn boxed(channel: Channel, wrap: fn(T) -> Payload) -> Box<dyn Tap> {
        Box::new(Self {
            channel,
            wrap,
            factory: None,
            sub: None,
        })
    }
}

impl<T: Debug + ZeroCopySend + Copy + HasHeader + 'static> Tap for TopicTap<T> {
    fn is_open(&self) -> bool {
        self.sub.is_some()
    }

    fn try_open(&mut self, node: &IoxNode, ns: &Namespace, stats: &mut RxStats) {
        let full = ns.join(self.channel.topic());
        let name = match ServiceName::new(&full) {
            Ok(n) => n,
            Err(e) => {
                stats.last_error = Some(format!("invalid service name {full}: {e:?}"));
                return;
            }
        };
        // Open only: never create a service a stage will create with its QoS.
        let factory = match node.service_builder(&name).publish_subscribe::<T>().open() {
            Ok(f) => f,
            Err(PublishSubscribeOpenError::DoesNotExist) => return,
            Err(e) => {
                let msg = format!("cannot open {full}: {e:?}");
                if stats.last_error.as_deref() != Some(msg.as_str()) {
                    tracing::warn!("{msg} (retrying)");
                    stats.last_error = Some(msg);
                }
                return;
            }
        };
        let sc = factory.static_config();
        let q = self.channel.qos();
        let found = PubSubQos {
            max_publishers: sc.max_publishers(),
            max_subscribers: sc.max_subscribers(),
            history: sc.history_size(),
            subscriber_max_buffer: sc.subscriber_max_buffer_size(),
            max_nodes: sc.max_nodes(),
        };
        if found != q || !sc.has_safe_overflow() {
            let msg = format!(
                "{full} exists with {found:?} safe_overflow={}, the contract says {q:?}: not recorded",
                sc.has_safe_overflow()
            );
            if stats.last_error.as_deref() != Some(msg.as_str()) {
                tracing::warn!("{msg}");
                stats.last_error = Some(msg);
            }
            return;
        }
        match factory
            .subscriber_builder()
            .buffer_size(sc.subscriber_max_buffer_size())
            .create()
        {
            Ok(s) => {
                tracing::debug!(service = %full, "recording");
                self.sub = Some(s);
                self.factory = Some(factory);
                stats.opened = true;
            }
            Err(e) => {
                let msg = format!("cannot subscribe to {full}: {e:?}");
                if stats.last_error.as_deref() != Some(msg.as_str()) {
                    tracing::warn!("{msg} (retrying)");
                    stats.last_error = Some(msg);
                }
            }
        }
    }

    fn drain(
        &mut self,
        tx: &SyncSender<Envelope>,
        stats: &mut RxStats,
        live: &AtomicU64,
    ) -> Result<(), Disconnected> {
        let Some(sub) = &self.sub else {
            return Ok(());
        };
        loop {
            let (publisher, value) = match sub.receive() {
                Ok(Some(s)) => (s.header().publisher_id().value(), *s.payload()),
                Ok(None) => return Ok(()),
                Err(e) => {
                    stats.last_error = Some(format!("receive: {e:?}"));
                    return Ok(());
                }
            };
            let recv_ns = monotonic_ns();
            stats.received += 1;
            live.fetch_add(1, Ordering::Relaxed);
            let seq = value.header().seq;
            if let Some(last) = stats.publishers.insert(publisher, seq)
                && seq > last + 1
            {
                stats.gaps += seq - last - 1;
            }
            match tx.try_send(Envelope {
                recv_ns,
                payload: (self.wrap)(value),
            }) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => stats.dropped += 1,
                Err(TrySendError::Disconnected(_)) => return Err(Disconnected),
            }
        }
    }
}

fn tap_for(c: Channel) -> Box<dyn Tap> {
    match c {
        Channel::JointState => TopicTap::<JointState>::boxed(c, Payload::JointState),
        Channel::Tactile => TopicTap::<TactileSample>::boxed(c, Payload::Tactile),
        Channel::ContactForce => TopicTap::<ContactForce>::boxed(c, Payload::ContactForce),
        Channel::JointCommand => TopicTap::<JointCommand>::boxed(c, Payload::JointCommand),
        Channel::PlannerStatus => TopicTap::<PlannerStatus>::boxed(c, Payload::PlannerStatus),
        Channel::TaskGoal => TopicTap::<TaskGoal>::boxed(c, Payload::TaskGoal),
        Channel::Heartbeat => TopicTap::<Heartbeat>::boxed(c, Payload::Heartbeat),
        Channel::PowerCommand => TopicTap::<PowerCommand>::boxed(c, Payload::PowerCommand),
        Channel::RelayState => TopicTap::<RelayState>::boxed(c, Payload::RelayState),
        Channel::ProcessDataOut => TopicTap::<ProcessDataOut>::boxed(c, Payload::ProcessDataOut),
        Channel::ProcessDataIn => TopicTap::<ProcessDataIn>::boxed(c, Payload::ProcessDataIn),
        Channel::CanBus => TopicTap::<CanFrame>::boxed(c, Payload::CanBus),
        Channel::SimControl => TopicTap::<SimControl>::boxed(c, Payload::SimControl),
    }
}

fn receive_loop(
    cfg: RxConfig,
    tx: SyncSender<Envelope>,
    stop: Arc<AtomicBool>,
    live: Arc<[AtomicU64; 13]>,
    ready: SyncSender<Result<(), String>>,
) -> Vec<RxStats> {
    let node = match create_node("recorder", &cfg.settings) {
        Ok(n) => {
            let _ = ready.send(Ok(()));
            n
        }
        Err(e) => {
            let _ = ready.send(Err(e.to_string()));
            return Vec::new();
        }
    };
    drop(ready);
    let mut taps: Vec<(Box<dyn Tap>, RxStats)> = cfg
        .channels
        .iter()
        .map(|&c| (tap_for(c), RxStats::new(c)))
        .collect();
    let mut next_retry = Instant::now();
    'outer: loop {
        let stopping = stop.load(Ordering::Acquire);
        let now = Instant::now();
        if now >= next_retry {
            for (tap, stats) in taps.iter_mut().filter(|(t, _)| !t.is_open()) {
                tap.try_open(&node, &cfg.namespace, stats);
            }
            next_retry = now + cfg.retry;
        }
        for (tap, stats) in taps.iter_mut() {
            let counter = &live[stats.channel.index()];
            if tap.drain(&tx, stats, counter).is_err() {
                tracing::error!("the recorder's writer ended: stopping");
                break 'outer;
            }
        }
        if stopping {
            break;
        }
        std::thread::sleep(cfg.poll);
    }
    drop(tx);
    taps.into_iter().map(|(_, s)| s).collect()
}
