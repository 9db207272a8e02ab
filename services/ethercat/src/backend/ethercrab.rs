//! The ethercrab backend: a real EtherCAT MainDevice (ethercrab 0.7.1) on a raw socket.
//!
//! Start-up ([`EthercrabBackend::start`]):
//!
//! 1. split the (static) PDU storage, run ethercrab's TX/RX task for `interface` on its own
//!    thread (a raw socket: needs CAP_NET_RAW);
//! 2. `init_single_group`: discover the SubDevices (they end in PRE-OP); their number must
//!    equal the drive table's;
//! 3. in PRE-OP, per drive, the writes of [`crate::startup::preop_writes`]: the PDO mapping from the
//!    configuration (0x1C12/0x1C13 cleared, 0x1600/0x1A00 entries, assignments), the mode of
//!    operation 0x6060, the abort connection option 0x6007 and the SyncManager watchdog (ESC
//!    registers 0x0400/0x0420), explicitly, never trusting the drive's defaults;
//! 4. PRE-OP -> SAFE-OP -> OP (`into_op`); each SubDevice's process-data sizes must match the
//!    configured mapping ([`touchplan_drive::DriveImage`]).
//!
//! Per cycle ([`Backend::exchange`]): encode every drive's outputs into its slice of the group's
//! process image, one `tx_rx` (LRW), check the working counter against
//! [`ImageLayout::expected_working_counter`] (3 per drive), decode the inputs. A bad working
//! counter or a timed-out frame is a missed cycle, not an error.
//!
//! Recovery: in ethercrab 0.7 a failed state transition consumes the group, and AL status
//! errors are acknowledged only by a fresh init. So the backend does not try to repair a bus
//! in place: when SubDevices leave OP (reported by the group state of `tx_rx`) for
//! [`LEAVE_OP_LIMIT`] cycles in a row, `exchange` returns [`BackendError::Ethercat`]; the stage
//! exits with an error and the supervisor restarts it, which is a fresh init (the drives'
//! SyncManager watchdogs and 0x6007 have meanwhile brought them to a safe stop).

use super::{Backend, BackendError, ExchangeStatus};
use crate::config::EthercrabConfig;
use crate::pdo::ImageLayout;
use crate::startup::{SdoValue, StartupWrite, preop_writes};
use ethercrab::subdevice_group::Op;
use ethercrab::{
    DefaultLock, MainDevice, MainDeviceConfig, PduStorage, SubDeviceGroup, SubDeviceState, Timeouts,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use touchplan_drive::DriveConfig;
use touchplan_ipc::{DriveInputs, DriveOutputs, MAX_JOINTS};

/// SubDevices at most (a power of two >= MAX_JOINTS).
pub const MAX_SUBDEVICES: usize = 16;
/// Process image bytes at most (16 drives of 32 bytes in and out).
pub const PDI_LEN: usize = 1024;
/// Frames in flight at most.
pub const MAX_FRAMES: usize = 16;
/// Cycles outside OP in a row before the backend gives up (the stage restarts: a fresh init).
pub const LEAVE_OP_LIMIT: u32 = 10;
const MAX_PDU_DATA: usize = PduStorage::element_size(1100);

static PDU_STORAGE: PduStorage<MAX_FRAMES, MAX_PDU_DATA> = PduStorage::new();
static STARTED: AtomicBool = AtomicBool::new(false);

fn ecat(what: &str, e: impl std::fmt::Display) -> BackendError {
    BackendError::Ethercat(format!("{what}: {e}"))
}

/// Counters of the ethercrab backend.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EthercrabCounters {
    /// Good exchanges.
    pub good: u64,
    /// Exchanges with a wrong working counter.
    pub bad_wkc: u64,
    /// Exchanges that failed (timeout, send error).
    pub failed: u64,
}

/// The ethercrab backend (see the module docs).
pub struct EthercrabBackend {
    maindevice: &'static MainDevice<'static>,
    group: SubDeviceGroup<MAX_SUBDEVICES, PDI_LEN, DefaultLock, Op>,
    layout: ImageLayout,
    expected_wkc: u16,
    not_op: u32,
    powered: bool,
    counters: EthercrabCounters,
}

