//! The topic registry: every service of touchplan, in one place.
//!
//! Each publish-subscribe topic is declared once, below, with its name under the namespace, its
//! sample type, its QoS, its producer and why; [`topics`] holds the typed handles stages use
//! ([`Topic`]), [`TOPICS`] the same topics type-erased ([`TopicInfo`]) for tools that enumerate
//! them: the probe, the recorder, the report, `touchplan topic`, `touchplan-ipc-echo`, and the
//! generated `ipc/LAYOUT.md` and Python module ([`crate::layout`]). [`EVENTS`] holds the event
//! services, [`REQUEST_RESPONSE`] the request-response service.
//!
//! A [`TopicInfo`] opens a type-erased subscriber ([`DynSubscriber`], copies of samples as
//! [`RawSample`]: header, JSON, or the typed value) and publisher ([`DynPublisher`], from JSON).
//! Nothing here runs on a stage's cyclic path.

use crate::contract::Contract;
use crate::json::{JsonError, JsonForm};
use crate::layout::TypeLayout;
use crate::services::{
    EventTopic, HasHeader, IoxNode, Namespace, PortError, Producer, PubSubQos, Publisher, Service,
    ServiceError, Topic, topic,
};
use crate::types::*;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;
use std::marker::PhantomData;

macro_rules! registry {
    (
        topics {
            $(
                $(#[doc = $doc:expr])*
                $id:ident: $t:ty = $key:literal ($suffix:literal, $producer:expr,
                    $pubs:literal, $hist:literal, $buf:literal) because $why:literal;
            )*
        }
        events {
            $(
                $(#[doc = $edoc:expr])*
                $eid:ident = ($esuffix:literal, $notifiers:literal, $listeners:literal);
            )*
        }
    ) => {
        /// Every service of touchplan, typed.
        pub mod topics {
            use super::*;
            $(
                $(#[doc = $doc])*
                pub const $id: Topic<$t> = topic($suffix, $producer, $pubs, $hist, $buf);
            )*
            $(
                $(#[doc = $edoc])*
                pub const $eid: EventTopic = EventTopic {
                    suffix: $esuffix,
                    max_notifiers: $notifiers,
                    max_listeners: $listeners,
                };
            )*
        }

        /// How many publish-subscribe topics there are.
        pub const TOPIC_COUNT: usize = [$(stringify!($id)),*].len();

        /// Every publish-subscribe topic, in declaration order.
        pub static TOPICS: &[TopicInfo; TOPIC_COUNT] = &[ $( TopicInfo {
            id: stringify!($id),
            key: $key,
            suffix: $suffix,
            qos: topics::$id.qos,
            producer: $producer,
            doc: concat!($($doc, "\n"),*),
            why: $why,
            type_name: <$t as Contract>::TYPE_NAME,
            rust_name: <$t as Contract>::RUST_NAME,
            size: core::mem::size_of::<$t>(),
            ops: &Typed::<$t>(PhantomData),
        } ),* ];

        /// Every event service, in declaration order.
        pub static EVENTS: &[EventInfo] = &[ $( EventInfo {
            id: stringify!($eid),
            topic: topics::$eid,
            doc: concat!($($edoc, "\n"),*),
        } ),* ];

        /// The largest sample of any topic (bytes): the capacity of a [`RawSample`].
        pub const MAX_SAMPLE_SIZE: usize = {
            let mut m = 0;
            $( if core::mem::size_of::<$t>() > m { m = core::mem::size_of::<$t>(); } )*
            m
        };
    };
}

registry! {
    topics {
        /// Joint state of cycle k (ethercat stage).
        JOINT_STATE: JointState = "joint_state" ("ethercat/joint_state",
            Producer::Stage("ethercat"), 1, 1, 16)
            because "the clock's output; one writer; late joiners get the newest";
        /// Process data to the drives (sim backend).
        PROCESS_DATA_OUT: ProcessDataOut = "process_data_out" ("bus/process_data_out",
            Producer::Stage("ethercat"), 1, 0, 2) because "sim backend: one exchange per cycle";
        /// Process data from the drives (sim backend).
        PROCESS_DATA_IN: ProcessDataIn = "process_data_in" ("bus/process_data_in",
            Producer::Stage("sim"), 1, 0, 2) because "sim backend: the answer";
        /// The sim CAN bus.
        CAN_BUS: CanFrame = "can_bus" ("bus/can", Producer::Any, 4, 0, 64)
            because "a CAN bus has many senders; a reader must not lose frames";
        /// Tactile samples (tactile stage).
        TACTILE: TactileSample = "tactile" ("tactile/sample", Producer::Stage("tactile"), 1, 1, 16)
            because "sensor rate; the filter holds the newest";
        /// Filtered contact forces of cycle k (filter stage).
        CONTACT_FORCE: ContactForce = "contact_force" ("filter/contact_force",
            Producer::Stage("filter"), 1, 1, 16)
            because "wakes the planner (event of the same area)";
        /// Joint commands (planner): single writer.
        JOINT_COMMAND: JointCommand = "joint_command" ("planner/joint_command",
            Producer::Stage("planner"), 1, 1, 16) because "a second planner must be refused";
        /// Planner status.
        PLANNER_STATUS: PlannerStatus = "planner_status" ("planner/status",
            Producer::Stage("planner"), 1, 1, 16)
            because "what the planner did; the acknowledgement of goals";
        /// Task-space goals.
        TASK_GOAL: TaskGoal = "task_goal" ("planner/goal", Producer::Any, 4, 1, 8)
            because "goals from users and tools";
        /// The goal the planner follows and its progress (planner), on every change.
        ACTIVE_GOAL: ActiveGoal = "active_goal" ("planner/active_goal",
            Producer::Stage("planner"), 1, 1, 8)
            because "the followed goal and its progress, on change";
        /// The goal the supervisor keeps for the next planner instance (latched).
        KEPT_GOAL: ActiveGoal = "kept_goal" ("supervisor/active_goal",
            Producer::Stage("supervisor"), 1, 1, 4)
            because "the kept goal, for the next planner instance";
        /// Which process speaks for which stage (supervisor, latched).
        ROSTER: Roster = "roster" ("supervisor/roster", Producer::Stage("supervisor"), 1, 1, 4)
            because "which pid speaks for which stage";
        /// Heartbeats of every stage.
        HEARTBEAT: Heartbeat = "heartbeat" ("health/heartbeat", Producer::Any, 16, 0, 256)
            because "every stage writes; the supervisor drains it";
        /// The supervisor's power refresh.
        POWER_COMMAND: PowerCommand = "power_command" ("power/command",
            Producer::Stage("supervisor"), 1, 1, 16) because "the dead-man refresh";
        /// The relay's state.
        RELAY_STATE: RelayState = "relay_state" ("power/relay", Producer::Any, 1, 1, 16)
            because "whoever drives the relay (sim or GPIO)";
        /// Commands to the simulator.
        SIM_CONTROL: SimControl = "sim_control" ("sim/control", Producer::Any, 8, 0, 32)
            because "loads and fault injection from tools and tests";
        /// The simulator's drive-side check of every exchange.
        DRIVE_GUARD: DriveGuard = "drive_guard" ("sim/drive_guard", Producer::Stage("sim"),
            1, 1, 16) because "the drive-side invariants the tests check";
        /// The Zenoh bridge's counters (bridge stage).
        BRIDGE_STATUS: BridgeStatus = "bridge_status" ("bridge/status", Producer::Stage("bridge"),
            1, 1, 4) because "one bridge per namespace; late joiners (touchplan status) get the newest";
        /// Lockstep only: the cycle master's phases of a cycle (see [`ClockTick`]).
        CLOCK: ClockTick = "clock" ("clock/tick", Producer::Stage("ethercat"), 1, 1, 16)
            because "lockstep: the cycle master's phases; late joiners get the newest";
        /// Lockstep only: a participant's part of a cycle done (see [`ClockAck`]).
        CLOCK_ACK: ClockAck = "clock_ack" ("clock/ack", Producer::Any, 16, 0, 64)
            because "lockstep: every participant acknowledges; a stage under test may be any process";
    }
    events {
        /// The cycle event: notified right after the joint state of a cycle is published.
        CYCLE = ("ethercat/cycle", 1, 16);
        /// Event: new output process data.
        PROCESS_DATA_OUT_EVENT = ("bus/process_data_out/event", 1, 4);
        /// Event: new input process data.
        PROCESS_DATA_IN_EVENT = ("bus/process_data_in/event", 1, 4);
        /// Event: frames on the sim CAN bus.
        CAN_BUS_EVENT = ("bus/can/event", 4, 8);
        /// Event: the contact force of a cycle is published (wakes the planner).
        CONTACT_FORCE_EVENT = ("filter/contact_force/event", 1, 8);
        /// Lockstep only: a [`ClockTick`] is published (wakes bus readers and observers).
        CLOCK_EVENT = ("clock/tick/event", 1, 16);
        /// Lockstep only: a [`ClockAck`] is published (wakes the cycle master).
        CLOCK_ACK_EVENT = ("clock/ack/event", 16, 4);
    }
}

/// One event service of the registry.
#[derive(Debug)]
pub struct EventInfo {
    /// The constant's name in [`topics`].
    pub id: &'static str,
    /// The service: name below the namespace, notifier and listener limits.
    pub topic: EventTopic,
    /// What it signals.
    pub doc: &'static str,
}

/// One request-response service.
#[derive(Debug)]
pub struct RequestResponseInfo {
    /// The name below the namespace.
    pub suffix: &'static str,
    /// The request type.
    pub request: fn() -> TypeLayout,
    /// The response type.
    pub response: fn() -> TypeLayout,
    /// What it is for.
    pub doc: &'static str,
}

/// Every request-response service.
pub static REQUEST_RESPONSE: &[RequestResponseInfo] = &[RequestResponseInfo {
    suffix: crate::control::CONTROL_SERVICE,
    request: TypeLayout::of::<ControlRequest>,
    response: TypeLayout::of::<ControlResponse>,
    doc: "`touchplan status | stop | restart`: one server, the supervisor",
}];

/// How a subscriber finds its service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Open {
    /// Open it, or create it with the contract's QoS (a stage's way).
    OrCreate,
    /// Open it only if it exists (an observer's way: it never creates a stage's service).
    Existing,
}

/// One publish-subscribe topic of the registry, type-erased.
pub struct TopicInfo {
    /// The constant's name in [`topics`] (`JOINT_STATE`).
    pub id: &'static str,
    /// Short name for command lines and reports (`joint_state`).
    pub key: &'static str,
    /// The name below the namespace (`ethercat/joint_state`).
    pub suffix: &'static str,
    /// Its QoS.
    pub qos: PubSubQos,
    /// Who may publish on it.
    pub producer: Producer,
    /// What it carries.
    pub doc: &'static str,
    /// Why its QoS is what it is.
    pub why: &'static str,
    /// The iceoryx2 type name of its samples.
    pub type_name: &'static str,
    /// The Rust name of its sample type.
    pub rust_name: &'static str,
    /// Size of a sample (bytes).
    pub size: usize,
    ops: &'static (dyn Ops + Sync),
}

impl Debug for TopicInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TopicInfo")
            .field("key", &self.key)
            .field("suffix", &self.suffix)
            .field("type_name", &self.type_name)
            .field("qos", &self.qos)
            .field("producer", &self.producer)
            .finish()
    }
}

impl PartialEq for TopicInfo {
    fn eq(&self, other: &Self) -> bool {
        std::ptr::eq(self, other)
    }
}
impl Eq for TopicInfo {}

impl TopicInfo {
    /// `<namespace>/<suffix>`.
    pub fn name(&self, ns: &Namespace) -> String {
        ns.join(self.suffix)
    }

    /// Position in [`TOPICS`].
    pub fn index(&'static self) -> usize {
        TOPICS
            .iter()
            .position(|t| std::ptr::eq(t, self))
            .unwrap_or(usize::MAX)
    }

    /// Whether a client outside the pipeline may publish on it ([`Producer::Any`]).
    pub fn admits_external_publishers(&self) -> bool {
        self.producer == Producer::Any
    }

    /// The layout of its sample type.
    pub fn layout(&self) -> TypeLayout {
        self.ops.layout()
    }

    /// The JSON schema of its samples (a standalone document).
    pub fn schema(&self) -> serde_json::Value {
        self.ops.schema()
    }

    /// Whether its sample type is `T`.
    pub fn is<T: Contract>(&self) -> bool {
        self.type_name == T::TYPE_NAME
    }

    /// A type-erased subscriber with a buffer of `buffer` samples (clamped to the QoS); with
    /// [`Open::Existing`], `Ok(None)` when the service does not exist.
    pub fn subscribe(
        &'static self,
        node: &IoxNode,
        ns: &Namespace,
        buffer: usize,
        open: Open,
    ) -> Result<Option<DynSubscriber>, ServiceError> {
        self.ops.subscribe(self, node, ns, buffer, open)
    }

    /// Whether the service exists, and if so its publishers and subscribers right now (opens
    /// no port).
    pub fn status(
        &self,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<Option<ServiceStatus>, ServiceError> {
        self.ops.status(self, node, ns)
    }

    /// A type-erased publisher (stamps `seq` and `t_produced_ns` like [`Publisher::send`]).
    pub fn publisher(
        &'static self,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<DynPublisher, ServiceError> {
        self.ops.publisher(self, node, ns)
    }

    /// A sample of this topic read from JSON (strictly: see [`crate::json`]).
    pub fn sample_from_json(&'static self, v: &serde_json::Value) -> Result<RawSample, JsonError> {
        let mut s = RawSample::empty(self);
        self.ops.read_json(v, &mut s.data)?;
        Ok(s)
    }
}

/// The topic of `key` (`joint_state`), `suffix` (`ethercat/joint_state`) or constant name
/// (`JOINT_STATE`).
pub fn find(name: &str) -> Option<&'static TopicInfo> {
    TOPICS
        .iter()
        .find(|t| t.key == name || t.suffix == name || t.id == name)
}

/// The registry topic of a typed topic.
pub fn info<T: Contract>(topic: &Topic<T>) -> Option<&'static TopicInfo> {
    TOPICS
        .iter()
        .find(|t| t.suffix == topic.suffix && t.is::<T>())
}

