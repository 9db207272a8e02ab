//! [`View`]: starts the receiving thread ([`crate::tap`]), the listening thread and one thread
//! per connection ([`crate::client`]); [`View::stop`] ends them all and returns what they
//! counted.

use crate::channels::ChannelTable;
use crate::client::{self, Shared};
use crate::hub::{Frame, Hub, HubStats};
use crate::protocol;
use crate::scene::Scene;
use crate::tap::{self, TapConfig, TapStats};
use std::fmt;
use std::net::{SocketAddr, TcpListener};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, mpsc};
use std::thread::JoinHandle;
use std::time::Duration;
use touchplan_ipc::{IoxSettings, Namespace};
use touchplan_record::context::{ContextError, Robot};
use touchplan_record::tf::Transforms;

/// Why the view could not start.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// The address could not be bound.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The robot model did not load.
    #[error(transparent)]
    Urdf(#[from] ContextError),
    /// The iceoryx2 node could not be created.
    #[error("iceoryx2 node: {0}")]
    Node(String),
    /// A setting is out of range.
    #[error("{0}")]
    Setting(String),
    /// A thread could not be started.
    #[error("starting a thread: {0}")]
    Thread(#[from] std::io::Error),
}

/// Builds a [`View`].
#[derive(Debug, Clone)]
pub struct ViewBuilder {
    namespace: Namespace,
    settings: IoxSettings,
    bind: SocketAddr,
    urdf: Option<PathBuf>,
    no_urdf: bool,
    rate_hz: f64,
    queue: usize,
    max_clients: usize,
    contact_frames: Vec<String>,
}

impl ViewBuilder {
    /// iceoryx2 root and prefix (default: from the environment).
    pub fn settings(mut self, s: IoxSettings) -> Self {
        self.settings = s;
        self
    }
    /// Where to listen (default 127.0.0.1:8765, Foxglove's default; port 0: any free port).
    pub fn bind(mut self, addr: SocketAddr) -> Self {
        self.bind = addr;
        self
    }
    /// The robot model (default: config/robot/crops9.urdf of the installation).
    pub fn urdf(mut self, path: impl Into<PathBuf>) -> Self {
        self.urdf = Some(path.into());
        self
    }
    /// No robot model: no `/tf`, `/joint_states`, `/robot_description`.
    pub fn no_urdf(mut self) -> Self {
        self.no_urdf = true;
        self
    }
    /// At most this many messages per second of one publisher on one topic (default 30).
    pub fn rate(mut self, hz: f64) -> Self {
        self.rate_hz = hz;
        self
    }
    /// The frame of each contact module, by module id (default: `tactile_link4`, the module
    /// of config/tactile/link4.toml), for the contact arrows of `/scene`.
    pub fn contact_frames(mut self, frames: Vec<String>) -> Self {
        self.contact_frames = frames;
        self
    }
    /// Frames queued per client (default 1024).
    pub fn queue(mut self, n: usize) -> Self {
        self.queue = n;
        self
    }

    /// Loads the robot model, binds the address and starts the threads.
    ///
    /// # Errors
    /// [`ViewError`] naming what failed.
    pub fn start(self) -> Result<View, ViewError> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return Err(ViewError::Setting(format!(
                "rate {} Hz: must be in (0, 1000]",
                self.rate_hz
            )));
        }
        let robot = match (&self.urdf, self.no_urdf) {
            (_, true) => None,
            (Some(p), false) => Some(Robot::from_urdf_file(p)?),
            (None, false) => {
                let p =
                    touchplan_runtime::cli::default_config(touchplan_record::context::DEFAULT_URDF);
                Some(Robot::from_urdf_file(&p)?)
            }
        };
        let table = Arc::new(ChannelTable::new(robot.as_ref()));
        let hub = Arc::new(Hub::new(table.len(), self.queue));
        if let (Some(id), Some(r)) = (table.robot_description, &robot) {
            let msg = touchplan_record::context::urdf_message(&r.urdf).to_string();
            hub.publish(Frame {
                channel: id,
                time_ns: wall_now_ns(),
                payload: Arc::from(msg.as_bytes()),
            });
        }
        let listener = TcpListener::bind(self.bind).map_err(|source| ViewError::Bind {
            addr: self.bind,
            source,
        })?;
        let addr = listener.local_addr()?;
        listener.set_nonblocking(true)?;
        let stop = Arc::new(AtomicBool::new(false));
        let session = format!("{}-{}", std::process::id(), wall_now_ns());
        let meta = ChannelTable::metadata(&self.namespace, robot.as_ref());
        let shared = Arc::new(Shared {
            hub: hub.clone(),
            server_info: protocol::server_info("touchplan-view", &session, &meta),
            advertise: protocol::advertise(&table.channels),
            channels: table.len(),
            urdf: robot.as_ref().map(|r| r.urdf.clone()),
            stop: stop.clone(),
            ws_dropped: AtomicU64::new(0),
            sent: AtomicU64::new(0),
        });
        let (ready_tx, ready_rx) = mpsc::sync_channel(1);
        let cfg = TapConfig {
            namespace: self.namespace.clone(),
            settings: self.settings.clone(),
            period: Duration::from_secs_f64(1.0 / self.rate_hz),
            poll: Duration::from_millis(2),
            retry: Duration::from_millis(100),
        };
        let rx_thread = {
            let (table, hub, stop) = (table.clone(), hub.clone(), stop.clone());
            let scene = robot
                .as_ref()
                .map(|r| Scene::new(r.chain.clone(), &self.contact_frames));
            let transforms = robot.map(Transforms::new);
            std::thread::Builder::new()
                .name("view-rx".into())
                .spawn(move || {
                    tap::receive_loop(cfg, table, transforms, scene, hub, stop, ready_tx)
                })?
        };
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                stop.store(true, Ordering::Release);
                let _ = rx_thread.join();
                return Err(ViewError::Node(e));
            }
            Err(_) => return Err(ViewError::Node("the receiving thread ended".into())),
        }
        let accept_thread = {
            let (shared, max) = (shared.clone(), self.max_clients);
            std::thread::Builder::new()
                .name("view-accept".into())
                .spawn(move || accept_loop(listener, shared, max))?
        };
        Ok(View {
            addr,
            stop,
            hub,
            shared,
            table,
            rx_thread: Some(rx_thread),
            accept_thread: Some(accept_thread),
        })
    }
}

