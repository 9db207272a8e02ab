//! The ethercrab backend: a real EtherCAT MainDevice on a raw socket.
//!
//! - Start-up and re-initialisation use ethercrab (discovery, SII, CoE, DC, state machine),
//!   run by our own TX/RX loop over `PduTx`/`PduRx` ([`driver`]): a late or unsolicited reply
//!   is dropped and counted, never the end of the bus (ethercrab issue #293 ends
//!   `ethercrab::std::tx_rx_task` instead). Start-up timeouts are generous
//!   (`startup_pdu_timeout_ms`); a bring-up advances within each cycle's time budget while the
//!   stage keeps its heartbeat ([`bringup`]).
//! - The cyclic exchange is our own frame ([`cyclic`]): the cycle number, the DC reference's
//!   time, the LRW of the process image, the AL status of every SubDevice. It waits at most
//!   `cycle_timeout_us`; a reply for another cycle is late: dropped and counted
//!   ([`EthercrabCounters::late`]); no reply is a missed cycle. A good exchange needs the LRW's
//!   working counter, every SubDevice answering and all in OP.
//! - No good exchange for `bus_lost_ms` is the bus lost: the backend re-initialises it every
//!   `reinit_interval_ms` until it is back in OP (the drives then come back disabled: the
//!   cycle decides when they may be enabled again).
//! - With `[drive.dc]` the next tick of the stage is moved so that cycle frames pass the DC
//!   reference at `dc_frame_phase_us` after SYNC0 ([`phase`]).
//! - SAFE-OP -> OP is requested with cyclic frames flowing (safe outputs: controlword 0), as
//!   drives expect.

pub mod bringup;
pub mod cyclic;
pub mod driver;
pub mod phase;
pub mod socket;
pub mod topology;

use super::{Backend, BackendError, ExchangeStatus};
use crate::config::{EthercatConfig, EthercrabConfig};
use crate::errors;
use bringup::{BringUpError, Brought, Plan};
use core::future::Future;
use core::pin::Pin;
use core::task::Poll;
use cyclic::CyclicFrame;
use driver::Driver;
use ethercrab::{MainDevice, MainDeviceConfig, PduStorage, RetryBehaviour, Timeouts};
use phase::PhaseLock;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;
use touchplan_drive::subdevice::Direction;
use touchplan_drive::{AxisInputs, AxisOutputs, cia402::statusword};
use touchplan_ipc::monotonic_ns;

/// The bus: frames out, frames in (a raw socket; a test's in-process wire).
pub trait Wire: Send {
    /// Sends one frame.
    fn send(&self, frame: &[u8]) -> std::io::Result<()>;
    /// Reads one queued frame, never blocking.
    fn try_recv(&self, buf: &mut [u8]) -> std::io::Result<Option<usize>>;
    /// Waits until a frame is readable or CLOCK_MONOTONIC reaches `deadline_ns`.
    fn wait_readable(&self, deadline_ns: u64) -> std::io::Result<bool>;
}

impl Wire for socket::RawSocket {
    fn send(&self, frame: &[u8]) -> std::io::Result<()> {
        socket::RawSocket::send(self, frame)
    }
    fn try_recv(&self, buf: &mut [u8]) -> std::io::Result<Option<usize>> {
        socket::RawSocket::try_recv(self, buf)
    }
    fn wait_readable(&self, deadline_ns: u64) -> std::io::Result<bool> {
        socket::RawSocket::wait_readable(self, deadline_ns)
    }
}

const MAX_FRAMES: usize = 16;
const MAX_PDU_DATA: usize = PduStorage::element_size(1100);
type Storage = PduStorage<MAX_FRAMES, MAX_PDU_DATA>;
static STORAGE: [Storage; 4] = [
    Storage::new(),
    Storage::new(),
    Storage::new(),
    Storage::new(),
];
static NEXT_STORAGE: AtomicUsize = AtomicUsize::new(0);

