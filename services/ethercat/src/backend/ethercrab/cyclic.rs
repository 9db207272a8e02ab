//! The cyclic frame: our own EtherCAT frame, built once at bring-up and sent every cycle on the
//! bus socket (no ethercrab future, PDU slot or timer in the cycle, nothing allocated):
//!
//! | datagram | what |
//! |---|---|
//! | NOP, address [`MARKER`], 8 bytes | the cycle number: a reply is matched to its cycle exactly; a late one is recognised and dropped |
//! | FRMW 0x0910 of the DC reference, 8 bytes (with DC) | the reference's system time, written into every other clock: continuous drift compensation, and the phase of the cycle |
//! | LRW of the whole process image | outputs written, inputs read; working counter +1 per SubDevice with inputs, +2 with outputs |
//! | BRD 0x0130, 2 bytes | the OR of every SubDevice's AL status; working counter = number of SubDevices |
//!
//! SubDevices do not change a NOP datagram, so the marker and the cycle number come back as sent.

use super::socket::ETHERTYPE;

/// The NOP datagram's address: "TPCY".
pub const MARKER: u32 = 0x5450_4359;
/// Largest process image in one cyclic frame (bytes).
pub const MAX_PDI: usize = 1400;
/// The main device's source MAC address (ethercrab's: replies come back with the locally
/// administered bit set by the first SubDevice).
pub const SOURCE_MAC: [u8; 6] = [0x10; 6];

const ETH: usize = 14;
const HDR: usize = 2;
const DGH: usize = 10;

/// What a reply said.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reply {
    /// The cycle number it carries.
    pub cycle: u64,
    /// Working counter of the LRW.
    pub lrw_wkc: u16,
    /// Working counter of the AL status read: SubDevices that answered.
    pub al_wkc: u16,
    /// OR of the AL status registers (bits 0..3 state, bit 4 error).
    pub al_status: u16,
    /// The DC reference's system time when the frame passed it.
    pub dc_time: Option<u64>,
}

/// The frame and where its parts are.
#[derive(Debug, Clone)]
pub struct CyclicFrame {
    buf: [u8; 1514],
    len: usize,
    cycle_at: usize,
    dc_at: Option<usize>,
    lrw_at: usize,
    pdi_len: usize,
    al_at: usize,
}

fn push_datagram(
    buf: &mut [u8],
    at: &mut usize,
    cmd: u8,
    address: u32,
    len: usize,
    more: bool,
) -> usize {
    buf[*at] = cmd;
    buf[*at + 1] = 0;
    buf[*at + 2..*at + 6].copy_from_slice(&address.to_le_bytes());
    let lf = (len as u16) | if more { 0x8000 } else { 0 };
    buf[*at + 6..*at + 8].copy_from_slice(&lf.to_le_bytes());
    buf[*at + 8..*at + 10].fill(0);
    let data = *at + DGH;
    buf[data..data + len + 2].fill(0);
    *at = data + len + 2;
    data
}

impl CyclicFrame {
    /// The frame for a process image of `pdi_len` bytes at logical `pdi_start`, with the DC
    /// reference at station `dc_reference` (None: no DC datagram).
    pub fn new(pdi_start: u32, pdi_len: usize, dc_reference: Option<u16>) -> Option<Self> {
        if pdi_len > MAX_PDI {
            return None;
        }
        let mut buf = [0u8; 1514];
        buf[0..6].fill(0xFF);
        buf[6..12].copy_from_slice(&SOURCE_MAC);
        buf[12..14].copy_from_slice(&ETHERTYPE.to_be_bytes());
        let mut at = ETH + HDR;
        let cycle_at = push_datagram(&mut buf, &mut at, 0x00, MARKER, 8, true);
        let dc_at = dc_reference.map(|r| {
            push_datagram(
                &mut buf,
                &mut at,
                0x0E,
                (0x0910u32 << 16) | u32::from(r),
                8,
                true,
            )
        });
        let lrw_at = push_datagram(&mut buf, &mut at, 0x0C, pdi_start, pdi_len, true);
        let al_at = push_datagram(&mut buf, &mut at, 0x07, 0x0130u32 << 16, 2, false);
        let payload = (at - ETH - HDR) as u16;
        buf[ETH..ETH + 2].copy_from_slice(&(payload | 0x1000).to_le_bytes());
        let len = at.max(60);
        Some(Self {
            buf,
            len,
            cycle_at,
            dc_at,
            lrw_at,
            pdi_len,
            al_at,
        })
    }

    /// The process image in the frame (outputs are written here; its input part is
    /// overwritten by the SubDevices).
    pub fn image_mut(&mut self) -> &mut [u8] {
        &mut self.buf[self.lrw_at..self.lrw_at + self.pdi_len]
    }

