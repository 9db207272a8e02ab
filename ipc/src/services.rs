//! Service names and each service's QoS, chosen on purpose.
//!
//! Every name is `<namespace>/<area>/<name>`; the namespace (default `touchplan`) lets two
//! robots or two experiments share one host. Each topic states its QoS once, in the registry,
//! and every side opens it through [`Topic::open`], which also checks that an existing service has exactly
//! this QoS (so an impostor that pre-created a service with more publisher slots is refused).
//!
//! The topics themselves, their QoS and why, are declared once in [`crate::registry`]
//! (`ipc/LAYOUT.md` lists them).
//!
//! Safe overflow is on everywhere: a slow reader loses its oldest samples, never blocks a
//! writer (the 1 kHz loop must not wait on anybody). Readers that must see every sample (the CAN
//! reader, recorders) get large buffers and count gaps through sequence numbers.

use crate::contract::Contract;
use crate::types::*;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use std::fmt::Debug;
use std::marker::PhantomData;

/// The iceoryx2 service flavour every touchplan process uses (inter-process).
pub type Service = ipc::Service;
/// An iceoryx2 node of touchplan.
pub type IoxNode = Node<Service>;

/// Errors opening services and ports.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The namespace is not a valid name.
    #[error("invalid namespace {0:?}: use letters, digits, '-', '_' and '/' (not at the ends)")]
    InvalidNamespace(String),
    /// iceoryx2 refused.
    #[error("{what} {service}: {reason}")]
    Iceoryx {
        /// What was being done.
        what: &'static str,
        /// The full service name.
        service: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// The service exists with a different QoS.
    #[error("service {service} exists with {found}, expected {expected}: refusing to use it")]
    QosMismatch {
        /// The full service name.
        service: String,
        /// What exists.
        found: String,
        /// What the contract says.
        expected: String,
    },
}

impl ServiceError {
    /// The `map_err` of an iceoryx2 call: `what` was being done to `service`.
    pub fn iceoryx<E: Debug>(
        what: &'static str,
        service: impl Into<String>,
    ) -> impl FnOnce(E) -> Self {
        let service = service.into();
        move |e| Self::Iceoryx {
            what,
            service,
            reason: format!("{e:?}"),
        }
    }
}

/// The namespace all service names start with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Namespace(String);

impl Namespace {
    /// The default namespace.
    pub const DEFAULT: &'static str = "touchplan";

    /// A validated namespace (`[A-Za-z0-9_-]+(/[A-Za-z0-9_-]+)*`, at most 64 bytes).
    pub fn new(value: &str) -> Result<Self, ServiceError> {
        let ok = !value.is_empty()
            && value.len() <= 64
            && value.split('/').all(|seg| {
                !seg.is_empty()
                    && seg
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            });
        if ok {
            Ok(Self(value.to_string()))
        } else {
            Err(ServiceError::InvalidNamespace(value.to_string()))
        }
    }

    /// The namespace as a string.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// `<namespace>/<suffix>`.
    pub fn join(&self, suffix: &str) -> String {
        format!("{}/{}", self.0, suffix)
    }
}

impl Default for Namespace {
    fn default() -> Self {
        Self(Self::DEFAULT.to_string())
    }
}

impl std::fmt::Display for Namespace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The QoS of a publish-subscribe service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PubSubQos {
    /// Publishers at most (1 = single writer, a second is refused).
    pub max_publishers: usize,
    /// Subscribers at most.
    pub max_subscribers: usize,
    /// Samples a late subscriber receives on connecting.
    pub history: usize,
    /// The largest buffer a subscriber may ask for.
    pub subscriber_max_buffer: usize,
    /// Nodes that may open the service.
    pub max_nodes: usize,
}

/// Who may publish on a service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Producer {
    /// Only the stage of this name (its current instance, as the supervisor's roster says).
    Stage(&'static str),
    /// Anybody with access (clients, tools, a bus with many senders); the readers validate.
    Any,
}