/// Counters of the ethercrab backend.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EthercrabCounters {
    /// Good exchanges.
    pub good: u64,
    /// Exchanges without a reply in time.
    pub timeouts: u64,
    /// Replies for an earlier cycle (late): dropped.
    pub late: u64,
    /// Replies with a wrong working counter.
    pub bad_wkc: u64,
    /// Replies with a SubDevice not in OP (or an AL error).
    pub not_op: u64,
    /// Other frames on the wire: dropped.
    pub foreign: u64,
    /// Times the bus was lost.
    pub lost: u64,
    /// Bring-up attempts.
    pub bring_ups: u64,
    /// Successful bring-ups (the first included).
    pub ups: u64,
}

type BringUpFuture = Pin<Box<dyn Future<Output = Result<Brought, BringUpError>> + Send>>;
type OpFuture = Pin<Box<dyn Future<Output = Result<(), ethercrab::error::Error>> + Send>>;
type CodesFuture = Pin<Box<dyn Future<Output = Vec<u16>> + Send>>;

enum Phase {
    /// Down; the next attempt at this time.
    Idle { next_ns: u64 },
    /// ethercrab is bringing the bus to SAFE-OP.
    BringUp { fut: BringUpFuture, since_ns: u64 },
    /// Cyclic frames in SAFE-OP before OP is requested.
    SafeOp { good: u32, since_ns: u64 },
    /// OP requested (AL control).
    RequestOp { fut: OpFuture, since_ns: u64 },
    /// Cyclic frames until every SubDevice is in OP.
    WaitOp { since_ns: u64 },
    /// A refused transition: reading the AL status codes for the log.
    Diagnose { fut: CodesFuture },
    /// Process data flowing.
    Up,
}

/// The ethercrab backend (see the module docs).
pub struct EthercrabBackend {
    md: &'static MainDevice<'static>,
    driver: Driver,
    plan: Arc<Plan>,
    cfg: EthercrabConfig,
    cycle_timeout_ns: u64,
    bus_lost_ns: u64,
    phase: Phase,
    brought: Option<Brought>,
    frame: Option<CyclicFrame>,
    rx: Box<[u8; 2048]>,
    last_good_ns: u64,
    ever_up: bool,
    lock: Option<PhaseLock>,
    correction_ns: i64,
    powered: bool,
    error_code: u32,
    io_values: Vec<u8>,
    counters: EthercrabCounters,
    up_since_ns: u64,
    down_since_ns: u64,
}

fn ecat(what: &str, e: impl std::fmt::Display) -> BackendError {
    BackendError::Ethercat(format!("{what}: {e}"))
}

impl EthercrabBackend {
    /// Opens the raw socket on `[ethercrab] interface`; the bus is brought up by the
    /// exchanges that follow.
    pub fn start(cfg: &EthercatConfig) -> Result<Self, BackendError> {
        let e = cfg
            .ethercrab
            .as_ref()
            .ok_or_else(|| BackendError::Ethercat("backend ethercrab needs [ethercrab]".into()))?;
        let sock = socket::RawSocket::open(&e.interface)
            .map_err(|err| ecat(&format!("cannot open a raw socket on {}", e.interface), err))?;
        Self::with_wire(cfg, Box::new(sock))
    }

