//! The SII EEPROM image of a SubDevice (ETG.1000.6 "Slave Information Interface", ETG.2010):
//! the fixed words 0x00..0x3F (ESC configuration, identity, mailbox) and the categories from
//! word 0x40 on (strings, general, FMMU, SyncManager, TxPDO, RxPDO), ending with 0xFFFF.
//!
//! The SyncManager layout every emulated device uses:
//!
//! | device | SM0 | SM1 | SM2 | SM3 |
//! |---|---|---|---|---|
//! | drive | mailbox out 0x1000, 128 B | mailbox in 0x1080, 128 B | outputs 0x1100 | inputs 0x1400 |
//! | I/O terminal | outputs 0x1000 | inputs 0x1080 | - | - |
//! | coupler | - | - | - | - |

use crate::device::{DeviceSpec, Kind, PdoAssignment};
use crate::pdo;

/// Mailbox out (main device -> SubDevice) start.
pub const MBX_OUT: u16 = 0x1000;
/// Mailbox in (SubDevice -> main device) start.
pub const MBX_IN: u16 = 0x1080;
/// Size of each mailbox.
pub const MBX_SIZE: u16 = 128;
/// A drive's process data outputs (SM2) start.
pub const PD_OUT: u16 = 0x1100;
/// A drive's process data inputs (SM3) start.
pub const PD_IN: u16 = 0x1400;
/// An I/O terminal's outputs (SM0) start.
pub const IO_OUT: u16 = 0x1000;
/// An I/O terminal's inputs (SM1) start.
pub const IO_IN: u16 = 0x1080;

/// SM control byte: mailbox, written by the main device, AL event.
pub const SM_CONTROL_MBX_OUT: u8 = 0x26;
/// SM control byte: mailbox, read by the main device, AL event.
pub const SM_CONTROL_MBX_IN: u8 = 0x22;
/// SM control byte: buffered, written by the main device, AL event, watchdog trigger.
pub const SM_CONTROL_PD_OUT: u8 = 0x64;
/// SM control byte: buffered, read by the main device, AL event.
pub const SM_CONTROL_PD_IN: u8 = 0x20;

/// Category type: strings.
pub const CAT_STRINGS: u16 = 10;
/// Category type: general.
pub const CAT_GENERAL: u16 = 30;
/// Category type: FMMU usage.
pub const CAT_FMMU: u16 = 40;
/// Category type: SyncManagers.
pub const CAT_SYNCM: u16 = 41;
/// Category type: TxPDOs.
pub const CAT_TXPDO: u16 = 50;
/// Category type: RxPDOs.
pub const CAT_RXPDO: u16 = 51;
/// End of categories.
pub const CAT_END: u16 = 0xFFFF;

/// One SyncManager as the device defines it (SII category 41 and the check at PRE-OP/SAFE-OP).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SmDefault {
    /// Physical start address.
    pub start: u16,
    /// Default length (0: from the PDO configuration).
    pub length: u16,
    /// Control byte.
    pub control: u8,
    /// Usage: 1 mailbox out, 2 mailbox in, 3 outputs, 4 inputs.
    pub usage: u8,
}

/// The SyncManagers of a device, by index.
pub fn sync_managers(spec: &DeviceSpec) -> Vec<SmDefault> {
    match spec.kind {
        Kind::Coupler => vec![],
        Kind::Io => vec![
            SmDefault {
                start: IO_OUT,
                length: u16::from(spec.io_bytes),
                control: SM_CONTROL_PD_OUT,
                usage: 3,
            },
            SmDefault {
                start: IO_IN,
                length: u16::from(spec.io_bytes),
                control: SM_CONTROL_PD_IN,
                usage: 4,
            },
        ],
        Kind::Drive => vec![
            SmDefault {
                start: MBX_OUT,
                length: MBX_SIZE,
                control: SM_CONTROL_MBX_OUT,
                usage: 1,
            },
            SmDefault {
                start: MBX_IN,
                length: MBX_SIZE,
                control: SM_CONTROL_MBX_IN,
                usage: 2,
            },
            SmDefault {
                start: PD_OUT,
                length: 0,
                control: SM_CONTROL_PD_OUT,
                usage: 3,
            },
            SmDefault {
                start: PD_IN,
                length: 0,
                control: SM_CONTROL_PD_IN,
                usage: 4,
            },
        ],
    }
}