/// Every contract type of the registry (topics' and services' types and the types they hold),
/// each after the types it holds.
pub fn types() -> Vec<TypeLayout> {
    fn visit(t: TypeLayout, out: &mut Vec<TypeLayout>) {
        if out.iter().any(|o| o.type_name == t.type_name) {
            return;
        }
        for f in t.fields {
            if let Some(nested) = f.nested {
                visit(nested(), out);
            }
        }
        out.push(t);
    }
    let mut out = Vec::new();
    for t in TOPICS {
        visit(t.layout(), &mut out);
    }
    for s in REQUEST_RESPONSE {
        visit((s.request)(), &mut out);
        visit((s.response)(), &mut out);
    }
    out
}

/// The ports on an existing service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceStatus {
    /// Publishers connected.
    pub publishers: usize,
    /// Subscribers connected.
    pub subscribers: usize,
}

/// Sample bytes, aligned for every contract type.
#[derive(Clone, Copy)]
#[repr(C, align(8))]
struct RawData([u8; MAX_SAMPLE_SIZE]);

/// A copy of one sample of any topic (no allocation).
#[derive(Clone, Copy)]
pub struct RawSample {
    topic: &'static TopicInfo,
    publisher: u128,
    pid: u32,
    data: RawData,
}

impl Debug for RawSample {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RawSample")
            .field("topic", &self.topic.suffix)
            .field("header", &self.header())
            .finish()
    }
}