    /// The backend on any wire (tests: an in-process emulator).
    pub fn with_wire(cfg: &EthercatConfig, wire: Box<dyn Wire>) -> Result<Self, BackendError> {
        let e = cfg
            .ethercrab
            .clone()
            .ok_or_else(|| BackendError::Ethercat("backend ethercrab needs [ethercrab]".into()))?;
        let i = NEXT_STORAGE.fetch_add(1, Ordering::SeqCst);
        let storage = STORAGE.get(i).ok_or_else(|| {
            BackendError::Ethercat("at most 4 ethercrab backends per process".into())
        })?;
        let (tx, rx, pdu_loop) = storage
            .try_split()
            .map_err(|()| BackendError::Ethercat("PDU storage already split".into()))?;
        let timeouts = Timeouts {
            pdu: Duration::from_millis(e.startup_pdu_timeout_ms),
            mailbox_response: Duration::from_millis(e.mailbox_timeout_ms),
            mailbox_echo: Duration::from_millis(e.mailbox_timeout_ms),
            state_transition: Duration::from_millis(e.state_transition_timeout_ms),
            eeprom: Duration::from_millis(e.mailbox_timeout_ms.max(e.startup_pdu_timeout_ms)),
            ..Default::default()
        };
        let any_dc = cfg.drives.iter().any(|d| d.dc.is_some_and(|c| c.sync0));
        let md: &'static MainDevice<'static> = Box::leak(Box::new(MainDevice::new(
            pdu_loop,
            timeouts,
            MainDeviceConfig {
                dc_static_sync_iterations: if any_dc {
                    e.dc_static_sync_iterations
                } else {
                    0
                },
                retry_behaviour: RetryBehaviour::Count(2),
            },
        )));
        let plan = Arc::new(Plan {
            drives: cfg.drives.clone(),
            subdevices: cfg.subdevices.clone(),
            mode: cfg.mode.code(),
            cycle_ns: cfg.cycle_period_us * 1000,
            dc_start_delay_ns: e.dc_start_delay_ms * 1_000_000,
            dc_frame_phase_ns: e.dc_frame_phase_us * 1000,
        });
        let io_len: usize = cfg.subdevices.iter().map(|s| s.io.len()).sum();
        Ok(Self {
            md,
            driver: Driver::new(tx, rx, wire),
            plan,
            cycle_timeout_ns: e.cycle_timeout_ns(cfg.cycle_period_us),
            bus_lost_ns: cfg.bus_lost_ns(),
            cfg: e,
            phase: Phase::Idle { next_ns: 0 },
            brought: None,
            frame: None,
            rx: Box::new([0; 2048]),
            last_good_ns: 0,
            ever_up: false,
            lock: None,
            correction_ns: 0,
            powered: false,
            error_code: errors::BUS_DOWN,
            io_values: vec![0; io_len],
            counters: EthercrabCounters::default(),
            up_since_ns: 0,
            down_since_ns: monotonic_ns(),
        })
    }

    /// The counters.
    pub fn counters(&self) -> &EthercrabCounters {
        &self.counters
    }

    /// The driver's counters (start-up frames, stray replies).
    pub fn driver_counters(&self) -> &driver::DriverStats {
        &self.driver.stats
    }

    /// The phase lock, with DC.
    pub fn phase_lock(&self) -> Option<&PhaseLock> {
        self.lock.as_ref()
    }

    /// The named I/O points and their last values (bits as 0/1).
    pub fn named_io(&self) -> impl Iterator<Item = (&str, u8)> {
        self.brought
            .iter()
            .flat_map(|b| b.io.iter())
            .zip(&self.io_values)
            .map(|(s, v)| (s.name.as_str(), *v))
    }

    /// The layout of the bus once brought up.
    pub fn brought(&self) -> Option<&Brought> {
        self.brought.as_ref()
    }

    fn fail(&mut self, now: u64, e: BringUpError) -> Result<(), BackendError> {
        self.error_code = match e {
            BringUpError::Mismatch(_) => errors::TOPOLOGY,
            BringUpError::Bus(_) if self.error_code >= errors::AL_BASE => self.error_code,
            BringUpError::Bus(_) => errors::BUS_DOWN,
        };
        if !self.ever_up && matches!(e, BringUpError::Mismatch(_)) {
            return Err(BackendError::Mismatch(e.to_string()));
        }
        let d = &self.driver.stats;
        tracing::warn!(
            error = %e,
            retry_in_ms = self.cfg.reinit_interval_ms,
            frames_sent = d.sent,
            replies = d.received,
            stray = d.stray,
            last_stray = ?d.last_stray,
            "EtherCAT bring-up failed"
        );
        self.phase = Phase::Idle {
            next_ns: now + self.cfg.reinit_interval_ms * 1_000_000,
        };
        Ok(())
    }

