//! The checks of a drive table: every value in range, every PDO entry the right size and on
//! the right axis, the required objects mapped, and a topology that names each SubDevice once
//! (each error names the file and the key).

use crate::error::{ConfigError, invalid};
use crate::objects;
use crate::pdo::PdoEntry;
use crate::subdevice::{Selector, SubDeviceConfig, SubDeviceKind};
use crate::table::DriveConfig;
use std::collections::HashMap;
use std::path::Path;
use touchplan_ipc::MAX_JOINTS;

/// The per-drive checks, the joint names, the drive indices (`bus_position` 0..n); sorts the
/// drives by index.
pub fn drives(path: &Path, drives: &mut [DriveConfig]) -> Result<(), ConfigError> {
    if drives.len() > MAX_JOINTS {
        return Err(invalid(
            path,
            "drive",
            format!("{} drives, at most {MAX_JOINTS}", drives.len()),
        ));
    }
    for (i, d) in drives.iter().enumerate() {
        drive(path, i, d)?;
        if drives[..i].iter().any(|o| o.joint == d.joint) {
            return Err(invalid(
                path,
                format!("drive[{i}].joint"),
                format!("joint {:?} appears twice", d.joint),
            ));
        }
    }
    drives.sort_by_key(|d| d.bus_position);
    for (i, d) in drives.iter().enumerate() {
        if usize::from(d.bus_position) != i {
            return Err(invalid(
                path,
                "drive.bus_position",
                format!(
                    "bus positions must be 0..{} without gaps or duplicates; position {i} is {}",
                    drives.len(),
                    d.bus_position
                ),
            ));
        }
    }
    Ok(())
}

fn drive(path: &Path, i: usize, d: &DriveConfig) -> Result<(), ConfigError> {
    let key = |k: &str| format!("drive[{i}].{k}");
    // Also large enough that every count maps to a finite position (a subnormal factor made
    // `i32::MAX / counts_per_unit` infinite).
    if !(d.counts_per_unit.is_finite()
        && d.counts_per_unit > 0.0
        && (f64::from(i32::MAX) / d.counts_per_unit).is_finite())
    {
        return Err(invalid(
            path,
            key("counts_per_unit"),
            format!(
                "must be finite and > 0, large enough that i32::MAX counts are a finite position, is {}",
                d.counts_per_unit
            ),
        ));
    }
    if d.sign != 1 && d.sign != -1 {
        return Err(invalid(
            path,
            key("sign"),
            format!("must be 1 or -1, is {}", d.sign),
        ));
    }
    if !d.offset.is_finite() {
        return Err(invalid(path, key("offset"), "must be finite"));
    }
    // The ESC's SM watchdog time register is 16 bit in units of 100 us (divider 2498).
    if !(d.sm_watchdog_ms.is_finite() && d.sm_watchdog_ms > 0.0 && d.sm_watchdog_ms <= 6553.5) {
        return Err(invalid(
            path,
            key("sm_watchdog_ms"),
            format!("must be in (0, 6553.5] ms, is {}", d.sm_watchdog_ms),
        ));
    }
    if let Some(a) = d.abort_connection_option
        && !(0..=3).contains(&a)
    {
        return Err(invalid(
            path,
            key("abort_connection_option"),
            format!("must be 0 (none), 1 (fault), 2 (disable voltage) or 3 (quick stop), is {a}"),
        ));
    }
    if d.axis >= objects::MAX_AXES {
        return Err(invalid(
            path,
            key("axis"),
            format!("must be 0..{}, is {}", objects::MAX_AXES, d.axis),
        ));
    }
    for (j, s) in d.sdo.iter().enumerate() {
        let k = key(&format!("sdo[{j}]"));
        if !matches!(s.bits, 8 | 16 | 32) {
            return Err(invalid(
                path,
                format!("{k}.bits"),
                format!("must be 8, 16 or 32, is {}", s.bits),
            ));
        }
        let lo = -(1i64 << (s.bits - 1));
        let hi = (1i64 << s.bits) - 1;
        if !(lo..=hi).contains(&s.value) {
            return Err(invalid(
                path,
                format!("{k}.value"),
                format!("{} does not fit in {} bits", s.value, s.bits),
            ));
        }
    }
    if let Some(dc) = d.dc
        && dc.shift_ns.abs() >= 1_000_000_000
    {
        return Err(invalid(path, key("dc.shift_ns"), "must be within +-1 s"));
    }
    if let Some(t) = d.torque
        && !(t.gain.is_finite() && t.gain > 0.0 && (1..=10_000).contains(&t.max_permille))
    {
        return Err(invalid(
            path,
            key("torque"),
            "gain must be finite and > 0, max_permille in 1..=10000",
        ));
    }
    let side = |name: &str, entries: &[PdoEntry], required: &[u16]| -> Result<(), ConfigError> {
        if entries.len() > objects::MAX_PDO_ENTRIES {
            return Err(invalid(
                path,
                key(&format!("pdo.{name}")),
                format!("at most {} entries", objects::MAX_PDO_ENTRIES),
            ));
        }
        for (j, e) in entries.iter().enumerate() {
            if !matches!(e.bits, 8 | 16 | 32) {
                return Err(invalid(
                    path,
                    key(&format!("pdo.{name}[{j}].bits")),
                    format!("must be 8, 16 or 32, is {}", e.bits),
                ));
            }
            let Some(rel) = objects::axis_relative(e.index, d.axis) else {
                return Err(invalid(
                    path,
                    key(&format!("pdo.{name}[{j}].index")),
                    format!(
                        "object {:#06x} belongs to another axis; axis {} has its objects at {:#06x}..",
                        e.index,
                        d.axis,
                        objects::of_axis(0x6000, d.axis)
                    ),
                ));
            };
            if let Some(expected) = objects::known_bits(rel)
                && e.subindex == 0
                && expected != e.bits
            {
                return Err(invalid(
                    path,
                    key(&format!("pdo.{name}[{j}].bits")),
                    format!(
                        "object {:#06x} has {expected} bits, not {}",
                        e.index, e.bits
                    ),
                ));
            }
        }
        for r in required {
            if !entries
                .iter()
                .any(|e| objects::axis_relative(e.index, d.axis) == Some(*r))
            {
                return Err(invalid(
                    path,
                    key(&format!("pdo.{name}")),
                    format!("must map object {:#06x}", objects::of_axis(*r, d.axis)),
                ));
            }
        }
        Ok(())
    };
    side(
        "outputs",
        &d.pdo.outputs,
        &[objects::CONTROLWORD, objects::MODE],
    )?;
    side(
        "inputs",
        &d.pdo.inputs,
        &[objects::STATUSWORD, objects::POSITION_ACTUAL],
    )?;
    Ok(())
}

