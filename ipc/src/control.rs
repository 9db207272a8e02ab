//! The running supervisor's control service: `touchplan status | stop | restart STAGE`.
//!
//! One iceoryx2 request-response service, `<namespace>/supervisor/control`, with
//! [`ControlRequest`] / [`ControlResponse`] (both in the contract table, `ipc/LAYOUT.md`). The
//! supervisor is its only server (`max_servers = 1`: a second supervisor in the same namespace is
//! refused at start), and answers every request with the whole table of stages, so a client needs
//! one round trip for anything. The server is polled from the supervisor's 10 ms watch; a call
//! therefore takes up to about 10 ms.
//!
//! ```no_run
//! use std::time::Duration;
//! use touchplan_ipc::{ControlRequest, IoxNode, Namespace, control::ControlClient};
//!
//! // `node`: e.g. `touchplan_runtime::create_node("status", &IoxSettings::from_env())?`
//! fn status(node: &IoxNode) -> Result<(), Box<dyn std::error::Error>> {
//!     let client = ControlClient::open(node, &Namespace::default())?;
//!     let request = ControlRequest::new(ControlRequest::STATUS, "");
//!     let answer = client.call(request, Duration::from_secs(1))?;
//!     for s in answer.stages() {
//!         println!("{} pid {} restarts {}", s.stage_name(), s.pid, s.restarts);
//!     }
//!     Ok(())
//! }
//! ```

use crate::services::{IoxNode, Namespace, PortError, Service, ServiceError, service_name};
use crate::types::{ControlRequest, ControlResponse};
use iceoryx2::port::client::Client;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// The service name's suffix under the namespace.
pub const CONTROL_SERVICE: &str = "supervisor/control";

type Factory = iceoryx2::service::port_factory::request_response::PortFactory<
    Service,
    ControlRequest,
    (),
    ControlResponse,
    (),
>;

/// Errors of a control call.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The service could not be opened.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// Sending or receiving failed.
    #[error(transparent)]
    Port(#[from] PortError),
    /// No supervisor answered in time.
    #[error("no answer from a supervisor in namespace {namespace} within {timeout:?}")]
    Timeout {
        /// The namespace asked.
        namespace: String,
        /// How long the client waited.
        timeout: Duration,
    },
}

fn open(node: &IoxNode, ns: &Namespace) -> Result<Factory, ServiceError> {
    let full = ns.join(CONTROL_SERVICE);
    let factory = node
        .service_builder(&service_name(&full)?)
        .request_response::<ControlRequest, ControlResponse>()
        .max_servers(1)
        .max_clients(8)
        .max_active_requests_per_client(2)
        .max_response_buffer_size(2)
        .max_nodes(12)
        .enable_safe_overflow_for_requests(true)
        .enable_safe_overflow_for_responses(true)
        .open_or_create()
        .map_err(ServiceError::iceoryx("cannot open", full.clone()))?;
    let sc = factory.static_config();
    if sc.max_servers() != 1 {
        return Err(ServiceError::QosMismatch {
            service: full,
            found: format!("max_servers={}", sc.max_servers()),
            expected: "max_servers=1".into(),
        });
    }
    Ok(factory)
}

/// The supervisor's side: answers requests.
pub struct ControlServer {
    server: Server<Service, ControlRequest, (), ControlResponse, ()>,
    _factory: Factory,
}

impl ControlServer {
    /// Creates the only server of the namespace (fails if another supervisor serves it).
    pub fn create(node: &IoxNode, ns: &Namespace) -> Result<Self, ServiceError> {
        let factory = open(node, ns)?;
        let server = factory
            .server_builder()
            .create()
            .map_err(ServiceError::iceoryx(
                "cannot serve (is another supervisor running in this namespace?)",
                ns.join(CONTROL_SERVICE),
            ))?;
        Ok(Self {
            server,
            _factory: factory,
        })
    }

    /// Answers every waiting request with `answer(request)`; returns how many were answered.
    pub fn poll(
        &self,
        mut answer: impl FnMut(&ControlRequest) -> ControlResponse,
    ) -> Result<usize, PortError> {
        let mut n = 0;
        while let Some(active) = self
            .server
            .receive()
            .map_err(|e| PortError::Receive(format!("{e:?}")))?
        {
            let response = answer(active.payload());
            active
                .send_copy(response)
                .map_err(|e| PortError::Send(format!("{e:?}")))?;
            n += 1;
        }
        Ok(n)
    }
}

/// A client of the running supervisor (the `touchplan` command, tools, tests).
pub struct ControlClient {
    client: Client<Service, ControlRequest, (), ControlResponse, ()>,
    namespace: String,
    _factory: Factory,
}

impl ControlClient {
    /// Opens the control service of a namespace.
    pub fn open(node: &IoxNode, ns: &Namespace) -> Result<Self, ServiceError> {
        let factory = open(node, ns)?;
        let client = factory
            .client_builder()
            .create()
            .map_err(ServiceError::iceoryx(
                "cannot create a client of",
                ns.join(CONTROL_SERVICE),
            ))?;
        Ok(Self {
            client,
            namespace: ns.to_string(),
            _factory: factory,
        })
    }

    /// How many servers the service has now: 1 while a supervisor serves the namespace, 0 when
    /// none does (a call would only time out).
    pub fn servers(&self) -> usize {
        self._factory.dynamic_config().number_of_servers()
    }

    /// Sends `request` and waits up to `timeout` for the answer (polling every millisecond).
    pub fn call(
        &self,
        request: ControlRequest,
        timeout: Duration,
    ) -> Result<ControlResponse, ControlError> {
        let t0 = Instant::now();
        let pending = self
            .client
            .send_copy(request)
            .map_err(|e| PortError::Send(format!("{e:?}")))?;
        loop {
            if let Some(r) = pending
                .receive()
                .map_err(|e| PortError::Receive(format!("{e:?}")))?
            {
                return Ok(*r.payload());
            }
            if t0.elapsed() >= timeout {
                return Err(ControlError::Timeout {
                    namespace: self.namespace.clone(),
                    timeout,
                });
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