    /// Sends the cyclic frame of cycle `k` and waits for its reply until `deadline`: the reply,
    /// whose image is in `self.rx[..n]`.
    fn cyclic(
        &mut self,
        k: u64,
        deadline: u64,
    ) -> Result<Option<(cyclic::Reply, usize)>, BackendError> {
        let Some(frame) = self.frame.as_mut() else {
            return Ok(None);
        };
        frame.prepare(k);
        self.driver
            .wire
            .send(frame.bytes())
            .map_err(|e| ecat("send", e))?;
        loop {
            if !self
                .driver
                .wire
                .wait_readable(deadline)
                .map_err(|e| ecat("wait", e))?
            {
                self.counters.timeouts += 1;
                return Ok(None);
            }
            while let Some(n) = self
                .driver
                .wire
                .try_recv(&mut self.rx[..])
                .map_err(|e| ecat("recv", e))?
            {
                let Some(frame) = self.frame.as_ref() else {
                    return Ok(None);
                };
                match frame.parse(&self.rx[..n]) {
                    Some(r) if r.cycle == k => return Ok(Some((r, n))),
                    Some(_) => self.counters.late += 1,
                    None if cyclic::is_cyclic(&self.rx[..n]) => {} // our own frame, looped back
                    None => {
                        self.counters.foreign += 1;
                        self.driver.dispatch(&self.rx[..n]);
                    }
                }
            }
        }
    }

    fn reply_ok(&mut self, r: &cyclic::Reply, want_state: u16) -> bool {
        let Some(b) = self.brought.as_ref() else {
            return false;
        };
        if r.lrw_wkc != b.expected_wkc {
            self.counters.bad_wkc += 1;
            return false;
        }
        if usize::from(r.al_wkc) != b.stations.len() || r.al_status != want_state {
            self.counters.not_op += 1;
            return false;
        }
        true
    }

    /// The outputs every drive gets before OP: controlword 0 (disable voltage), targets 0.
    fn write_safe_outputs(&mut self) {
        let (Some(b), Some(f)) = (self.brought.as_ref(), self.frame.as_mut()) else {
            return;
        };
        let img = f.image_mut();
        for s in &b.slots {
            if let Some(dst) = img.get_mut(s.output..s.output + s.image.output_len) {
                s.image.encode_outputs(&AxisOutputs::default(), dst);
            }
        }
    }

