//! Which SubDevice on the bus is which entry of the drive table: each `[[drive]]` and
//! `[[subdevice]]` names its SubDevice by position or by identity (vendor id, product code,
//! instance); every SubDevice found must be named exactly once.

use std::fmt::Write;
use touchplan_drive::{DriveConfig, Selector, SubDeviceConfig};

/// A SubDevice as discovered.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Found {
    /// Name (SII).
    pub name: String,
    /// Vendor id.
    pub vendor_id: u32,
    /// Product code.
    pub product_code: u32,
}

/// What a SubDevice is for the stage.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Role {
    /// A drive with these axes: indices into the drive table, sorted by axis.
    Drive(Vec<usize>),
    /// Another SubDevice: index into the table's `[[subdevice]]` list.
    Other(usize),
}

fn resolve(sel: &Selector, bus: &[Found]) -> Option<usize> {
    match *sel {
        Selector::Position(p) => (usize::from(p) < bus.len()).then_some(usize::from(p)),
        Selector::Identity {
            vendor_id,
            product_code,
            instance,
        } => bus
            .iter()
            .enumerate()
            .filter(|(_, f)| f.vendor_id == vendor_id && f.product_code == product_code)
            .nth(usize::from(instance))
            .map(|(i, _)| i),
    }
}

/// The bus as a list for error messages.
pub fn describe(bus: &[Found]) -> String {
    let mut s = String::new();
    for (i, f) in bus.iter().enumerate() {
        let _ = write!(
            s,
            "\n  position {i}: {:?} vendor {:#010x} product {:#010x}",
            f.name, f.vendor_id, f.product_code
        );
    }
    s
}

/// The role of every SubDevice found, or why the bus does not match the table.
pub fn assign(
    bus: &[Found],
    drives: &[DriveConfig],
    subdevices: &[SubDeviceConfig],
) -> Result<Vec<Role>, String> {
    let mut roles: Vec<Option<(Role, String)>> = vec![None; bus.len()];
    for (i, d) in drives.iter().enumerate() {
        let who = format!("drive[{i}] (joint {:?}, {})", d.joint, d.subdevice);
        let Some(p) = resolve(&d.subdevice, bus) else {
            return Err(format!(
                "{who}: no such SubDevice on the bus;{}",
                describe(bus)
            ));
        };
        match &mut roles[p] {
            None => roles[p] = Some((Role::Drive(vec![i]), who)),
            Some((Role::Drive(axes), first)) => {
                if drives[axes[0]].subdevice != d.subdevice {
                    return Err(format!("{who}: SubDevice {p} is already {first}"));
                }
                axes.push(i);
            }
            Some((_, first)) => return Err(format!("{who}: SubDevice {p} is already {first}")),
        }
    }
    for (i, s) in subdevices.iter().enumerate() {
        let who = format!("subdevice[{i}] ({:?})", s.name);
        let sel = s.selector().map_err(|e| format!("{who}: {e}"))?;
        let Some(p) = resolve(&sel, bus) else {
            return Err(format!(
                "{who}: no SubDevice {sel} on the bus;{}",
                describe(bus)
            ));
        };
        if let Some((_, first)) = &roles[p] {
            return Err(format!("{who}: SubDevice {p} is already {first}"));
        }
        roles[p] = Some((Role::Other(i), who));
    }
    let mut out = Vec::with_capacity(bus.len());
    for (p, r) in roles.into_iter().enumerate() {
        match r {
            Some((mut role, _)) => {
                if let Role::Drive(axes) = &mut role {
                    axes.sort_by_key(|&i| drives[i].axis);
                }
                out.push(role);
            }
            None => {
                let f = &bus[p];
                return Err(format!(
                    "SubDevice at position {p} ({:?}, vendor {:#010x}, product {:#010x}) is not in the \
                     drive table: add it as a [[drive]] or a [[subdevice]] (kind \"coupler\" or \"io\");{}",
                    f.name,
                    f.vendor_id,
                    f.product_code,
                    describe(bus)
                ));
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const TABLE: &str = r#"
[[subdevice]]
name = "coupler"
kind = "coupler"
position = 0
[[drive]]
joint = "a"
bus_position = 0
counts_per_unit = 1.0
subdevice = { position = 1 }
[[drive]]
joint = "c"
bus_position = 2
axis = 1
counts_per_unit = 1.0
subdevice = { vendor_id = 7, product_code = 2 }
[[drive]]
joint = "b"
bus_position = 1
counts_per_unit = 1.0
subdevice = { vendor_id = 7, product_code = 2 }
"#;

    fn bus() -> Vec<Found> {
        let f = |name: &str, v, p| Found {
            name: name.into(),
            vendor_id: v,
            product_code: p,
        };
        vec![f("EK", 2, 1), f("D1", 7, 1), f("D2", 7, 2)]
    }

    #[test]
    fn positions_identities_and_axes() {
        let t = touchplan_drive::parse_bus(Path::new("t"), TABLE).expect("table");
        let roles = assign(&bus(), &t.drives, &t.subdevices).expect("match");
        assert_eq!(
            roles,
            [
                Role::Other(0),
                Role::Drive(vec![0]),
                Role::Drive(vec![1, 2])
            ]
        );
        // a SubDevice that is not in the table
        let mut more = bus();
        more.push(Found {
            name: "IO".into(),
            vendor_id: 2,
            product_code: 9,
        });
        let e = assign(&more, &t.drives, &t.subdevices).expect_err("extra");
        assert!(
            e.contains("position 3") && e.contains("not in the drive table"),
            "{e}"
        );
        // an identity that is not there
        let e = assign(&bus()[..2], &t.drives, &t.subdevices).expect_err("missing");
        assert!(
            e.contains("joint \"b\"") && e.contains("no such SubDevice"),
            "{e}"
        );
    }

    #[test]
    fn two_selectors_for_one_subdevice_are_refused() {
        let text = TABLE.replace(
            "subdevice = { position = 1 }",
            "subdevice = { position = 2 }",
        );
        let t = touchplan_drive::parse_bus(Path::new("t"), &text).expect("table");
        let e = assign(&bus(), &t.drives, &t.subdevices).expect_err("twice");
        assert!(e.contains("already"), "{e}");
    }
}