impl RawSample {
    fn empty(topic: &'static TopicInfo) -> Self {
        Self {
            topic,
            publisher: 0,
            pid: 0,
            data: RawData([0; MAX_SAMPLE_SIZE]),
        }
    }

    /// A sample of `topic` holding `value`; `None` if `T` is not the topic's type.
    pub fn new<T: Contract>(topic: &'static TopicInfo, value: &T) -> Option<Self> {
        if !topic.is::<T>() || size_of::<T>() > MAX_SAMPLE_SIZE {
            return None;
        }
        let mut s = Self::empty(topic);
        // SAFETY: the buffer holds at least size_of::<T>() bytes, aligned to 8 >= align_of::<T>()
        // (every contract type's alignment); T is plain old data.
        unsafe { std::ptr::write(s.data.0.as_mut_ptr().cast::<T>(), *value) };
        Some(s)
    }

    /// The topic.
    pub fn topic(&self) -> &'static TopicInfo {
        self.topic
    }

    /// The iceoryx2 id of the publisher it came from (0: not received).
    pub fn publisher_id(&self) -> u128 {
        self.publisher
    }

    /// The process id of the node that published it (0: unknown or not received).
    pub fn origin_pid(&self) -> u32 {
        self.pid
    }

    /// The typed value, if `T` is the topic's type.
    pub fn get<T: Contract>(&self) -> Option<T> {
        if !self.topic.is::<T>() {
            return None;
        }
        // SAFETY: the bytes were written from a T (same type name, hence same type: type names
        // are unique, tested), aligned (see `new`); any bit pattern is a valid contract type.
        Some(unsafe { std::ptr::read(self.data.0.as_ptr().cast::<T>()) })
    }

    /// The sample's header.
    pub fn header(&self) -> Header {
        self.topic.ops.header(&self.data)
    }

    /// The sample's header, mutable (every topic's sample starts with its header).
    pub fn set_header(&mut self, h: Header) {
        self.topic.ops.set_header(&mut self.data, h);
    }

    /// The sample as a JSON value.
    pub fn to_json(&self) -> serde_json::Value {
        self.topic.ops.to_value(&self.data)
    }

    /// Appends the sample's JSON to `out`.
    pub fn write_json(&self, out: &mut Vec<u8>) -> Result<(), serde_json::Error> {
        self.topic.ops.write_json(&self.data, out)
    }
}