    fn progress(&mut self, k: u64, now: u64, deadline: u64) -> Result<(), BackendError> {
        match &mut self.phase {
            Phase::Up => {}
            Phase::Idle { next_ns } => {
                if now >= *next_ns {
                    self.counters.bring_ups += 1;
                    let fut: BringUpFuture =
                        Box::pin(bringup::bring_up(self.md, self.plan.clone()));
                    self.phase = Phase::BringUp { fut, since_ns: now };
                    return self.progress(k, now, deadline);
                }
            }
            Phase::BringUp { fut, since_ns } => {
                let since = *since_ns;
                match self
                    .driver
                    .poll(fut.as_mut(), deadline)
                    .map_err(|e| ecat("wire", e))?
                {
                    Poll::Pending => {}
                    Poll::Ready(Err(e)) => return self.fail(now, e),
                    Poll::Ready(Ok(b)) => {
                        let frame =
                            CyclicFrame::new(b.pdi_start, b.pdi_len, b.dc.map(|d| d.reference))
                                .ok_or_else(|| {
                                    BackendError::Mismatch("process image too long".into())
                                })?;
                        tracing::info!(
                            subdevices = b.names.len(),
                            image_bytes = b.pdi_len,
                            wkc = b.expected_wkc,
                            dc = b.dc.is_some(),
                            ms = (monotonic_ns() - since) / 1_000_000,
                            "EtherCAT bus in SAFE-OP"
                        );
                        self.lock = b.dc.map(|d| {
                            PhaseLock::new(
                                self.plan.cycle_ns,
                                d.base_ns,
                                self.plan.dc_frame_phase_ns,
                            )
                        });
                        self.frame = Some(frame);
                        self.brought = Some(b);
                        self.phase = Phase::SafeOp {
                            good: 0,
                            since_ns: now,
                        };
                    }
                }
            }
            Phase::SafeOp { .. } | Phase::WaitOp { .. } => {
                let want = if matches!(self.phase, Phase::SafeOp { .. }) {
                    0x04
                } else {
                    0x08
                };
                self.write_safe_outputs();
                let reply = self.cyclic(k, deadline)?;
                let ok = reply.is_some_and(|(r, _)| self.reply_ok(&r, want));
                if let Some((r, _)) = reply
                    && let (Some(t), Some(l)) = (r.dc_time, self.lock.as_mut())
                {
                    self.correction_ns = l.update(t);
                }
                let failed = reply.is_some_and(|(r, _)| r.al_status & 0x10 != 0);
                let limit = self.cfg.state_transition_timeout_ms * 1_000_000;
                match &mut self.phase {
                    Phase::SafeOp { good, since_ns } => {
                        *good += u32::from(ok);
                        if failed || now.saturating_sub(*since_ns) > limit {
                            return self.diagnose();
                        }
                        if *good >= 10 {
                            let md = self.md;
                            let fut: OpFuture = Box::pin(async move {
                                ethercrab::Command::bwr(0x0120)
                                    .ignore_wkc()
                                    .send(md, 0x0008u16)
                                    .await
                            });
                            self.phase = Phase::RequestOp { fut, since_ns: now };
                        }
                    }
                    Phase::WaitOp { since_ns } => {
                        if ok {
                            self.phase = Phase::Up;
                            self.ever_up = true;
                            self.counters.ups += 1;
                            self.last_good_ns = now;
                            self.up_since_ns = now;
                            self.error_code = 0;
                            tracing::info!(
                                down_ms = (now - self.down_since_ns) / 1_000_000,
                                "EtherCAT bus in OP"
                            );
                        } else if failed || now.saturating_sub(*since_ns) > limit {
                            return self.diagnose();
                        }
                    }
                    _ => {}
                }
            }
            Phase::RequestOp { fut, since_ns } => {
                let since = *since_ns;
                match self
                    .driver
                    .poll(fut.as_mut(), deadline)
                    .map_err(|e| ecat("wire", e))?
                {
                    Poll::Pending => {}
                    Poll::Ready(Err(e)) => {
                        return self.fail(now, BringUpError::Bus(format!("SAFE-OP -> OP: {e}")));
                    }
                    Poll::Ready(Ok(())) => self.phase = Phase::WaitOp { since_ns: since },
                }
            }
            Phase::Diagnose { fut } => {
                if let Poll::Ready(codes) = self
                    .driver
                    .poll(fut.as_mut(), deadline)
                    .map_err(|e| ecat("wire", e))?
                {
                    let names = self
                        .brought
                        .as_ref()
                        .map(|b| b.names.clone())
                        .unwrap_or_default();
                    let mut first = 0;
                    for (i, c) in codes.iter().enumerate() {
                        if *c != 0 {
                            first = if first == 0 { *c } else { first };
                            tracing::warn!(
                                position = i,
                                name = names.get(i).map(String::as_str).unwrap_or("?"),
                                al_status_code = format!("{c:#06x}"),
                                "SubDevice refused OP"
                            );
                        }
                    }
                    self.error_code = errors::AL_BASE | u32::from(first);
                    return self.fail(
                        now,
                        BringUpError::Bus(format!(
                            "SAFE-OP -> OP refused, AL status code {first:#06x}"
                        )),
                    );
                }
            }
        }
        Ok(())
    }

    fn diagnose(&mut self) -> Result<(), BackendError> {
        let md = self.md;
        let stations = self
            .brought
            .as_ref()
            .map(|b| b.stations.clone())
            .unwrap_or_default();
        let fut: CodesFuture = Box::pin(async move {
            let mut out = Vec::with_capacity(stations.len());
            for s in stations {
                let c = ethercrab::Command::fprd(s, 0x0134)
                    .receive::<u16>(md)
                    .await
                    .unwrap_or(0);
                out.push(c);
            }
            out
        });
        self.phase = Phase::Diagnose { fut };
        Ok(())
    }

    /// Takes the correction of the next tick (DC phase lock, ns; 0 without DC).
    pub fn take_correction(&mut self) -> i64 {
        std::mem::take(&mut self.correction_ns)
    }
}