/// CRC-8 of the ESC configuration area (words 0..6): polynomial x^8 + x^2 + x + 1, initial
/// value 0xFF, no reflection, as ETG.1000.6 specifies for SII word 7.
pub fn crc8(bytes: &[u8]) -> u8 {
    let mut crc = 0xFFu8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
        }
    }
    crc
}

fn push_u16(b: &mut Vec<u8>, v: u16) {
    b.extend_from_slice(&v.to_le_bytes());
}

fn category(out: &mut Vec<u8>, kind: u16, mut data: Vec<u8>) {
    if data.len() % 2 == 1 {
        data.push(0);
    }
    push_u16(out, kind);
    push_u16(out, (data.len() / 2) as u16);
    out.extend_from_slice(&data);
}

fn pdo_category(index: u16, sm: u8, entries: &[pdo::Entry]) -> Vec<u8> {
    let mut d = Vec::new();
    push_u16(&mut d, index);
    d.push(entries.len() as u8);
    d.push(sm);
    d.push(0); // synchronization
    d.push(0); // name string index
    push_u16(&mut d, 0); // flags
    for e in entries {
        push_u16(&mut d, e.index);
        d.push(e.subindex);
        d.push(0); // name
        d.push(pdo::data_type(e.bits));
        d.push(e.bits);
        push_u16(&mut d, 0);
    }
    d
}

/// The whole EEPROM image (bytes, little endian words).
pub fn image(spec: &DeviceSpec) -> Vec<u8> {
    let mut w = vec![0u8; 0x80]; // words 0x00..0x3F
    // Word 0: PDI control (0 = none); words 1..3 PDI configuration; word 4: station alias 0.
    let crc = crc8(&w[0..14]);
    w[14] = crc;
    let id = spec.identity;
    for (word, v) in [
        (0x08, id.vendor_id),
        (0x0A, id.product_code),
        (0x0C, id.revision),
        (0x0E, id.serial),
    ] {
        w[word * 2..word * 2 + 4].copy_from_slice(&v.to_le_bytes());
    }
    if spec.has_mailbox() {
        for (word, v) in [
            (0x18, MBX_OUT),
            (0x19, MBX_SIZE),
            (0x1A, MBX_IN),
            (0x1B, MBX_SIZE),
            (0x1C, 0x0004), // CoE
        ] {
            w[word * 2..word * 2 + 2].copy_from_slice(&u16::to_le_bytes(v));
        }
    }
    w[0x3F * 2] = 1; // version
    // categories
    let mut strings = vec![1u8, spec.name.len() as u8];
    strings.extend_from_slice(spec.name.as_bytes());
    category(&mut w, CAT_STRINGS, strings);
    let mut general = vec![0u8; 32];
    general[2] = 1; // order string index (the device's order code: its name here)
    general[3] = 1; // name string index
    general[5] = match (spec.kind, spec.pdo) {
        (Kind::Drive, PdoAssignment::Configurable) => 0x0F, // SDO, SDO info, PDO assign, PDO config
        (Kind::Drive, PdoAssignment::Fixed) => 0x03,
        _ => 0,
    };
    category(&mut w, CAT_GENERAL, general);
    let fmmu = match spec.kind {
        Kind::Coupler => vec![],
        Kind::Io => vec![1, 2],
        Kind::Drive => vec![1, 2, 3],
    };
    if !fmmu.is_empty() {
        category(&mut w, CAT_FMMU, fmmu);
    }
    let sms = sync_managers(spec);
    if !sms.is_empty() {
        let mut d = Vec::new();
        for s in &sms {
            push_u16(&mut d, s.start);
            push_u16(&mut d, s.length);
            d.push(s.control);
            d.push(0);
            d.push(1); // enable
            d.push(s.usage);
        }
        category(&mut w, CAT_SYNCM, d);
    }
    match spec.kind {
        Kind::Io => {
            let outs: Vec<pdo::Entry> = (1..=spec.io_bytes)
                .map(|i| pdo::Entry::new(0x7000, i, 8))
                .collect();
            let ins: Vec<pdo::Entry> = (1..=spec.io_bytes)
                .map(|i| pdo::Entry::new(0x6000, i, 8))
                .collect();
            category(&mut w, CAT_RXPDO, pdo_category(0x1600, 0, &outs));
            category(&mut w, CAT_TXPDO, pdo_category(0x1A00, 1, &ins));
        }
        Kind::Drive => {
            for a in 0..spec.axes {
                let (rx, tx) = pdo::default_mapping(a);
                category(&mut w, CAT_RXPDO, pdo_category(pdo::rx_index(a), 2, &rx));
                category(&mut w, CAT_TXPDO, pdo_category(pdo::tx_index(a), 3, &tx));
            }
        }
        Kind::Coupler => {}
    }
    push_u16(&mut w, CAT_END);
    push_u16(&mut w, 0);
    // EEPROM size (word 0x3E): KiBit - 1, at least 2 KiBit.
    let kibit = (w.len() * 8).div_ceil(1024).max(2).next_power_of_two();
    w[0x3E * 2..0x3E * 2 + 2].copy_from_slice(&((kibit - 1) as u16).to_le_bytes());
    w
}