/// A subscriber of any topic.
pub struct DynSubscriber {
    topic: &'static TopicInfo,
    inner: Box<dyn ErasedSubscriber>,
}

impl DynSubscriber {
    /// The topic.
    pub fn topic(&self) -> &'static TopicInfo {
        self.topic
    }

    /// The next sample in order, copied out of shared memory.
    pub fn receive(&self) -> Result<Option<RawSample>, PortError> {
        let mut s = RawSample::empty(self.topic);
        match self.inner.receive(&mut s)? {
            true => Ok(Some(s)),
            false => Ok(None),
        }
    }

    /// Publishers connected right now.
    pub fn publishers(&self) -> usize {
        self.inner.publishers()
    }
}

/// A publisher on any topic.
pub struct DynPublisher {
    topic: &'static TopicInfo,
    inner: Box<dyn ErasedPublisher>,
}

impl DynPublisher {
    /// The topic.
    pub fn topic(&self) -> &'static TopicInfo {
        self.topic
    }

    /// Sends `sample`, stamping its header's `seq` and `t_produced_ns`.
    pub fn send(&mut self, sample: &RawSample) -> Result<(), PortError> {
        self.check(sample)?;
        self.inner.send(sample, true)
    }

    /// Sends `sample` exactly as it is, header included (relays and replays).
    pub fn send_unstamped(&mut self, sample: &RawSample) -> Result<(), PortError> {
        self.check(sample)?;
        self.inner.send(sample, false)
    }

    /// Subscribers connected right now.
    pub fn subscribers(&self) -> usize {
        self.inner.subscribers()
    }

    fn check(&self, sample: &RawSample) -> Result<(), PortError> {
        if std::ptr::eq(sample.topic, self.topic) || sample.topic.type_name == self.topic.type_name
        {
            Ok(())
        } else {
            Err(PortError::Send(format!(
                "a {} sample on {}",
                sample.topic.type_name, self.topic.suffix
            )))
        }
    }
}