/// Each SubDevice named once; the axes of one SubDevice distinct and alike in PDO assignment
/// and DC; named I/O points unique and within their SubDevice's image.
pub fn topology(
    path: &Path,
    drives: &[DriveConfig],
    subdevices: &[SubDeviceConfig],
) -> Result<(), ConfigError> {
    let mut owner: HashMap<Selector, String> = HashMap::new();
    let mut first_axis: HashMap<Selector, &DriveConfig> = HashMap::new();
    for d in drives {
        let k = format!("drive[{}]", d.bus_position);
        if let Some(o) = first_axis.get(&d.subdevice) {
            if o.axis == d.axis {
                return Err(invalid(
                    path,
                    format!("{k}.axis"),
                    format!(
                        "{} axis {} is already joint {:?}",
                        d.subdevice, d.axis, o.joint
                    ),
                ));
            }
            if o.pdo.assignment != d.pdo.assignment {
                return Err(invalid(
                    path,
                    format!("{k}.pdo.assignment"),
                    format!(
                        "the axes of {} must all be configurable or all fixed",
                        d.subdevice
                    ),
                ));
            }
            if o.dc != d.dc {
                return Err(invalid(
                    path,
                    format!("{k}.dc"),
                    format!(
                        "the axes of {} share one clock: their [dc] must be equal",
                        d.subdevice
                    ),
                ));
            }
        } else {
            first_axis.insert(d.subdevice, d);
            owner.insert(d.subdevice, format!("joint {:?}", d.joint));
        }
    }
    let mut names: Vec<&str> = Vec::new();
    for (i, s) in subdevices.iter().enumerate() {
        let k = format!("subdevice[{i}]");
        let sel = s.selector().map_err(|r| invalid(path, &k, r))?;
        if let Some(o) = owner.insert(sel, format!("subdevice {:?}", s.name)) {
            return Err(invalid(path, &k, format!("{sel} is already {o}")));
        }
        if s.kind == SubDeviceKind::Coupler
            && (s.io.iter().len() > 0
                || s.input_bytes.unwrap_or(0) > 0
                || s.output_bytes.unwrap_or(0) > 0)
        {
            return Err(invalid(
                path,
                format!("{k}.kind"),
                "a coupler has no process data",
            ));
        }
        for (j, p) in s.io.iter().enumerate() {
            let kk = format!("{k}.io[{j}]");
            if p.name.is_empty() || names.contains(&p.name.as_str()) {
                return Err(invalid(
                    path,
                    format!("{kk}.name"),
                    format!("{:?} is empty or not unique", p.name),
                ));
            }
            names.push(&p.name);
            if p.bit.is_some_and(|b| b > 7) {
                return Err(invalid(path, format!("{kk}.bit"), "must be 0..=7"));
            }
            let limit = match p.direction {
                crate::subdevice::Direction::Input => s.input_bytes,
                crate::subdevice::Direction::Output => s.output_bytes,
            };
            if let Some(n) = limit
                && p.byte >= n
            {
                return Err(invalid(
                    path,
                    format!("{kk}.byte"),
                    format!("must be below {n}"),
                ));
            }
        }
    }
    // Positions of identity-selected SubDevices are only known on the bus; positions given
    // explicitly are unique by the map above.
    Ok(())
}
