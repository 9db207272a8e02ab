//! A drive's CoE object dictionary (CiA 301 communication objects, the EtherCAT SyncManager
//! objects of ETG.1000.6 and the CiA 402 objects of every axis), with the access rules of the
//! SDO server: which objects exist, who may write them in which AL state, and what a PDO
//! mapping or assignment may contain.
//!
//! Values are stored little endian, the way they travel on the wire.

use crate::device::{DeviceSpec, PdoAssignment};
use crate::pdo::{self, AXIS_OBJECTS, Entry, obj};
use crate::regs::al;
use std::collections::BTreeMap;

/// SDO abort codes (CiA 301, ETG.1000.6 table "SDO abort codes").
pub mod abort {
    /// Toggle bit not alternated.
    pub const TOGGLE: u32 = 0x0503_0000;
    /// Client/server command specifier not valid or unknown.
    pub const COMMAND: u32 = 0x0504_0001;
    /// Unsupported access to an object.
    pub const UNSUPPORTED_ACCESS: u32 = 0x0601_0000;
    /// Attempt to write a read only object.
    pub const READ_ONLY: u32 = 0x0601_0002;
    /// Sub-index cannot be written, sub-index 0 must be 0 for write access.
    pub const SI0_NOT_ZERO: u32 = 0x0601_0003;
    /// The object does not exist in the object dictionary.
    pub const NO_OBJECT: u32 = 0x0602_0000;
    /// The object cannot be mapped to the PDO.
    pub const NOT_MAPPABLE: u32 = 0x0604_0041;
    /// The number and length of the objects to be mapped would exceed the PDO length.
    pub const PDO_TOO_LONG: u32 = 0x0604_0042;
    /// Data type does not match, length of service parameter does not match.
    pub const LENGTH: u32 = 0x0607_0010;
    /// Sub-index does not exist.
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    /// Value range of parameter exceeded.
    pub const RANGE: u32 = 0x0609_0030;
    /// Data cannot be transferred or stored because of the present device state.
    pub const DEVICE_STATE: u32 = 0x0800_0022;
}

/// Who may write an entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Nobody.
    ReadOnly,
    /// The main device, in any state.
    ReadWrite,
    /// The main device, in PRE-OP only.
    ReadWritePreOp,
}

/// One entry (an object's sub-index).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Value {
    /// The bytes (little endian).
    pub bytes: Vec<u8>,
    /// Write access.
    pub access: Access,
}

/// The object dictionary.
#[derive(Debug, Clone)]
pub struct Od {
    entries: BTreeMap<(u16, u8), Value>,
    axes: u8,
    fixed: bool,
}

/// Most entries of one mapping object (sub-indices 1..=MAX_MAPPED).
pub const MAX_MAPPED: u8 = 10;
/// Largest PDO in bytes.
pub const MAX_PDO_BYTES: usize = 32;

