//! Bringing the bus up (at start and after a loss), as one ethercrab future run by our
//! [`super::driver::Driver`]:
//!
//! 1. `init_single_group`: discovery, station addresses, SII, mailboxes, DC delay measurement
//!    and static drift compensation (ethercrab), the SubDevices in PRE-OP;
//! 2. the topology: every SubDevice matched to its table entry ([`super::topology`]);
//! 3. per drive SubDevice, the writes of [`crate::startup::preop_writes`] (PDO mapping and
//!    assignment unless fixed, mode, 0x6007 where listed, further SDOs, sync mode, watchdog);
//!    a fixed assignment is read back and compared with the table;
//! 4. DC: SYNC0 of every drive with `[drive.dc]`: off (0x0981 = 0), start time (0x0990) on a
//!    grid of the cycle period after the reference clock's time now plus `dc_start_delay_ms`,
//!    plus the frame phase and the drive's shift, cycle time (0x09A0), on (0x0981 = 0x03);
//! 5. PRE-OP -> SAFE-OP (ethercrab: FMMUs and SyncManagers from the mapping read back);
//! 6. the layout of the process image, from each SubDevice's FMMUs, checked against the table.
//!
//! SAFE-OP -> OP is the backend's (with cyclic frames flowing, as drives expect).

use super::topology::{self, Found, Role};
use crate::startup::{SdoValue, StartupWrite, preop_writes};
use ethercrab::MainDevice;
use std::sync::Arc;
use touchplan_drive::subdevice::Direction;
use touchplan_drive::{Assignment, DriveConfig, DriveImage, SubDeviceConfig, objects};

/// SubDevices at most (a power of two >= MAX_JOINTS).
pub const MAX_SUBDEVICES: usize = 32;
/// Process image bytes at most.
pub const PDI_LEN: usize = super::cyclic::MAX_PDI;

/// What a bring-up needs from the configuration.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Drive table, in drive order.
    pub drives: Vec<DriveConfig>,
    /// Other SubDevices.
    pub subdevices: Vec<SubDeviceConfig>,
    /// 0x6060 code.
    pub mode: i8,
    /// Cycle period (ns).
    pub cycle_ns: u64,
    /// First SYNC0 this long after the configuration (ns).
    pub dc_start_delay_ns: u64,
    /// Cycle frames pass the reference this long after a SYNC0 of the grid (ns).
    pub dc_frame_phase_ns: u64,
}

/// Where one drive axis sits in the process image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Slot {
    /// Offset of its inputs in the image.
    pub input: usize,
    /// Offset of its outputs.
    pub output: usize,
    /// The objects within.
    pub image: DriveImage,
}

/// A named I/O point, located.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IoSlot {
    /// Name.
    pub name: String,
    /// Input or output.
    pub direction: Direction,
    /// Byte offset in the image.
    pub at: usize,
    /// Bit, or the whole byte.
    pub bit: Option<u8>,
}

/// The DC grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DcPlan {
    /// Station address of the reference clock.
    pub reference: u16,
    /// System time of the grid's first SYNC0 (before shifts).
    pub base_ns: u64,
    /// Drives with SYNC0 active.
    pub sync0_drives: usize,
}

/// A bus in SAFE-OP, ready for cyclic frames.
#[derive(Debug, Clone)]
pub struct Brought {
    /// SubDevice names, in bus order.
    pub names: Vec<String>,
    /// Station addresses, in bus order.
    pub stations: Vec<u16>,
    /// Logical start of the image.
    pub pdi_start: u32,
    /// Image length.
    pub pdi_len: usize,
    /// Working counter of the LRW.
    pub expected_wkc: u16,
    /// Per drive (drive order).
    pub slots: Vec<Slot>,
    /// Named I/O.
    pub io: Vec<IoSlot>,
    /// DC, when any drive syncs to SYNC0.
    pub dc: Option<DcPlan>,
}

/// Why a bring-up failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum BringUpError {
    /// The bus does not match the drive table (retrying will not help).
    #[error("the bus does not match the drive table: {0}")]
    Mismatch(String),
    /// Anything else (no SubDevice answers, a timeout, a refused write).
    #[error("{0}")]
    Bus(String),
}

fn bus(what: &str, e: impl std::fmt::Display) -> BringUpError {
    BringUpError::Bus(format!("{what}: {e}"))
}

async fn write(
    sd: &ethercrab::SubDeviceRef<'_, &ethercrab::SubDevice>,
    w: StartupWrite,
) -> Result<(), ethercrab::error::Error> {
    match w {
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
    }
}