fn wall_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

fn accept_loop(listener: TcpListener, shared: Arc<Shared>, max_clients: usize) {
    let active = Arc::new(AtomicUsize::new(0));
    let mut threads: Vec<JoinHandle<()>> = Vec::new();
    while !shared.stop.load(Ordering::Acquire) {
        match listener.accept() {
            Ok((stream, peer)) => {
                threads.retain(|t| !t.is_finished());
                if active.load(Ordering::Acquire) >= max_clients {
                    tracing::warn!(%peer, "refused: {max_clients} clients connected already");
                    continue;
                }
                let _ = stream.set_nonblocking(false);
                let (shared, active) = (shared.clone(), active.clone());
                active.fetch_add(1, Ordering::AcqRel);
                let spawned = std::thread::Builder::new()
                    .name("view-client".into())
                    .spawn(move || {
                        client::serve(stream, peer, &shared);
                        active.fetch_sub(1, Ordering::AcqRel);
                    });
                match spawned {
                    Ok(t) => threads.push(t),
                    Err(e) => tracing::warn!(%peer, "no thread for the client: {e}"),
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => {
                tracing::warn!("accept: {e}");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
    for t in threads {
        let _ = t.join();
    }
}

/// A running live view (see the crate documentation).
pub struct View {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    hub: Arc<Hub>,
    shared: Arc<Shared>,
    table: Arc<ChannelTable>,
    rx_thread: Option<JoinHandle<Vec<TapStats>>>,
    accept_thread: Option<JoinHandle<()>>,
}

/// What a view counted, from [`View::stop`].
#[derive(Debug, Clone)]
pub struct ViewSummary {
    /// Per registry topic.
    pub topics: Vec<TapStats>,
    /// The hub's counts.
    pub hub: HubStats,
    /// Message-data frames written to clients.
    pub sent: u64,
    /// Frames dropped at a full WebSocket write buffer.
    pub ws_dropped: u64,
}

impl View {
    /// A builder for namespace `ns`.
    pub fn builder(ns: Namespace) -> ViewBuilder {
        ViewBuilder {
            namespace: ns,
            settings: IoxSettings::from_env(),
            bind: SocketAddr::from(([127, 0, 0, 1], 8765)),
            urdf: None,
            no_urdf: false,
            rate_hz: 30.0,
            queue: 1024,
            max_clients: 8,
            contact_frames: vec!["tactile_link4".to_string()],
        }
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The channels it advertises.
    pub fn channels(&self) -> &ChannelTable {
        &self.table
    }

    /// The hub's counts so far.
    pub fn hub_stats(&self) -> HubStats {
        self.hub.stats()
    }

    /// Stops every thread and returns the counts.
    pub fn stop(mut self) -> ViewSummary {
        self.halt()
    }

    fn halt(&mut self) -> ViewSummary {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.accept_thread.take() {
            let _ = t.join();
        }
        let topics = self
            .rx_thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        ViewSummary {
            topics,
            hub: self.hub.stats(),
            sent: self.shared.sent.load(Ordering::Relaxed),
            ws_dropped: self.shared.ws_dropped.load(Ordering::Relaxed),
        }
    }
}

impl Drop for View {
    fn drop(&mut self) {
        if self.rx_thread.is_some() {
            self.halt();
        }
    }
}

impl fmt::Display for ViewSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} client(s); {} messages sent, {} dropped at full client queues, {} at full \
             WebSocket buffers",
            self.hub.clients, self.sent, self.hub.dropped, self.ws_dropped
        )?;
        for t in self.topics.iter().filter(|t| t.opened) {
            writeln!(
                f,
                "  {:<18} received {:>8}  forwarded {:>6}{}",
                t.topic.key,
                t.received,
                t.forwarded,
                if t.malformed > 0 {
                    format!("  malformed {}", t.malformed)
                } else {
                    String::new()
                }
            )?;
        }
        Ok(())
    }
}