/// A publish-subscribe service of the contract: a name below the namespace, a payload, a QoS and
/// its producer.
#[derive(Debug)]
pub struct Topic<T> {
    /// The name below the namespace (`area/name`).
    pub suffix: &'static str,
    /// Its QoS.
    pub qos: PubSubQos,
    /// Who may publish on it.
    pub producer: Producer,
    _payload: PhantomData<fn() -> T>,
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Topic<T> {}

pub(crate) const fn topic<T>(
    suffix: &'static str,
    producer: Producer,
    max_publishers: usize,
    history: usize,
    buffer: usize,
) -> Topic<T> {
    Topic {
        suffix,
        producer,
        qos: PubSubQos {
            max_publishers,
            max_subscribers: 16,
            history,
            subscriber_max_buffer: buffer,
            max_nodes: 32,
        },
        _payload: PhantomData,
    }
}

/// An event service of the contract.
#[derive(Debug, Clone, Copy)]
pub struct EventTopic {
    /// The name below the namespace.
    pub suffix: &'static str,
    /// Notifiers at most.
    pub max_notifiers: usize,
    /// Listeners at most.
    pub max_listeners: usize,
}

pub(crate) fn service_name(full: &str) -> Result<ServiceName, ServiceError> {
    ServiceName::new(full).map_err(ServiceError::iceoryx(
        "invalid service name",
        full.to_string(),
    ))
}

impl<T: Contract + ZeroCopySend + Debug> Topic<T> {
    /// `<namespace>/<suffix>`.
    pub fn name(&self, ns: &Namespace) -> String {
        ns.join(self.suffix)
    }