impl Od {
    /// The dictionary of a drive (empty for devices without a mailbox).
    pub fn new(spec: &DeviceSpec) -> Self {
        let mut od = Self {
            entries: BTreeMap::new(),
            axes: spec.axes,
            fixed: spec.pdo == PdoAssignment::Fixed,
        };
        if !spec.has_mailbox() {
            return od;
        }
        use Access::*;
        let map_access = if od.fixed { ReadOnly } else { ReadWritePreOp };
        od.put(0x1000, 0, 0x0002_0192u32.to_le_bytes().to_vec(), ReadOnly);
        od.put(0x1008, 0, spec.name.as_bytes().to_vec(), ReadOnly);
        od.put(0x1018, 0, vec![4], ReadOnly);
        let id = spec.identity;
        for (s, v) in [
            (1, id.vendor_id),
            (2, id.product_code),
            (3, id.revision),
            (4, id.serial),
        ] {
            od.put(0x1018, s, v.to_le_bytes().to_vec(), ReadOnly);
        }
        od.put(0x1C00, 0, vec![4], ReadOnly);
        for (s, t) in [(1, 1u8), (2, 2), (3, 3), (4, 4)] {
            od.put(0x1C00, s, vec![t], ReadOnly);
        }
        // A vendor octet string longer than a mailbox: exercises segmented transfers.
        od.put(0x2100, 0, (0..200u8).collect(), ReadWrite);
        for (sm, dir) in [(0x1C12u16, true), (0x1C13, false)] {
            od.put(sm, 0, vec![spec.axes], map_access);
            for a in 0..spec.axes {
                let p = if dir {
                    pdo::rx_index(a)
                } else {
                    pdo::tx_index(a)
                };
                od.put(sm, a + 1, p.to_le_bytes().to_vec(), map_access);
            }
            for s in spec.axes + 1..=4 {
                od.put(sm, s, vec![0, 0], map_access);
            }
        }
        for sm in [0x1C32u16, 0x1C33] {
            od.put(sm, 0, vec![32], ReadOnly);
            od.put(sm, 1, 0u16.to_le_bytes().to_vec(), ReadWritePreOp); // sync mode
            od.put(sm, 2, 1_000_000u32.to_le_bytes().to_vec(), ReadWritePreOp); // cycle time
            od.put(sm, 3, 0u32.to_le_bytes().to_vec(), ReadWritePreOp); // shift time
            od.put(sm, 4, 0x0007u16.to_le_bytes().to_vec(), ReadOnly); // free run, SM, DC
            od.put(sm, 5, 125_000u32.to_le_bytes().to_vec(), ReadOnly); // minimum cycle
            od.put(sm, 6, 20_000u32.to_le_bytes().to_vec(), ReadOnly); // calc and copy
            od.put(sm, 0x20, vec![0], ReadOnly); // sync error
        }
        for a in 0..spec.axes {
            let (rx, tx) = pdo::default_mapping(a);
            for (p, entries) in [(pdo::rx_index(a), rx), (pdo::tx_index(a), tx)] {
                od.put(p, 0, vec![entries.len() as u8], map_access);
                for s in 1..=MAX_MAPPED {
                    let v = entries.get(usize::from(s - 1)).map_or(0, Entry::value);
                    od.put(p, s, v.to_le_bytes().to_vec(), map_access);
                }
            }
            let o = pdo::axis_offset(a);
            for (index, bits, rx) in AXIS_OBJECTS {
                let access = if rx { ReadWrite } else { ReadOnly };
                od.put(index + o, 0, vec![0; usize::from(bits) / 8], access);
            }
            od.put(
                obj::QUICK_STOP_OPTION + o,
                0,
                6i16.to_le_bytes().to_vec(),
                ReadWrite,
            );
            od.put(
                obj::SUPPORTED_MODES + o,
                0,
                0x0380u32.to_le_bytes().to_vec(),
                ReadOnly,
            );
            if spec.has_abort_option {
                od.put(
                    obj::ABORT_CONNECTION + o,
                    0,
                    1i16.to_le_bytes().to_vec(),
                    ReadWrite,
                );
            }
        }
        od
    }

    fn put(&mut self, index: u16, sub: u8, bytes: Vec<u8>, access: Access) {
        self.entries.insert((index, sub), Value { bytes, access });
    }

    /// Whether the dictionary is empty (a device without CoE).
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The entry, if it exists.
    pub fn get(&self, index: u16, sub: u8) -> Option<&Value> {
        self.entries.get(&(index, sub))
    }

    /// Whether the object exists (any sub-index).
    pub fn has_object(&self, index: u16) -> bool {
        self.entries
            .range((index, 0)..=(index, 255))
            .next()
            .is_some()
    }

    /// An SDO upload.
    pub fn read(&self, index: u16, sub: u8) -> Result<&[u8], u32> {
        match self.get(index, sub) {
            Some(v) => Ok(&v.bytes),
            None if self.has_object(index) => Err(abort::NO_SUBINDEX),
            None => Err(abort::NO_OBJECT),
        }
    }

    /// The application's own write (no access check); the size must match.
    pub fn set(&mut self, index: u16, sub: u8, bytes: &[u8]) {
        if let Some(v) = self.entries.get_mut(&(index, sub))
            && v.bytes.len() == bytes.len()
        {
            v.bytes.copy_from_slice(bytes);
        }
    }

    /// An unsigned value of up to 4 bytes (0 if missing).
    pub fn uint(&self, index: u16, sub: u8) -> u32 {
        let mut b = [0u8; 4];
        if let Some(v) = self.get(index, sub) {
            let n = v.bytes.len().min(4);
            b[..n].copy_from_slice(&v.bytes[..n]);
        }
        u32::from_le_bytes(b)
    }