impl Backend for EthercrabBackend {
    fn name(&self) -> &'static str {
        "ethercrab"
    }

    fn exchange(
        &mut self,
        cycle: u64,
        t_cycle_ns: u64,
        outputs: &[AxisOutputs],
        inputs: &mut [AxisInputs],
    ) -> Result<ExchangeStatus, BackendError> {
        let now = monotonic_ns();
        let deadline = (t_cycle_ns + self.cycle_timeout_ns).max(now + self.cycle_timeout_ns / 2);
        if !matches!(self.phase, Phase::Up) {
            self.progress(cycle, now, deadline)?;
            return Ok(ExchangeStatus {
                working_counter_ok: false,
                powered: self.powered,
            });
        }
        if let (Some(b), Some(f)) = (self.brought.as_ref(), self.frame.as_mut()) {
            let img = f.image_mut();
            for (s, o) in b.slots.iter().zip(outputs) {
                if let Some(dst) = img.get_mut(s.output..s.output + s.image.output_len) {
                    s.image.encode_outputs(o, dst);
                }
            }
        }
        let reply = self.cyclic(cycle, deadline)?;
        let mut ok = false;
        if let Some((r, n)) = reply
            && self.reply_ok(&r, 0x08)
            && let (Some(b), Some(f)) = (self.brought.as_ref(), self.frame.as_ref())
        {
            let img = f.reply_image(&self.rx[..n]);
            let mut powered = true;
            for (s, i) in b.slots.iter().zip(inputs.iter_mut()) {
                s.image.decode_inputs(
                    img.get(s.input..s.input + s.image.input_len).unwrap_or(&[]),
                    i,
                );
                powered &= i.statusword & statusword::VOLTAGE_ENABLED != 0;
            }
            for (v, p) in self.io_values.iter_mut().zip(&b.io) {
                let byte = match p.direction {
                    Direction::Input => img.get(p.at).copied().unwrap_or(0),
                    Direction::Output => 0,
                };
                *v = p.bit.map_or(byte, |bit| (byte >> bit) & 1);
            }
            self.powered = powered;
            self.last_good_ns = now;
            self.counters.good += 1;
            if let (Some(t), Some(l)) = (r.dc_time, self.lock.as_mut()) {
                self.correction_ns = l.update(t);
            }
            ok = true;
        }
        if !ok && now.saturating_sub(self.last_good_ns) >= self.bus_lost_ns {
            self.counters.lost += 1;
            self.error_code = errors::BUS_LOST;
            self.down_since_ns = now;
            tracing::error!(
                lost_ms = self.bus_lost_ns / 1_000_000,
                up_s = (now - self.up_since_ns) / 1_000_000_000,
                "EtherCAT bus lost: re-initialising"
            );
            self.phase = Phase::Idle { next_ns: now };
        }
        Ok(ExchangeStatus {
            working_counter_ok: ok,
            powered: self.powered,
        })
    }

    fn bus_up(&self) -> bool {
        matches!(self.phase, Phase::Up)
    }

    fn take_tick_correction_ns(&mut self) -> i64 {
        self.take_correction()
    }

    fn error_code(&self) -> u32 {
        self.error_code
    }

    fn report(&self) -> Option<String> {
        let c = &self.counters;
        let d = &self.driver.stats;
        let dc = self.lock.map_or(String::new(), |l| {
            format!(
                " dc_phase_error_ns={} dc_worst_locked_error_ns={} dc_locked_cycles={}",
                l.last_error_ns,
                l.worst_locked_error_ns,
                l.locked_cycles()
            )
        });
        Some(format!(
            "good={} timeouts={} late={} bad_wkc={} not_op={} foreign={} lost={} bring_ups={} ups={} \
             startup_frames_sent={} startup_replies={} stray_replies_dropped={} late_cyclic_in_startup={}{dc}",
            c.good,
            c.timeouts,
            c.late,
            c.bad_wkc,
            c.not_op,
            c.foreign,
            c.lost,
            c.bring_ups,
            c.ups,
            d.sent,
            d.received,
            d.stray,
            d.late_cyclic
        ))
    }
}