impl EthercrabBackend {
    /// Brings the bus up to OP with the configured mapping (see the module docs). Once per
    /// process: the PDU storage is static and ethercrab splits it once.
    pub fn start(
        cfg: &EthercrabConfig,
        drives: &[DriveConfig],
        mode: i8,
    ) -> Result<Self, BackendError> {
        if STARTED.swap(true, Ordering::SeqCst) {
            return Err(BackendError::Ethercat(
                "the ethercrab backend starts once per process (restart the stage)".into(),
            ));
        }
        let (tx, rx, pdu_loop) = PDU_STORAGE
            .try_split()
            .map_err(|()| BackendError::Ethercat("PDU storage already split".into()))?;
        let timeouts = Timeouts {
            pdu: Duration::from_micros(cfg.pdu_timeout_us),
            mailbox_response: Duration::from_millis(cfg.mailbox_timeout_ms),
            state_transition: Duration::from_millis(cfg.state_transition_timeout_ms),
            ..Default::default()
        };
        let maindevice: &'static MainDevice<'static> = Box::leak(Box::new(MainDevice::new(
            pdu_loop,
            timeouts,
            MainDeviceConfig::default(),
        )));
        let task = ethercrab::std::tx_rx_task(&cfg.interface, tx, rx)
            .map_err(|e| ecat(&format!("cannot open raw socket on {}", cfg.interface), e))?;
        std::thread::Builder::new()
            .name("ethercrab-txrx".into())
            .spawn(move || {
                if let Err(e) = futures_lite::future::block_on(task) {
                    tracing::error!(error = %e, "EtherCAT TX/RX task ended");
                }
            })
            .map_err(|e| ecat("cannot spawn the TX/RX thread", e))?;
        futures_lite::future::block_on(Self::bring_up(maindevice, drives, mode))
    }

    async fn bring_up(
        maindevice: &'static MainDevice<'static>,
        drives: &[DriveConfig],
        mode: i8,
    ) -> Result<Self, BackendError> {
        let group = maindevice
            .init_single_group::<MAX_SUBDEVICES, PDI_LEN>(ethercrab::std::ethercat_now)
            .await
            .map_err(|e| ecat("init", e))?;
        if group.len() != drives.len() {
            return Err(BackendError::Mismatch(format!(
                "{} SubDevices on the bus, {} drives configured",
                group.len(),
                drives.len()
            )));
        }
        for (i, (sd, d)) in group.iter(maindevice).zip(drives).enumerate() {
            tracing::info!(
                position = i,
                name = sd.name(),
                joint = %d.joint,
                "configuring drive in PRE-OP"
            );
            for w in preop_writes(d, mode) {
                let r = match w {
                    StartupWrite::Sdo {
                        index,
                        subindex,
                        value,
                    } => match value {
                        SdoValue::U8(v) => sd.sdo_write(index, subindex, v).await,
                        SdoValue::U16(v) => sd.sdo_write(index, subindex, v).await,
                        SdoValue::U32(v) => sd.sdo_write(index, subindex, v).await,
                        SdoValue::I8(v) => sd.sdo_write(index, subindex, v).await,
                        SdoValue::I16(v) => sd.sdo_write(index, subindex, v).await,
                    },
                    StartupWrite::Register { address, value } => {
                        sd.register_write(address, value).await.map(|_| ())
                    }
                };
                r.map_err(|e| ecat(&format!("drive {i} ({}): {w:?}", d.joint), e))?;
            }
        }
        let group = group
            .into_op(maindevice)
            .await
            .map_err(|e| ecat("PRE-OP -> SAFE-OP -> OP", e))?;
        let layout = ImageLayout::new(drives);
        for (i, sd) in group.iter(maindevice).enumerate() {
            let io = sd.io_raw();
            let img = layout.drive(i);
            if io.inputs().len() != img.input_len || io.outputs().len() != img.output_len {
                return Err(BackendError::Mismatch(format!(
                    "drive {i}: process data {} in / {} out bytes, the mapping says {} / {}",
                    io.inputs().len(),
                    io.outputs().len(),
                    img.input_len,
                    img.output_len
                )));
            }
        }
        let expected_wkc = layout.expected_working_counter();
        Ok(Self {
            maindevice,
            group,
            layout,
            expected_wkc,
            not_op: 0,
            powered: false,
            counters: EthercrabCounters::default(),
        })
    }

    /// The counters.
    pub fn counters(&self) -> &EthercrabCounters {
        &self.counters
    }
}