/// Reads a fixed assignment back and compares it with the table's axes.
async fn check_fixed(
    sd: &ethercrab::SubDeviceRef<'_, &ethercrab::SubDevice>,
    axes: &[&DriveConfig],
) -> Result<(), BringUpError> {
    for (sm, rx) in [
        (objects::SM2_ASSIGNMENT, true),
        (objects::SM3_ASSIGNMENT, false),
    ] {
        let Ok(n) = sd.sdo_read::<u8>(sm, 0).await else {
            return Ok(()); // no CoE: the sizes are checked after SAFE-OP
        };
        let mut got: Vec<(u16, Vec<u32>)> = Vec::new();
        for i in 1..=n {
            let pdo: u16 = sd
                .sdo_read(sm, i)
                .await
                .map_err(|e| bus("reading 0x1C1x", e))?;
            let m: u8 = sd
                .sdo_read(pdo, 0)
                .await
                .map_err(|e| bus("reading a mapping", e))?;
            let mut entries = Vec::new();
            for j in 1..=m {
                entries.push(
                    sd.sdo_read::<u32>(pdo, j)
                        .await
                        .map_err(|e| bus("reading a mapping", e))?,
                );
            }
            got.push((pdo, entries));
        }
        let want: Vec<(u16, Vec<u32>)> = axes
            .iter()
            .map(|d| {
                let (p, e) = if rx {
                    (d.pdo.rx_pdo, &d.pdo.outputs)
                } else {
                    (d.pdo.tx_pdo, &d.pdo.inputs)
                };
                (p, e.iter().map(|e| e.mapping_value()).collect())
            })
            .collect();
        if got != want {
            let show = |v: &[(u16, Vec<u32>)]| {
                v.iter()
                    .map(|(p, e)| {
                        format!(
                            "{p:#06x} [{}]",
                            e.iter()
                                .map(|x| format!("{x:#010x}"))
                                .collect::<Vec<_>>()
                                .join(", ")
                        )
                    })
                    .collect::<Vec<_>>()
                    .join("; ")
            };
            return Err(BringUpError::Mismatch(format!(
                "{:?} has a fixed PDO assignment: {sm:#06x} holds {} but the table (joint {:?}) says {}",
                sd.name(),
                show(&got),
                axes[0].joint,
                show(&want)
            )));
        }
    }
    Ok(())
}