    /// A signed value of 1, 2 or 4 bytes (0 if missing).
    pub fn int(&self, index: u16, sub: u8) -> i32 {
        match self.get(index, sub).map(|v| v.bytes.as_slice()) {
            Some(&[a]) => i32::from(a as i8),
            Some(&[a, b]) => i32::from(i16::from_le_bytes([a, b])),
            Some(&[a, b, c, d]) => i32::from_le_bytes([a, b, c, d]),
            _ => 0,
        }
    }

    /// The entries of a PDO mapping object (sub 1..=sub 0).
    pub fn mapping(&self, pdo_index: u16) -> Vec<Entry> {
        let n = self.uint(pdo_index, 0) as u8;
        (1..=n)
            .map(|s| Entry::from_value(self.uint(pdo_index, s)))
            .collect()
    }

    /// Every entry assigned to SyncManager `sm_object` (0x1C12 or 0x1C13), in image order.
    pub fn assigned(&self, sm_object: u16) -> Vec<Entry> {
        let n = self.uint(sm_object, 0) as u8;
        (1..=n)
            .flat_map(|s| self.mapping(self.uint(sm_object, s) as u16))
            .collect()
    }

    /// Bytes of the process data assigned to `sm_object`.
    pub fn assigned_bytes(&self, sm_object: u16) -> usize {
        self.assigned(sm_object)
            .iter()
            .map(|e| usize::from(e.bits) / 8)
            .sum()
    }

    fn mappable(&self, e: &Entry, rx: bool) -> bool {
        if e.index == 0 && e.subindex == 0 {
            return e.bits.is_multiple_of(8) && e.bits > 0; // a gap
        }
        (0..self.axes).any(|a| {
            AXIS_OBJECTS.iter().any(|&(i, bits, is_rx)| {
                i + pdo::axis_offset(a) == e.index
                    && e.subindex == 0
                    && bits == e.bits
                    && is_rx == rx
            })
        })
    }

