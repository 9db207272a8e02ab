//! The bus topology in the drive table: which SubDevice a drive is (by position or by
//! identity), and the SubDevices that are not drives (couplers, I/O terminals), listed as
//! `[[subdevice]]` with their process data ignored or exposed as named I/O.

use serde::Deserialize;

/// How a table entry finds its SubDevice on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Selector {
    /// The SubDevice at this position (0 = the first after the main device, couplers and
    /// terminals counted).
    Position(u16),
    /// The `instance`-th (0-based, in bus order) SubDevice with this identity (SII / 0x1018).
    Identity {
        /// Vendor id.
        vendor_id: u32,
        /// Product code.
        product_code: u32,
        /// Which of several with the same identity.
        instance: u16,
    },
}

impl std::fmt::Display for Selector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Selector::Position(p) => write!(f, "position {p}"),
            Selector::Identity {
                vendor_id,
                product_code,
                instance,
            } => write!(
                f,
                "vendor {vendor_id:#010x} product {product_code:#010x} instance {instance}"
            ),
        }
    }
}

/// A selector as written: `position`, or `vendor_id` with `product_code` (and `instance`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawSelector {
    /// Position on the bus.
    pub position: Option<u16>,
    /// Vendor id.
    pub vendor_id: Option<u32>,
    /// Product code.
    pub product_code: Option<u32>,
    /// Which of several with this identity (default 0).
    pub instance: Option<u16>,
}

impl RawSelector {
    /// The selector, or why the combination of keys is not one.
    pub fn resolve(&self) -> Result<Selector, String> {
        match (
            self.position,
            self.vendor_id,
            self.product_code,
            self.instance,
        ) {
            (Some(p), None, None, None) => Ok(Selector::Position(p)),
            (None, Some(v), Some(c), i) => Ok(Selector::Identity {
                vendor_id: v,
                product_code: c,
                instance: i.unwrap_or(0),
            }),
            (None, None, None, None) => {
                Err("needs `position` or `vendor_id` and `product_code`".into())
            }
            (Some(_), _, _, _) => Err("`position` and an identity exclude each other".into()),
            _ => Err("an identity needs both `vendor_id` and `product_code`".into()),
        }
    }
}

/// What a non-drive SubDevice is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SubDeviceKind {
    /// A bus coupler: no process data.
    Coupler,
    /// An I/O terminal or any other SubDevice with process data the stage does not drive.
    Io,
}

/// Direction of a named I/O point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// From the SubDevice (its TxPDO).
    Input,
    /// To the SubDevice (its RxPDO).
    Output,
}

/// A named I/O point of a SubDevice's process data.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IoPoint {
    /// Name (unique within the table).
    pub name: String,
    /// Input or output.
    pub direction: Direction,
    /// Byte offset in the SubDevice's input or output image.
    pub byte: u16,
    /// A single bit (0..=7) of that byte; absent: the whole byte.
    pub bit: Option<u8>,
}

/// A `[[subdevice]]` entry.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubDeviceConfig {
    /// Name for logs and errors.
    pub name: String,
    /// Coupler or I/O.
    pub kind: SubDeviceKind,
    /// Position on the bus.
    pub position: Option<u16>,
    /// Vendor id.
    pub vendor_id: Option<u32>,
    /// Product code.
    pub product_code: Option<u32>,
    /// Which of several with this identity.
    pub instance: Option<u16>,
    /// Bytes of inputs the SubDevice must have (checked at start-up; absent: any).
    pub input_bytes: Option<u16>,
    /// Bytes of outputs (outputs are written as zero unless named).
    pub output_bytes: Option<u16>,
    /// Named I/O points (the rest of its process data is ignored).
    #[serde(default)]
    pub io: Vec<IoPoint>,
}

impl SubDeviceConfig {
    /// Its selector.
    pub fn selector(&self) -> Result<Selector, String> {
        RawSelector {
            position: self.position,
            vendor_id: self.vendor_id,
            product_code: self.product_code,
            instance: self.instance,
        }
        .resolve()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selectors() {
        let p = RawSelector {
            position: Some(3),
            ..Default::default()
        };
        assert_eq!(p.resolve(), Ok(Selector::Position(3)));
        let id = RawSelector {
            vendor_id: Some(2),
            product_code: Some(7),
            ..Default::default()
        };
        assert_eq!(
            id.resolve(),
            Ok(Selector::Identity {
                vendor_id: 2,
                product_code: 7,
                instance: 0
            })
        );
        assert!(
            RawSelector {
                vendor_id: Some(2),
                ..Default::default()
            }
            .resolve()
            .is_err()
        );
        assert!(
            RawSelector {
                position: Some(1),
                vendor_id: Some(2),
                product_code: Some(3),
                instance: None
            }
            .resolve()
            .is_err()
        );
        assert!(RawSelector::default().resolve().is_err());
    }
}