/// The bring-up (see the module docs).
pub async fn bring_up(
    md: &'static MainDevice<'static>,
    plan: Arc<Plan>,
) -> Result<Brought, BringUpError> {
    let group = md
        .init_single_group::<MAX_SUBDEVICES, PDI_LEN>(ethercrab::std::ethercat_now)
        .await
        .map_err(|e| bus("init", e))?;
    if group.is_empty() {
        return Err(BringUpError::Bus("no SubDevice answers".into()));
    }
    let found: Vec<Found> = group
        .iter(md)
        .map(|sd| Found {
            name: sd.name().to_string(),
            vendor_id: sd.identity().vendor_id,
            product_code: sd.identity().product_id,
        })
        .collect();
    let roles =
        topology::assign(&found, &plan.drives, &plan.subdevices).map_err(BringUpError::Mismatch)?;
    let cycle_ns = u32::try_from(plan.cycle_ns).map_err(|e| bus("cycle", e))?;
    let mut reference = None;
    let mut sync0 = Vec::new();
    for (sd, role) in group.iter(md).zip(&roles) {
        if reference.is_none() && sd.dc_support().any() {
            reference = Some(sd.configured_address());
        }
        let Role::Drive(idx) = role else { continue };
        let axes: Vec<&DriveConfig> = idx.iter().map(|&i| &plan.drives[i]).collect();
        tracing::info!(
            station = sd.configured_address(),
            name = sd.name(),
            joints = ?axes.iter().map(|d| d.joint.as_str()).collect::<Vec<_>>(),
            "configuring drive in PRE-OP"
        );
        if axes[0].pdo.assignment == Assignment::Fixed {
            check_fixed(&sd, &axes).await?;
        }
        for w in preop_writes(&axes, plan.mode, cycle_ns) {
            write(&sd, w).await.map_err(|e| {
                BringUpError::Bus(format!(
                    "{:?} (joint {:?}): {w}: {e}",
                    sd.name(),
                    axes[0].joint
                ))
            })?;
        }
        if let Some(dc) = axes[0].dc
            && dc.sync0
        {
            if !sd.dc_support().any() {
                return Err(BringUpError::Mismatch(format!(
                    "{:?} (joint {:?}): [drive.dc] but the SubDevice has no distributed clock",
                    sd.name(),
                    axes[0].joint
                )));
            }
            sync0.push((sd.configured_address(), dc.shift_ns));
        }
    }
    let mut dc = None;
    if !sync0.is_empty() {
        let Some(r) = reference else {
            return Err(BringUpError::Mismatch("no DC reference clock".into()));
        };
        let sd = group
            .iter(md)
            .find(|s| s.configured_address() == r)
            .ok_or_else(|| BringUpError::Bus("reference clock vanished".into()))?;
        let now: u64 = sd
            .register_read(0x0910u16)
            .await
            .map_err(|e| bus("reading the reference's system time", e))?;
        let period = plan.cycle_ns.max(1);
        let base = (now + plan.dc_start_delay_ns).div_ceil(period) * period;
        for sd in group.iter(md) {
            let Some(&(_, shift)) = sync0.iter().find(|(a, _)| *a == sd.configured_address())
            else {
                continue;
            };
            let start = (base + plan.dc_frame_phase_ns).saturating_add_signed(shift);
            sd.register_write(0x0981u16, 0u8)
                .await
                .map_err(|e| bus("SYNC0 off", e))?;
            sd.register_write(0x0990u16, start)
                .await
                .map_err(|e| bus("SYNC0 start", e))?;
            sd.register_write(0x09A0u16, cycle_ns)
                .await
                .map_err(|e| bus("SYNC0 cycle", e))?;
            sd.register_write(0x0981u16, 0x03u8)
                .await
                .map_err(|e| bus("SYNC0 on", e))?;
        }
        dc = Some(DcPlan {
            reference: r,
            base_ns: base,
            sync0_drives: sync0.len(),
        });
    }
    let group = group
        .into_safe_op(md)
        .await
        .map_err(|e| bus("PRE-OP -> SAFE-OP", e))?;
    // The image layout from the FMMUs.
    let mut inputs = Vec::new();
    let mut outputs = Vec::new();
    let mut stations = Vec::new();
    for sd in group.iter(md) {
        let (ilen, olen) = {
            let io = sd.io_raw();
            (io.inputs().len(), io.outputs().len())
        };
        let (mut i_at, mut o_at) = (None, None);
        for f in 0..4u16 {
            let r: [u8; 16] = sd
                .register_read(0x0600 + 16 * f)
                .await
                .map_err(|e| bus("reading an FMMU", e))?;
            if r[12] & 1 == 0 {
                continue;
            }
            let start = u32::from_le_bytes([r[0], r[1], r[2], r[3]]);
            match r[11] & 0x03 {
                1 if i_at.is_none() => i_at = Some(start),
                2 if o_at.is_none() => o_at = Some(start),
                _ => {}
            }
        }
        inputs.push((i_at, ilen));
        outputs.push((o_at, olen));
        stations.push(sd.configured_address());
    }
    let starts = inputs
        .iter()
        .chain(&outputs)
        .filter_map(|(a, l)| a.filter(|_| *l > 0));
    let pdi_start = starts.clone().min().unwrap_or(0);
    let pdi_end = inputs
        .iter()
        .chain(&outputs)
        .filter_map(|(a, l)| a.map(|a| a as usize + l))
        .max()
        .unwrap_or(pdi_start as usize);
    let pdi_len = pdi_end.saturating_sub(pdi_start as usize);
    if pdi_len > PDI_LEN {
        return Err(BringUpError::Mismatch(format!(
            "the process image has {pdi_len} bytes, at most {PDI_LEN}"
        )));
    }
    let rel = |a: Option<u32>| a.map_or(0, |a| (a - pdi_start) as usize);
    let mut slots = vec![None; plan.drives.len()];
    let mut io = Vec::new();
    let mut expected_wkc = 0u16;
    for (p, role) in roles.iter().enumerate() {
        let (ia, il) = inputs[p];
        let (oa, ol) = outputs[p];
        expected_wkc += u16::from(il > 0) + 2 * u16::from(ol > 0);
        match role {
            Role::Drive(idx) => {
                let (mut i_off, mut o_off) = (rel(ia), rel(oa));
                let mut want = (0, 0);
                for &d in idx {
                    let img = DriveImage::new(&plan.drives[d]);
                    slots[d] = Some(Slot {
                        input: i_off,
                        output: o_off,
                        image: img,
                    });
                    i_off += img.input_len;
                    o_off += img.output_len;
                    want.0 += img.input_len;
                    want.1 += img.output_len;
                }
                if want != (il, ol) {
                    return Err(BringUpError::Mismatch(format!(
                        "{:?} (joint {:?}): process data {il} in / {ol} out bytes, the table's mapping says {} / {}",
                        found[p].name, plan.drives[idx[0]].joint, want.0, want.1
                    )));
                }
            }
            Role::Other(s) => {
                let c = &plan.subdevices[*s];
                for (want, got, what) in [
                    (c.input_bytes, il, "inputs"),
                    (c.output_bytes, ol, "outputs"),
                ] {
                    if let Some(w) = want
                        && usize::from(w) != got
                    {
                        return Err(BringUpError::Mismatch(format!(
                            "subdevice {:?}: {got} bytes of {what}, the table says {w}",
                            c.name
                        )));
                    }
                }
                for point in &c.io {
                    let (base, len) = match point.direction {
                        Direction::Input => (rel(ia), il),
                        Direction::Output => (rel(oa), ol),
                    };
                    if usize::from(point.byte) >= len {
                        return Err(BringUpError::Mismatch(format!(
                            "subdevice {:?}: I/O {:?} at byte {} but it has {len} bytes",
                            c.name, point.name, point.byte
                        )));
                    }
                    io.push(IoSlot {
                        name: point.name.clone(),
                        direction: point.direction,
                        at: base + usize::from(point.byte),
                        bit: point.bit,
                    });
                }
            }
        }
    }
    let slots = slots
        .into_iter()
        .collect::<Option<Vec<Slot>>>()
        .ok_or_else(|| BringUpError::Mismatch("a drive has no SubDevice".into()))?;
    Ok(Brought {
        names: found.into_iter().map(|f| f.name).collect(),
        stations,
        pdi_start,
        pdi_len,
        expected_wkc,
        slots,
        io,
        dc,
    })
}
