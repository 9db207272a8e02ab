//! The iceoryx2 ports of one side: ping and pong services, events, the epoll waiter.

use super::*;

/// The iceoryx2 ports of one side.
pub(super) struct IoxPorts<const N: usize> {
    _node: IoxNode,
    publisher: IoxPublisher<Service, ProbePing<N>, ()>,
    subscriber: IoxSubscriber<Service, ProbePing<N>, ()>,
    notifier: Notifier<Service>,
    listener: Listener<Service>,
    waiter: std::cell::RefCell<touchplan_runtime::Waiter>,
}

pub(super) fn iox<T: std::fmt::Debug>(what: &str, name: &str) -> impl FnOnce(T) -> anyhow::Error {
    let m = format!("{what} {name}");
    move |e| anyhow::anyhow!("{m}: {e:?}")
}

impl<const N: usize> IoxPorts<N> {
    /// Ports of the initiator (`initiator = true`: publishes ping, subscribes pong) or the
    /// responder (the other way round).
    pub(super) fn open(ns: &Namespace, initiator: bool) -> anyhow::Result<Self> {
        let settings = touchplan_ipc::IoxSettings::from_env();
        let node = touchplan_runtime::create_node(
            if initiator {
                "probe-ping"
            } else {
                "probe-pong"
            },
            &settings,
        )
        .context("creating the node")?;
        let ping = ns.join("probe/ping");
        let pong = ns.join("probe/pong");
        let (out, inp) = if initiator {
            (&ping, &pong)
        } else {
            (&pong, &ping)
        };
        let pubsub = |name: &str| {
            let sn = ServiceName::new(name).map_err(iox("service name", name))?;
            node.service_builder(&sn)
                .publish_subscribe::<ProbePing<N>>()
                .max_publishers(1)
                .max_subscribers(1)
                .history_size(0)
                .subscriber_max_buffer_size(4)
                .enable_safe_overflow(true)
                .open_or_create()
                .map_err(iox("cannot open", name))
        };
        let event = |name: &str| {
            let name = format!("{name}/event");
            let sn = ServiceName::new(&name).map_err(iox("service name", &name))?;
            node.service_builder(&sn)
                .event()
                .max_notifiers(1)
                .max_listeners(1)
                .open_or_create()
                .map_err(iox("cannot open", &name))
        };
        let publisher = pubsub(out)?
            .publisher_builder()
            .create()
            .map_err(iox("publisher on", out))?;
        let subscriber = pubsub(inp)?
            .subscriber_builder()
            .buffer_size(4)
            .create()
            .map_err(iox("subscriber on", inp))?;
        let notifier = event(out)?
            .notifier_builder()
            .create()
            .map_err(iox("notifier on", out))?;
        let listener = event(inp)?
            .listener_builder()
            .create()
            .map_err(iox("listener on", inp))?;
        let mut waiter = touchplan_runtime::Waiter::without_signals().context("epoll waiter")?;
        waiter.attach(&listener).context("attaching the listener")?;
        Ok(Self {
            _node: node,
            publisher,
            subscriber,
            notifier,
            listener,
            waiter: std::cell::RefCell::new(waiter),
        })
    }

    pub(super) fn send(&self, msg: &ProbePing<N>, notify: bool) -> anyhow::Result<()> {
        let s = self
            .publisher
            .loan_uninit()
            .map_err(|e| anyhow::anyhow!("loan: {e:?}"))?;
        s.write_payload(*msg)
            .send()
            .map_err(|e| anyhow::anyhow!("send: {e:?}"))?;
        if notify {
            self.notifier
                .notify()
                .map_err(|e| anyhow::anyhow!("notify: {e:?}"))?;
        }
        Ok(())
    }

    /// Receives the next message, waiting as `mode` says. `None` when `timeout` passed or a
    /// stop was requested.
    pub(super) fn recv(
        &self,
        mode: Mode,
        timeout: Duration,
    ) -> anyhow::Result<Option<ProbePing<N>>> {
        let t0 = Instant::now();
        let mut spins = 0u32;
        loop {
            if let Some(s) = self
                .subscriber
                .receive()
                .map_err(|e| anyhow::anyhow!("receive: {e:?}"))?
            {
                return Ok(Some(*s.payload()));
            }
            if mode == Mode::Epoll {
                let deadline = monotonic_ns() + 100_000_000;
                match self.waiter.borrow_mut().wait(Some(deadline))? {
                    touchplan_runtime::Wake::Ready(_) => {
                        self.listener
                            .try_wait(|_| {})
                            .map_err(|e| anyhow::anyhow!("listener try_wait: {e:?}"))?;
                    }
                    _ => {
                        if stop_requested() || t0.elapsed() >= timeout {
                            return Ok(None);
                        }
                    }
                }
            } else if mode == Mode::Listener {
                self.listener
                    .timed_wait(|_| {}, Duration::from_millis(100))
                    .map_err(|e| anyhow::anyhow!("listener wait: {e:?}"))?;
                if stop_requested() || t0.elapsed() >= timeout {
                    return Ok(None);
                }
            } else {
                std::hint::spin_loop();
                spins = spins.wrapping_add(1);
                if spins & 4095 == 0 && (stop_requested() || t0.elapsed() >= timeout) {
                    return Ok(None);
                }
            }
        }
    }
}