    /// Stamps cycle `k` and clears the working counters and read data.
    pub fn prepare(&mut self, k: u64) {
        self.buf[self.cycle_at..self.cycle_at + 8].copy_from_slice(&k.to_le_bytes());
        self.buf[self.cycle_at - DGH + 1] = k as u8;
        self.buf[self.cycle_at + 8..self.cycle_at + 10].fill(0);
        if let Some(d) = self.dc_at {
            self.buf[d..d + 10].fill(0);
        }
        let w = self.lrw_at + self.pdi_len;
        self.buf[w..w + 2].fill(0);
        self.buf[self.al_at..self.al_at + 4].fill(0);
    }

    /// The bytes to send.
    pub fn bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    /// Parses a reply to this frame (same layout); `None` when it is not one.
    pub fn parse(&self, frame: &[u8]) -> Option<Reply> {
        if frame.len() < self.al_at + 4 || !is_cyclic(frame) || frame[6] & 0x02 == 0 {
            return None;
        }
        // Same layout: the same datagram commands at the same places.
        if frame[self.lrw_at - DGH] != 0x0C || frame[self.al_at - DGH] != 0x07 {
            return None;
        }
        let u16_at = |a: usize| u16::from_le_bytes([frame[a], frame[a + 1]]);
        let mut c = [0u8; 8];
        c.copy_from_slice(&frame[self.cycle_at..self.cycle_at + 8]);
        let dc_time = self.dc_at.map(|d| {
            let mut t = [0u8; 8];
            t.copy_from_slice(&frame[d..d + 8]);
            u64::from_le_bytes(t)
        });
        Some(Reply {
            cycle: u64::from_le_bytes(c),
            lrw_wkc: u16_at(self.lrw_at + self.pdi_len),
            al_wkc: u16_at(self.al_at + 2),
            al_status: u16_at(self.al_at),
            dc_time,
        })
    }

    /// The process image of a reply (after [`CyclicFrame::parse`] accepted it).
    pub fn reply_image<'a>(&self, frame: &'a [u8]) -> &'a [u8] {
        &frame[self.lrw_at..self.lrw_at + self.pdi_len]
    }
}

/// Whether `frame` is one of our cyclic frames (sent or replied): its first datagram is a NOP
/// with our marker.
pub fn is_cyclic(frame: &[u8]) -> bool {
    frame.len() >= ETH + HDR + DGH + 8
        && frame[12..14] == ETHERTYPE.to_be_bytes()
        && frame[ETH + HDR] == 0x00
        && frame[ETH + HDR + 2..ETH + HDR + 6] == MARKER.to_le_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reply made by hand the way ESCs would: LA bit, working counters, data.
    #[test]
    fn frame_layout_and_reply() {
        let mut f = CyclicFrame::new(0, 20, Some(0x1000)).expect("frame");
        f.image_mut()[15] = 0xAB;
        f.prepare(77);
        let b = f.bytes().to_vec();
        assert_eq!(&b[12..14], &[0x88, 0xA4]);
        let hdr = u16::from_le_bytes([b[14], b[15]]);
        assert_eq!(hdr >> 12, 1);
        // NOP(8) + FRMW(8) + LRW(20) + BRD(2), 12 bytes of header and WKC each
        assert_eq!(usize::from(hdr & 0x7FF), 4 * 12 + 8 + 8 + 20 + 2);
        assert_eq!(b[16], 0x00, "NOP first");
        assert_eq!(b[16 + 1], 77, "index = cycle");
        assert!(is_cyclic(&b));
        assert_eq!(f.parse(&b), None, "not from a SubDevice (no LA bit)");
        let mut r = b.clone();
        r[6] |= 0x02;
        let lrw = 16 + 20 + 20 + 10;
        r[lrw + 20] = 7; // LRW wkc
        let al = lrw + 20 + 2 + 10;
        r[al] = 0x08;
        r[al + 2] = 3;
        r[16 + 20 + 10..16 + 20 + 18].copy_from_slice(&123_456u64.to_le_bytes());
        let reply = f.parse(&r).expect("reply");
        assert_eq!(
            reply,
            Reply {
                cycle: 77,
                lrw_wkc: 7,
                al_wkc: 3,
                al_status: 0x08,
                dc_time: Some(123_456)
            }
        );
        assert_eq!(f.reply_image(&r)[15], 0xAB);
        // preparing the next cycle clears the counters
        f.prepare(78);
        assert!(f.bytes()[lrw + 20] == 0 && f.bytes()[al + 2] == 0);
        assert!(CyclicFrame::new(0, MAX_PDI + 1, None).is_none());
        let small = CyclicFrame::new(0, 4, None).expect("no dc");
        assert!(small.bytes().len() >= 60, "padded to the Ethernet minimum");
    }
}