    /// Opens (or creates) the service with this topic's QoS and checks an existing one has it.
    pub fn open(
        &self,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Service, T, ()>,
        ServiceError,
    > {
        let full = self.name(ns);
        let q = self.qos;
        let factory = node
            .service_builder(&service_name(&full)?)
            .publish_subscribe::<T>()
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .history_size(q.history)
            .subscriber_max_buffer_size(q.subscriber_max_buffer)
            .max_nodes(q.max_nodes)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(ServiceError::iceoryx("cannot open", full.clone()))?;
        self.check_qos(&full, &factory)?;
        Ok(factory)
    }

    /// Opens the service only if it exists (an observer's way: it never creates a stage's
    /// service) and checks it has this topic's QoS; `Ok(None)` if it does not exist.
    pub fn open_existing(
        &self,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<
        Option<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Service, T, ()>>,
        ServiceError,
    > {
        use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
        let full = self.name(ns);
        let factory = match node
            .service_builder(&service_name(&full)?)
            .publish_subscribe::<T>()
            .open()
        {
            Ok(f) => f,
            Err(PublishSubscribeOpenError::DoesNotExist) => return Ok(None),
            Err(e) => return Err(ServiceError::iceoryx("cannot open", full)(e)),
        };
        self.check_qos(&full, &factory)?;
        Ok(Some(factory))
    }

    fn check_qos(
        &self,
        full: &str,
        factory: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<Service, T, ()>,
    ) -> Result<(), ServiceError> {
        let q = self.qos;
        let sc = factory.static_config();
        let found = PubSubQos {
            max_publishers: sc.max_publishers(),
            max_subscribers: sc.max_subscribers(),
            history: sc.history_size(),
            subscriber_max_buffer: sc.subscriber_max_buffer_size(),
            max_nodes: sc.max_nodes(),
        };
        if found != q || !sc.has_safe_overflow() {
            return Err(ServiceError::QosMismatch {
                service: full.to_string(),
                found: format!("{found:?} safe_overflow={}", sc.has_safe_overflow()),
                expected: format!("{q:?} safe_overflow=true"),
            });
        }
        Ok(())
    }

    /// Opens the service and creates a publisher that stamps headers.
    pub fn publisher(&self, node: &IoxNode, ns: &Namespace) -> Result<Publisher<T>, ServiceError>
    where
        T: HasHeader,
    {
        let factory = self.open(node, ns)?;
        let inner = factory
            .publisher_builder()
            .create()
            .map_err(ServiceError::iceoryx(
                "cannot create a publisher on",
                self.name(ns),
            ))?;
        Ok(Publisher { inner, seq: 0 })
    }

    /// A plain iceoryx2 subscriber on an opened service, with the given buffer (clamped to the
    /// QoS).
    pub(crate) fn subscriber_on(
        &self,
        factory: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<Service, T, ()>,
        ns: &Namespace,
        buffer: usize,
    ) -> Result<IoxSubscriber<Service, T, ()>, ServiceError> {
        factory
            .subscriber_builder()
            .buffer_size(buffer.clamp(1, self.qos.subscriber_max_buffer))
            .create()
            .map_err(ServiceError::iceoryx(
                "cannot create a subscriber on",
                self.name(ns),
            ))
    }

    /// Opens the service and creates a subscriber with the given buffer (clamped to the QoS).
    pub fn subscriber(
        &self,
        node: &IoxNode,
        ns: &Namespace,
        buffer: usize,
    ) -> Result<Subscriber<T>, ServiceError> {
        let factory = self.open(node, ns)?;
        let inner = self.subscriber_on(&factory, ns, buffer)?;
        Ok(Subscriber {
            inner,
            producer: self.producer,
            forged: std::cell::Cell::new(0),
        })
    }
}

impl EventTopic {
    /// `<namespace>/<suffix>`.
    pub fn name(&self, ns: &Namespace) -> String {
        ns.join(self.suffix)
    }

    /// Opens (or creates) the event service.
    pub fn open(
        &self,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Service>, ServiceError> {
        let full = self.name(ns);
        let factory = node
            .service_builder(&service_name(&full)?)
            .event()
            .max_notifiers(self.max_notifiers)
            .max_listeners(self.max_listeners)
            .max_nodes(32)
            .open_or_create()
            .map_err(ServiceError::iceoryx("cannot open", full.clone()))?;
        let sc = factory.static_config();
        if sc.max_notifiers() != self.max_notifiers || sc.max_listeners() != self.max_listeners {
            return Err(ServiceError::QosMismatch {
                service: full,
                found: format!(
                    "max_notifiers={} max_listeners={}",
                    sc.max_notifiers(),
                    sc.max_listeners()
                ),
                expected: format!(
                    "max_notifiers={} max_listeners={}",
                    self.max_notifiers, self.max_listeners
                ),
            });
        }
        Ok(factory)
    }

    /// A notifier on this event.
    pub fn notifier(
        &self,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<iceoryx2::port::notifier::Notifier<Service>, ServiceError> {
        self.open(node, ns)?
            .notifier_builder()
            .create()
            .map_err(ServiceError::iceoryx(
                "cannot create a notifier on",
                self.name(ns),
            ))
    }

    /// A listener on this event.
    pub fn listener(
        &self,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<iceoryx2::port::listener::Listener<Service>, ServiceError> {
        self.open(node, ns)?
            .listener_builder()
            .create()
            .map_err(ServiceError::iceoryx(
                "cannot create a listener on",
                self.name(ns),
            ))
    }
}

/// Drains `listener` without blocking (every wake drains its listeners: a lost event wake-up
/// of iceoryx2 0.10, `runtime/tests/lost_wakeup.rs`, then costs one heartbeat period at most);
/// the number of notifications taken.
pub fn drain(listener: &iceoryx2::port::listener::Listener<Service>) -> Result<u64, PortError> {
    listener
        .try_wait(|_| {})
        .map_err(|e| PortError::Receive(format!("draining an event: {e:?}")))
}

/// Notifies `notifier`'s listeners.
pub fn notify(notifier: &iceoryx2::port::notifier::Notifier<Service>) -> Result<(), PortError> {
    notifier
        .notify()
        .map(|_| ())
        .map_err(|e| PortError::Send(format!("notifying an event: {e:?}")))
}

/// A sample type that starts with a [`Header`].
pub trait HasHeader {
    /// The header.
    fn header(&self) -> &Header;
    /// The header, mutable.
    fn header_mut(&mut self) -> &mut Header;
}

/// Errors of sending and receiving.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    /// Sending failed.
    #[error("send failed: {0}")]
    Send(String),
    /// Receiving failed.
    #[error("receive failed: {0}")]
    Receive(String),
}

/// A publisher that stamps `seq` and `t_produced_ns` into every sample's header.
pub struct Publisher<T: Contract + ZeroCopySend + Debug> {
    inner: IoxPublisher<Service, T, ()>,
    seq: u64,
}

impl<T: Contract + ZeroCopySend + Debug + HasHeader> Publisher<T> {
    /// Sends `value`: the header's `seq` and `t_produced_ns` are set here; `cycle` and
    /// `t_cycle_ns` are the caller's. Copies straight into shared memory; no allocation.
    pub fn send(&mut self, mut value: T) -> Result<(), PortError> {
        {
            let h = value.header_mut();
            h.seq = self.seq;
            h.t_produced_ns = crate::time::now_ns();
        }
        let sample = self
            .inner
            .loan_uninit()
            .map_err(|e| PortError::Send(format!("{e:?}")))?;
        let sample = sample.write_payload(value);
        sample
            .send()
            .map_err(|e| PortError::Send(format!("{e:?}")))?;
        self.seq += 1;
        Ok(())
    }

    /// Sends `value` exactly as given, header included (relays and replays).
    pub fn send_unstamped(&mut self, value: T) -> Result<(), PortError> {
        let sample = self
            .inner
            .loan_uninit()
            .map_err(|e| PortError::Send(format!("{e:?}")))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| PortError::Send(format!("{e:?}")))?;
        self.seq += 1;
        Ok(())
    }

    /// The sequence number the next sample gets.
    pub fn next_seq(&self) -> u64 {
        self.seq
    }

    /// Connects subscribers that appeared since the last send and hands them the history.
    /// iceoryx2 does this only inside a send: a publisher that sends on change only (the roster,
    /// the kept goal) must call this regularly, or a late subscriber never gets the newest sample.
    pub fn update_connections(&self) -> Result<(), PortError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.inner
            .update_connections()
            .map_err(|e| PortError::Send(format!("{e:?}")))
    }
}

/// The process a sample came from: the pid of the iceoryx2 node that published it (from
/// iceoryx2's own sample header, not from the payload, which anybody can fill in).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Origin {
    /// Process id of the publishing node (0 if iceoryx2 cannot tell).
    pub pid: u32,
}

fn origin_of<T: Debug + ZeroCopySend>(s: &iceoryx2::sample::Sample<Service, T, ()>) -> Origin {
    use iceoryx2::service::header::payload_header::PayloadHeader;
    let pid = s
        .header()
        .node_id()
        .pid::<Service>()
        .map_or(0, |p| p.value() as u32);
    Origin { pid }
}

/// A subscriber with the two ways stages read: the newest sample, or every sample in order;
/// each also in a trusted form that takes a sample only from the topic's producer as the
/// supervisor's roster names it ([`crate::trust::Trust`]) and counts the others as forged.
pub struct Subscriber<T: Contract + ZeroCopySend + Debug> {
    inner: IoxSubscriber<Service, T, ()>,
    producer: Producer,
    forged: std::cell::Cell<u64>,
}

impl<T: Contract + ZeroCopySend + Debug> Subscriber<T> {
    /// The next sample in order, copied out of shared memory.
    pub fn next(&self) -> Result<Option<T>, PortError> {
        Ok(self.next_with_origin()?.map(|(v, _)| v))
    }