    /// An SDO download in AL state `state`: the access rules and the checks of PDO mapping and
    /// assignment objects.
    pub fn write(&mut self, index: u16, sub: u8, data: &[u8], state: u8) -> Result<(), u32> {
        let Some(v) = self.get(index, sub) else {
            return Err(if self.has_object(index) {
                abort::NO_SUBINDEX
            } else {
                abort::NO_OBJECT
            });
        };
        match v.access {
            Access::ReadOnly => return Err(abort::READ_ONLY),
            Access::ReadWritePreOp if state != al::PRE_OP => return Err(abort::DEVICE_STATE),
            _ => {}
        }
        if index != 0x2100 && data.len() != v.bytes.len() {
            return Err(abort::LENGTH);
        }
        let is_mapping = (0x1600..0x1800).contains(&index) || (0x1A00..0x1C00).contains(&index);
        let is_assign = index == 0x1C12 || index == 0x1C13;
        if is_mapping || is_assign {
            let count = self.uint(index, 0);
            if sub != 0 && count != 0 {
                return Err(abort::SI0_NOT_ZERO);
            }
        }
        if is_mapping && sub == 0 {
            let n = data[0];
            if n > MAX_MAPPED {
                return Err(abort::RANGE);
            }
            let rx = index < 0x1800;
            let entries: Vec<Entry> = (1..=n)
                .map(|s| Entry::from_value(self.uint(index, s)))
                .collect();
            if entries.iter().any(|e| !self.mappable(e, rx)) {
                return Err(abort::NOT_MAPPABLE);
            }
            let bytes: usize = entries.iter().map(|e| usize::from(e.bits) / 8).sum();
            if bytes > MAX_PDO_BYTES {
                return Err(abort::PDO_TOO_LONG);
            }
        }
        if is_assign && sub != 0 {
            let p = u16::from_le_bytes([data[0], data[1]]);
            let rx = index == 0x1C12;
            let ok = (0..self.axes).any(|a| {
                p == if rx {
                    pdo::rx_index(a)
                } else {
                    pdo::tx_index(a)
                }
            });
            if !ok {
                return Err(abort::RANGE);
            }
        }
        if is_assign && sub == 0 && data[0] > 4 {
            return Err(abort::RANGE);
        }
        if (index == 0x1C32 || index == 0x1C33) && sub == 1 {
            let mode = u16::from_le_bytes([data[0], data[1]]);
            if mode > 2 {
                return Err(abort::RANGE);
            }
        }
        if index == 0x2100 && data.len() > 200 {
            return Err(abort::LENGTH);
        }
        if let Some(v) = self.entries.get_mut(&(index, sub)) {
            if index == 0x2100 {
                v.bytes = data.to_vec();
            } else {
                v.bytes.copy_from_slice(data);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn od() -> Od {
        Od::new(&DeviceSpec::drive("d").with_axes(2))
    }

    #[test]
    fn default_assignment_and_sizes() {
        let od = od();
        assert_eq!(od.uint(0x1C12, 0), 2);
        assert_eq!(od.uint(0x1C12, 2), 0x1610);
        assert_eq!(od.assigned_bytes(0x1C12), 26);
        assert_eq!(od.assigned_bytes(0x1C13), 30);
        assert_eq!(
            od.read(0x1018, 1),
            Ok(&crate::device::TEST_VENDOR.to_le_bytes()[..])
        );
        assert_eq!(od.read(0x1018, 9), Err(abort::NO_SUBINDEX));
        assert_eq!(od.read(0x5555, 0), Err(abort::NO_OBJECT));
    }

    #[test]
    fn remapping_follows_the_rules() {
        let mut od = od();
        let pre = al::PRE_OP;
        // entries only while sub 0 is 0
        assert_eq!(
            od.write(0x1600, 1, &0x6040_0010u32.to_le_bytes(), pre),
            Err(abort::SI0_NOT_ZERO)
        );
        od.write(0x1600, 0, &[0], pre).expect("clear");
        od.write(0x1600, 1, &0x6040_0010u32.to_le_bytes(), pre)
            .expect("cw");
        od.write(0x1600, 2, &0x60FF_0020u32.to_le_bytes(), pre)
            .expect("tv");
        od.write(0x1600, 0, &[2], pre).expect("count");
        assert_eq!(od.mapping(0x1600).len(), 2);
        assert_eq!(od.assigned_bytes(0x1C12), 6 + 13);
        // an input object in an RxPDO, a wrong size: refused at the count
        od.write(0x1600, 0, &[0], pre).expect("clear");
        od.write(0x1600, 1, &0x6041_0010u32.to_le_bytes(), pre)
            .expect("write");
        assert_eq!(od.write(0x1600, 0, &[1], pre), Err(abort::NOT_MAPPABLE));
        od.write(0x1600, 1, &0x6040_0020u32.to_le_bytes(), pre)
            .expect("write");
        assert_eq!(od.write(0x1600, 0, &[1], pre), Err(abort::NOT_MAPPABLE));
        // only in PRE-OP; wrong lengths; assignment of a TxPDO to SM2
        assert_eq!(
            od.write(0x1C12, 0, &[0], al::SAFE_OP),
            Err(abort::DEVICE_STATE)
        );
        assert_eq!(od.write(0x6040, 0, &[1, 2, 3, 4], pre), Err(abort::LENGTH));
        od.write(0x1C12, 0, &[0], pre).expect("clear");
        assert_eq!(
            od.write(0x1C12, 1, &0x1A00u16.to_le_bytes(), pre),
            Err(abort::RANGE)
        );
        assert_eq!(
            od.write(0x1C32, 1, &7u16.to_le_bytes(), pre),
            Err(abort::RANGE)
        );
        assert_eq!(od.write(0x1018, 1, &[0; 4], pre), Err(abort::READ_ONLY));
    }

    #[test]
    fn a_fixed_drive_refuses_every_pdo_write_and_may_lack_0x6007() {
        let mut spec = DeviceSpec::drive("f").fixed_pdo();
        spec.has_abort_option = false;
        let mut od = Od::new(&spec);
        for (i, s) in [(0x1C12, 0), (0x1C13, 0), (0x1600, 0), (0x1A00, 1)] {
            assert_eq!(
                od.write(
                    i,
                    s,
                    &vec![0; od.read(i, s).expect("exists").len()],
                    al::PRE_OP
                ),
                Err(abort::READ_ONLY)
            );
        }
        assert_eq!(
            od.write(0x6007, 0, &3i16.to_le_bytes(), al::PRE_OP),
            Err(abort::NO_OBJECT)
        );
        assert_eq!(od.assigned_bytes(0x1C12), 13);
    }
}