impl Backend for EthercrabBackend {
    fn name(&self) -> &'static str {
        "ethercrab"
    }

    fn exchange(
        &mut self,
        _cycle: u64,
        _t_cycle_ns: u64,
        outputs: &[DriveOutputs],
        inputs: &mut [DriveInputs],
    ) -> Result<ExchangeStatus, BackendError> {
        let n = self
            .layout
            .len()
            .min(outputs.len())
            .min(inputs.len())
            .min(MAX_JOINTS);
        for (i, sd) in self.group.iter(self.maindevice).enumerate().take(n) {
            let mut out = sd.outputs_raw_mut();
            self.layout.drive(i).encode_outputs(&outputs[i], &mut out);
        }
        let response = match futures_lite::future::block_on(self.group.tx_rx(self.maindevice)) {
            Ok(r) => r,
            Err(_) => {
                self.counters.failed += 1;
                return Ok(ExchangeStatus {
                    working_counter_ok: false,
                    powered: self.powered,
                });
            }
        };
        let in_op = response.group_in_single_state() == Some(SubDeviceState::Op);
        self.not_op = if in_op { 0 } else { self.not_op + 1 };
        if self.not_op >= LEAVE_OP_LIMIT {
            return Err(BackendError::Ethercat(format!(
                "SubDevices left OP for {LEAVE_OP_LIMIT} cycles (group state {:?}): restart for a fresh init",
                response.group_state()
            )));
        }
        let ok = super::working_counter_ok(self.expected_wkc, response.working_counter);
        if ok {
            for (i, sd) in self.group.iter(self.maindevice).enumerate().take(n) {
                let inp = sd.inputs_raw();
                self.layout.drive(i).decode_inputs(&inp, &mut inputs[i]);
            }
            self.counters.good += 1;
            // The power stage's voltage, as the drives see it (statusword bit 4).
            self.powered = inputs[..n]
                .iter()
                .all(|d| d.statusword & touchplan_drive::cia402::statusword::VOLTAGE_ENABLED != 0);
        } else {
            self.counters.bad_wkc += 1;
        }
        Ok(ExchangeStatus {
            working_counter_ok: ok,
            powered: self.powered,
        })
    }
}

/// The process image of all drives in one flat buffer, as ethercrab lays out a group's PDI:
/// every drive's inputs first (bus order), then every drive's outputs. Used by
/// [`lrw_exchange`].
pub mod flat {
    use crate::pdo::ImageLayout;
    use touchplan_ipc::{DriveInputs, DriveOutputs};

    /// Bytes of the flat image.
    pub fn len(layout: &ImageLayout) -> usize {
        layout.input_bytes() + layout.output_bytes()
    }

    /// Writes the outputs into the output part of `buf`.
    pub fn encode(layout: &ImageLayout, outputs: &[DriveOutputs], buf: &mut [u8]) {
        let mut at = layout.input_bytes();
        for (i, o) in outputs.iter().enumerate().take(layout.len()) {
            let d = layout.drive(i);
            if let Some(dst) = buf.get_mut(at..at + d.output_len) {
                d.encode_outputs(o, dst);
            }
            at += d.output_len;
        }
    }

    /// Reads the inputs from the input part of `buf`.
    pub fn decode(layout: &ImageLayout, buf: &[u8], inputs: &mut [DriveInputs]) {
        let mut at = 0;
        for (i, d_in) in inputs.iter_mut().enumerate().take(layout.len()) {
            let d = layout.drive(i);
            d.decode_inputs(buf.get(at..at + d.input_len).unwrap_or(&[]), d_in);
            at += d.input_len;
        }
    }
}

/// One logical read-write (LRW) of a flat process image at logical `address` through
/// ethercrab's PDU loop: encodes `outputs`, sends, checks the working counter against the
/// layout's, decodes `inputs`. Returns whether the working counter was good (a bad one is a
/// missed cycle, the inputs are left alone). `buf` holds the image ([`flat::len`] bytes).
pub async fn lrw_exchange(
    maindevice: &MainDevice<'_>,
    address: u32,
    layout: &ImageLayout,
    outputs: &[DriveOutputs],
    inputs: &mut [DriveInputs],
    buf: &mut [u8],
) -> Result<bool, BackendError> {
    let len = flat::len(layout).min(buf.len());
    flat::encode(layout, outputs, &mut buf[..len]);
    let result = ethercrab::Command::lrw(address)
        .with_wkc(layout.expected_working_counter())
        .send_receive_slice(maindevice, &buf[..len])
        .await;
    match result {
        Ok(data) => {
            let m = data.len().min(len);
            buf[..m].copy_from_slice(&data[..m]);
            flat::decode(layout, &buf[..len], inputs);
            Ok(true)
        }
        Err(ethercrab::error::Error::WorkingCounter { .. }) => Ok(false),
        Err(e) => Err(ecat("LRW", e)),
    }
}