/// The functions of one topic's type, behind [`TopicInfo`].
trait Ops {
    fn layout(&self) -> TypeLayout;
    fn schema(&self) -> serde_json::Value;
    fn header(&self, data: &RawData) -> Header;
    fn set_header(&self, data: &mut RawData, h: Header);
    fn to_value(&self, data: &RawData) -> serde_json::Value;
    fn write_json(&self, data: &RawData, out: &mut Vec<u8>) -> Result<(), serde_json::Error>;
    fn read_json(&self, v: &serde_json::Value, data: &mut RawData) -> Result<(), JsonError>;
    fn subscribe(
        &self,
        info: &'static TopicInfo,
        node: &IoxNode,
        ns: &Namespace,
        buffer: usize,
        open: Open,
    ) -> Result<Option<DynSubscriber>, ServiceError>;
    fn publisher(
        &self,
        info: &'static TopicInfo,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<DynPublisher, ServiceError>;
    fn status(
        &self,
        info: &TopicInfo,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<Option<ServiceStatus>, ServiceError>;
}

trait ErasedSubscriber {
    fn receive(&self, into: &mut RawSample) -> Result<bool, PortError>;
    fn publishers(&self) -> usize;
}

trait ErasedPublisher {
    fn send(&mut self, sample: &RawSample, stamp: bool) -> Result<(), PortError>;
    fn subscribers(&self) -> usize;
}

struct Typed<T>(PhantomData<fn() -> T>);

/// What a topic's sample type is: every bound the erased functions need.
trait Sample: Contract + JsonForm + serde::Serialize + HasHeader + ZeroCopySend + Debug + Send {}
impl<T: Contract + JsonForm + serde::Serialize + HasHeader + ZeroCopySend + Debug + Send> Sample
    for T
{
}

fn read<T: Contract>(data: &RawData) -> T {
    // SAFETY: RawData holds MAX_SAMPLE_SIZE >= size_of::<T>() bytes (a topic's type), aligned
    // to 8; any bit pattern is a valid contract type.
    unsafe { std::ptr::read(data.0.as_ptr().cast::<T>()) }
}

fn write<T: Contract>(data: &mut RawData, v: T) {
    // SAFETY: as in `read`.
    unsafe { std::ptr::write(data.0.as_mut_ptr().cast::<T>(), v) }
}

impl<T: Sample> Ops for Typed<T> {
    fn layout(&self) -> TypeLayout {
        TypeLayout::of::<T>()
    }
    fn schema(&self) -> serde_json::Value {
        crate::json::schema_document::<T>()
    }
    fn header(&self, data: &RawData) -> Header {
        *read::<T>(data).header()
    }
    fn set_header(&self, data: &mut RawData, h: Header) {
        let mut v = read::<T>(data);
        *v.header_mut() = h;
        write(data, v);
    }
    fn to_value(&self, data: &RawData) -> serde_json::Value {
        serde_json::to_value(read::<T>(data)).unwrap_or(serde_json::Value::Null)
    }
    fn write_json(&self, data: &RawData, out: &mut Vec<u8>) -> Result<(), serde_json::Error> {
        serde_json::to_writer(out, &read::<T>(data))
    }
    fn read_json(&self, v: &serde_json::Value, data: &mut RawData) -> Result<(), JsonError> {
        write(data, T::from_json(v)?);
        Ok(())
    }
    fn subscribe(
        &self,
        info: &'static TopicInfo,
        node: &IoxNode,
        ns: &Namespace,
        buffer: usize,
        open: Open,
    ) -> Result<Option<DynSubscriber>, ServiceError> {
        let t: Topic<T> = typed(info);
        let factory = match open {
            Open::OrCreate => t.open(node, ns)?,
            Open::Existing => match t.open_existing(node, ns)? {
                Some(f) => f,
                None => return Ok(None),
            },
        };
        let sub = t.subscriber_on(&factory, ns, buffer)?;
        Ok(Some(DynSubscriber {
            topic: info,
            inner: Box::new(TypedSubscriber { sub, factory }),
        }))
    }
    fn publisher(
        &self,
        info: &'static TopicInfo,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<DynPublisher, ServiceError> {
        let t: Topic<T> = typed(info);
        let factory = t.open(node, ns)?;
        let publisher = t.publisher(node, ns)?;
        Ok(DynPublisher {
            topic: info,
            inner: Box::new(TypedPublisher { publisher, factory }),
        })
    }
    fn status(
        &self,
        info: &TopicInfo,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<Option<ServiceStatus>, ServiceError> {
        Self::status_of(info, node, ns)
    }
}

impl<T: Sample> Typed<T> {
    fn status_of(
        info: &TopicInfo,
        node: &IoxNode,
        ns: &Namespace,
    ) -> Result<Option<ServiceStatus>, ServiceError> {
        use iceoryx2::prelude::PortFactory as _;
        let t: Topic<T> = typed(info);
        Ok(t.open_existing(node, ns)?.map(|f| ServiceStatus {
            publishers: f.dynamic_config().number_of_publishers(),
            subscribers: f.dynamic_config().number_of_subscribers(),
        }))
    }
}

/// The typed handle of a registry entry.
fn typed<T: Contract>(info: &TopicInfo) -> Topic<T> {
    topic(
        info.suffix,
        info.producer,
        info.qos.max_publishers,
        info.qos.history,
        info.qos.subscriber_max_buffer,
    )
}

type Factory<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Service, T, ()>;

struct TypedSubscriber<T: Sample> {
    sub: IoxSubscriber<Service, T, ()>,
    factory: Factory<T>,
}

impl<T: Sample> ErasedSubscriber for TypedSubscriber<T> {
    fn receive(&self, into: &mut RawSample) -> Result<bool, PortError> {
        use iceoryx2::service::header::payload_header::PayloadHeader as _;
        match self.sub.receive() {
            Ok(Some(s)) => {
                write(&mut into.data, *s.payload());
                into.publisher = s.header().publisher_id().value();
                into.pid = s
                    .header()
                    .node_id()
                    .pid::<Service>()
                    .map_or(0, |p| p.value() as u32);
                Ok(true)
            }
            Ok(None) => Ok(false),
            Err(e) => Err(PortError::Receive(format!("{e:?}"))),
        }
    }
    fn publishers(&self) -> usize {
        use iceoryx2::prelude::PortFactory as _;
        self.factory.dynamic_config().number_of_publishers()
    }
}

struct TypedPublisher<T: Sample> {
    publisher: Publisher<T>,
    factory: Factory<T>,
}

impl<T: Sample> ErasedPublisher for TypedPublisher<T> {
    fn send(&mut self, sample: &RawSample, stamp: bool) -> Result<(), PortError> {
        let v = read::<T>(&sample.data);
        if stamp {
            self.publisher.send(v)
        } else {
            self.publisher.send_unstamped(v)
        }
    }
    fn subscribers(&self) -> usize {
        use iceoryx2::prelude::PortFactory as _;
        self.factory.dynamic_config().number_of_subscribers()
    }
}