    /// The next sample in order with the process it came from.
    pub fn next_with_origin(&self) -> Result<Option<(T, Origin)>, PortError> {
        match self.inner.receive() {
            Ok(Some(s)) => Ok(Some((*s.payload(), origin_of(&s)))),
            Ok(None) => Ok(None),
            Err(e) => Err(PortError::Receive(format!("{e:?}"))),
        }
    }

    /// Drains the buffer and returns the newest sample (zero-order hold is the caller's).
    pub fn latest(&self) -> Result<Option<T>, PortError> {
        let mut newest = None;
        while let Some(v) = self.next()? {
            newest = Some(v);
        }
        Ok(newest)
    }

    /// Calls `f` for every buffered sample in order, without copying; returns how many.
    pub fn for_each(&self, mut f: impl FnMut(&T)) -> Result<usize, PortError> {
        self.for_each_with_origin(|v, _| f(v))
    }

    /// Calls `f` for every buffered sample in order with the process it came from.
    pub fn for_each_with_origin(&self, mut f: impl FnMut(&T, Origin)) -> Result<usize, PortError> {
        let mut n = 0;
        loop {
            match self.inner.receive() {
                Ok(Some(s)) => {
                    f(s.payload(), origin_of(&s));
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => return Err(PortError::Receive(format!("{e:?}"))),
            }
        }
    }

    fn admitted(&self, trust: &crate::trust::Trust, origin: Origin) -> bool {
        if trust.admits(self.producer, origin.pid) {
            return true;
        }
        self.forged.set(self.forged.get() + 1);
        trust.note_forged(self.producer, origin.pid);
        false
    }

    /// The next sample from the topic's producer (others are counted as forged and skipped).
    pub fn next_trusted(&self, trust: &crate::trust::Trust) -> Result<Option<T>, PortError> {
        while let Some((v, origin)) = self.next_with_origin()? {
            if self.admitted(trust, origin) {
                return Ok(Some(v));
            }
        }
        Ok(None)
    }

    /// The newest sample from the topic's producer (drains the buffer; others are counted).
    pub fn latest_trusted(&self, trust: &crate::trust::Trust) -> Result<Option<T>, PortError> {
        let mut newest = None;
        while let Some(v) = self.next_trusted(trust)? {
            newest = Some(v);
        }
        Ok(newest)
    }

    /// [`Subscriber::for_each`] over the samples of the topic's producer only.
    pub fn for_each_trusted(
        &self,
        trust: &crate::trust::Trust,
        mut f: impl FnMut(&T),
    ) -> Result<usize, PortError> {
        let mut n = 0;
        self.for_each_with_origin(|v, origin| {
            if self.admitted(trust, origin) {
                f(v);
                n += 1;
            }
        })?;
        Ok(n)
    }

    /// Samples refused by the trusted reads so far.
    pub fn forged(&self) -> u64 {
        self.forged.get()
    }
}