/// The categories of an image: `(type, data)` until the end marker (a reader for tests and
/// for the SyncManager check).
pub fn categories(image: &[u8]) -> Vec<(u16, &[u8])> {
    let mut out = Vec::new();
    let mut at = 0x80;
    while at + 4 <= image.len() {
        let kind = u16::from_le_bytes([image[at], image[at + 1]]);
        let words = usize::from(u16::from_le_bytes([image[at + 2], image[at + 3]]));
        if kind == CAT_END {
            break;
        }
        let end = (at + 4 + 2 * words).min(image.len());
        out.push((kind, &image[at + 4..end]));
        at = end;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_matches_polynomial_long_division() {
        // Oracle: "123456789" with the first byte XORed with the initial 0xFF, eight zero bits
        // appended, divided by x^8 + x^2 + x + 1 (0x107) as a polynomial over GF(2) (computed
        // with Python's big integers): remainder 0xFB.
        assert_eq!(crc8(b"123456789"), 0xFB);
        assert_eq!(crc8(&[]), 0xFF);
    }

    #[test]
    fn identity_mailbox_and_categories() {
        let spec = DeviceSpec::drive("EMU-DRIVE").with_axes(2);
        let img = image(&spec);
        let word = |w: usize| u16::from_le_bytes([img[2 * w], img[2 * w + 1]]);
        let dword = |w: usize| u32::from(word(w)) | (u32::from(word(w + 1)) << 16);
        assert_eq!(dword(0x08), spec.identity.vendor_id);
        assert_eq!(dword(0x0A), spec.identity.product_code);
        assert_eq!((word(0x18), word(0x19)), (MBX_OUT, MBX_SIZE));
        assert_eq!(word(0x1C), 4, "CoE");
        assert_eq!(img[14], crc8(&img[0..14]));
        let cats = categories(&img);
        let kinds: Vec<u16> = cats.iter().map(|c| c.0).collect();
        assert_eq!(
            kinds,
            [
                CAT_STRINGS,
                CAT_GENERAL,
                CAT_FMMU,
                CAT_SYNCM,
                CAT_RXPDO,
                CAT_TXPDO,
                CAT_RXPDO,
                CAT_TXPDO
            ]
        );
        let (_, strings) = cats[0];
        assert_eq!(&strings[2..2 + 9], b"EMU-DRIVE");
        let (_, sm) = cats[3];
        assert_eq!(sm.len(), 32);
        assert_eq!(u16::from_le_bytes([sm[16], sm[17]]), PD_OUT);
        assert_eq!(sm[20], SM_CONTROL_PD_OUT);
        assert_eq!(sm[23], 3);
        // the second axis's RxPDO is 0x1610 with objects at +0x800
        let (_, rx1) = cats[6];
        assert_eq!(u16::from_le_bytes([rx1[0], rx1[1]]), 0x1610);
        assert_eq!(u16::from_le_bytes([rx1[8], rx1[9]]), 0x6840);
    }

    #[test]
    fn a_coupler_has_no_mailbox_and_no_sync_managers() {
        let img = image(&DeviceSpec::coupler("EK"));
        assert_eq!(u16::from_le_bytes([img[0x1C * 2], img[0x1C * 2 + 1]]), 0);
        assert!(
            categories(&img)
                .iter()
                .all(|c| c.0 != CAT_SYNCM && c.0 != CAT_FMMU)
        );
    }
}
