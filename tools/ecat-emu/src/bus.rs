//! A line of ESCs behind one Ethernet port, and what happens to a frame on its way through
//! them (ETG.1000.4, "EtherCAT frame structure" and the command types): every SubDevice
//! processes every datagram as the frame passes, in bus order; position addresses are
//! incremented by each SubDevice; the working counter counts the successful accesses; the last
//! SubDevice sends the frame back, and the first sets the locally administered bit of the
//! source MAC address on its way out.
//!
//! Also the fault injection of the emulator ([`Faults`]): dropped frames, replies held back
//! past a timeout, wrong working counters, and a cable unplugged (after `k` SubDevices).

use crate::device::DeviceSpec;
use crate::esc::Esc;

/// EtherCAT ethertype.
pub const ETHERTYPE: u16 = 0x88A4;
/// Time a frame needs through one SubDevice (processing and cable), forward (ns).
pub const HOP_NS: u64 = 150;

/// Fault injection state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Faults {
    /// Drop the next frames (no reply).
    pub drop_next: u64,
    /// Hold the reply back this long (us) ...
    pub delay_us: u64,
    /// ... every this many frames (0: off).
    pub delay_every: u64,
    /// Hold only the next reply back (then off).
    pub delay_once: bool,
    /// Reply with a working counter one too low on the logical datagrams of the next frames.
    pub wkc_next: u64,
    /// Only the first `k` SubDevices are connected (Some(0): unplugged at the main device).
    pub reach: Option<usize>,
}

/// Counters of the bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct BusStats {
    /// EtherCAT frames received.
    pub frames: u64,
    /// Replies sent back.
    pub replies: u64,
    /// Frames dropped by injection.
    pub dropped: u64,
    /// Frames lost while unplugged.
    pub unplugged: u64,
    /// Replies held back.
    pub delayed: u64,
    /// Replies with a corrupted working counter.
    pub wkc_corrupted: u64,
    /// Malformed frames (dropped).
    pub malformed: u64,
    /// Host time of the last unplug (ns).
    pub unplugged_at_ns: u64,
    /// Host time of the last replug (ns).
    pub replugged_at_ns: u64,
    /// Host time of the first reply after the last replug (ns).
    pub first_reply_after_replug_ns: u64,
}

/// What to do with a processed frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Send it back after `delay_us` (0: at once).
    Reply {
        /// Hold-back time (us).
        delay_us: u64,
    },
    /// Nothing goes back.
    Drop,
}

/// The SubDevices.
#[derive(Debug, Clone)]
pub struct Bus {
    /// In bus order.
    pub escs: Vec<Esc>,
    /// Fault injection.
    pub faults: Faults,
    /// Counters.
    pub stats: BusStats,
    processed: u64,
}

struct Datagram {
    at: usize,
    len: usize,
}

fn parse(frame: &[u8]) -> Option<Vec<Datagram>> {
    if frame.len() < 16 || u16::from_be_bytes([frame[12], frame[13]]) != ETHERTYPE {
        return None;
    }
    let header = u16::from_le_bytes([frame[14], frame[15]]);
    if header >> 12 != 1 {
        return None;
    }
    let end = 16 + usize::from(header & 0x07FF);
    if end > frame.len() {
        return None;
    }
    let mut out = Vec::new();
    let mut at = 16;
    loop {
        if at + 12 > end {
            return None;
        }
        let lf = u16::from_le_bytes([frame[at + 6], frame[at + 7]]);
        let len = usize::from(lf & 0x07FF);
        if at + 12 + len > end {
            return None;
        }
        out.push(Datagram { at, len });
        at += 12 + len;
        if lf & 0x8000 == 0 {
            break;
        }
    }
    Some(out)
}

impl Bus {
    /// A bus of `specs` powered on at host time `now`.
    pub fn new(specs: &[DeviceSpec], now: u64) -> Self {
        let escs = specs
            .iter()
            .enumerate()
            .map(|(i, s)| Esc::new(s.clone(), now, 1_000_000 * (i as u64 + 1)))
            .collect();
        let mut b = Self {
            escs,
            faults: Faults::default(),
            stats: BusStats::default(),
            processed: 0,
        };
        b.relink();
        b
    }

    /// SubDevices reached by frames now.
    pub fn reach(&self) -> usize {
        self.faults
            .reach
            .unwrap_or(self.escs.len())
            .min(self.escs.len())
    }

    fn relink(&mut self) {
        let n = self.reach();
        for (i, e) in self.escs.iter_mut().enumerate() {
            e.set_downstream(i + 1 < n);
            e.return_delay_ns = 2 * HOP_NS * (n.saturating_sub(i + 1)) as u64;
        }
    }

    /// Cuts the cable after `k` SubDevices (0: at the main device) at host time `now`.
    pub fn unplug(&mut self, k: usize, now: u64) {
        self.faults.reach = Some(k);
        self.stats.unplugged_at_ns = now;
        self.relink();
    }

    /// Reconnects every SubDevice at host time `now`.
    pub fn replug(&mut self, now: u64) {
        self.faults.reach = None;
        self.stats.replugged_at_ns = now;
        self.stats.first_reply_after_replug_ns = 0;
        self.relink();
    }

    /// Time passes (watchdogs).
    pub fn tick(&mut self, now: u64) {
        for e in &mut self.escs {
            e.tick(now);
        }
    }

    /// One frame arrived at host time `now`: it is processed in place (the reply), and the
    /// verdict says whether and when it goes back.
    pub fn process(&mut self, frame: &mut [u8], now: u64) -> Verdict {
        let Some(datagrams) = parse(frame) else {
            self.stats.malformed += 1;
            return Verdict::Drop;
        };
        self.stats.frames += 1;
        let n = self.reach();
        if n == 0 {
            self.stats.unplugged += 1;
            return Verdict::Drop;
        }
        if self.faults.drop_next > 0 {
            self.faults.drop_next -= 1;
            self.stats.dropped += 1;
            return Verdict::Drop;
        }
        for (i, esc) in self.escs[..n].iter_mut().enumerate() {
            let t = now + HOP_NS * i as u64;
            for d in &datagrams {
                process_datagram(esc, frame, d, t);
            }
        }
        if self.faults.wkc_next > 0 {
            self.faults.wkc_next -= 1;
            self.stats.wkc_corrupted += 1;
            for d in &datagrams {
                if matches!(frame[d.at], 10..=12) {
                    let w = d.at + 10 + d.len;
                    let wkc = u16::from_le_bytes([frame[w], frame[w + 1]]).wrapping_sub(1);
                    frame[w..w + 2].copy_from_slice(&wkc.to_le_bytes());
                }
            }
        }
        frame[6] |= 0x02; // locally administered: the first SubDevice's mark
        self.processed += 1;
        self.stats.replies += 1;
        if self.stats.replugged_at_ns != 0 && self.stats.first_reply_after_replug_ns == 0 {
            self.stats.first_reply_after_replug_ns = now;
        }
        let mut delay_us = 0;
        if self.faults.delay_once {
            self.faults.delay_once = false;
            delay_us = self.faults.delay_us;
        } else if self.faults.delay_every > 0
            && self.processed.is_multiple_of(self.faults.delay_every)
        {
            delay_us = self.faults.delay_us;
        }
        if delay_us > 0 {
            self.stats.delayed += 1;
        }
        Verdict::Reply { delay_us }
    }
}

fn process_datagram(esc: &mut Esc, frame: &mut [u8], d: &Datagram, t: u64) {
    let cmd = frame[d.at];
    let adp = u16::from_le_bytes([frame[d.at + 2], frame[d.at + 3]]);
    let ado = u16::from_le_bytes([frame[d.at + 4], frame[d.at + 5]]);
    let data = d.at + 10..d.at + 10 + d.len;
    let w = d.at + 10 + d.len;
    let mut wkc = 0u16;
    let addressed = match cmd {
        1..=3 | 13 => adp == 0,
        4..=6 | 14 => adp == esc.station(),
        7..=9 => true,
        _ => false,
    };
    match cmd {
        1 | 4 | 7 if addressed => {
            let mut buf = vec![0u8; d.len];
            esc.read(ado, &mut buf, t);
            if cmd == 7 {
                for (f, b) in frame[data].iter_mut().zip(&buf) {
                    *f |= b;
                }
            } else {
                frame[data].copy_from_slice(&buf);
            }
            wkc = 1;
        }
        2 | 5 | 8 if addressed => {
            let buf = frame[data].to_vec();
            esc.write(ado, &buf, t);
            wkc = 1;
        }
        3 | 6 | 9 if addressed => {
            let written = frame[data.clone()].to_vec();
            let mut buf = vec![0u8; d.len];
            esc.read(ado, &mut buf, t);
            if cmd == 9 {
                for (f, b) in frame[data].iter_mut().zip(&buf) {
                    *f |= b;
                }
            } else {
                frame[data].copy_from_slice(&buf);
            }
            esc.write(ado, &written, t);
            wkc = 3;
        }
        10..=12 => {
            let logical = u32::from_le_bytes([
                frame[d.at + 2],
                frame[d.at + 3],
                frame[d.at + 4],
                frame[d.at + 5],
            ]);
            wkc = esc.logical(cmd, logical, &mut frame[data], t);
        }
        13 | 14 => {
            if addressed {
                let mut buf = vec![0u8; d.len];
                esc.read(ado, &mut buf, t);
                frame[data].copy_from_slice(&buf);
            } else {
                let buf = frame[data].to_vec();
                esc.write(ado, &buf, t);
            }
            wkc = 1;
        }
        _ => {}
    }
    if matches!(cmd, 1..=3 | 7..=9 | 13) {
        let adp = adp.wrapping_add(1);
        frame[d.at + 2..d.at + 4].copy_from_slice(&adp.to_le_bytes());
    }
    let old = u16::from_le_bytes([frame[w], frame[w + 1]]);
    frame[w..w + 2].copy_from_slice(&old.wrapping_add(wkc).to_le_bytes());
}

/// Builds an EtherCAT frame with the given datagrams `(cmd, address, data)` (for tests and
/// tools): broadcast destination, source 10:10:10:10:10:10.
pub fn build_frame(datagrams: &[(u8, u32, Vec<u8>)]) -> Vec<u8> {
    let mut f = vec![0xFFu8; 6];
    f.extend_from_slice(&[0x10; 6]);
    f.extend_from_slice(&ETHERTYPE.to_be_bytes());
    let len: usize = datagrams.iter().map(|d| 12 + d.2.len()).sum();
    f.extend_from_slice(&((len as u16) | 0x1000).to_le_bytes());
    for (i, (cmd, addr, data)) in datagrams.iter().enumerate() {
        f.push(*cmd);
        f.push(i as u8);
        f.extend_from_slice(&addr.to_le_bytes());
        let more = if i + 1 < datagrams.len() { 0x8000 } else { 0 };
        f.extend_from_slice(&((data.len() as u16) | more).to_le_bytes());
        f.extend_from_slice(&[0, 0]);
        f.extend_from_slice(data);
        f.extend_from_slice(&[0, 0]);
    }
    f
}

/// The data and working counter of datagram `i` of a frame built by [`build_frame`].
pub fn datagram(frame: &[u8], i: usize) -> (Vec<u8>, u16, u32) {
    let d = &parse(frame).expect("frame")[i];
    let data = frame[d.at + 10..d.at + 10 + d.len].to_vec();
    let w = d.at + 10 + d.len;
    let addr = u32::from_le_bytes([
        frame[d.at + 2],
        frame[d.at + 3],
        frame[d.at + 4],
        frame[d.at + 5],
    ]);
    (data, u16::from_le_bytes([frame[w], frame[w + 1]]), addr)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bus() -> Bus {
        Bus::new(
            &[
                DeviceSpec::coupler("ek"),
                DeviceSpec::drive("d1"),
                DeviceSpec::drive("d2"),
            ],
            0,
        )
    }

    #[test]
    fn broadcast_read_counts_every_subdevice_and_the_reply_is_marked() {
        let mut b = bus();
        let mut f = build_frame(&[(7, 0, vec![0])]); // BRD 0x0000 (type)
        assert_eq!(b.process(&mut f, 0), Verdict::Reply { delay_us: 0 });
        let (data, wkc, addr) = datagram(&f, 0);
        assert_eq!((data[0], wkc), (0x11, 3));
        assert_eq!(addr & 0xFFFF, 3, "each SubDevice incremented the position");
        assert_eq!(f[6], 0x12, "locally administered bit");
    }

    #[test]
    fn position_and_station_addressing() {
        let mut b = bus();
        // APWR station address 0x1001 to position 1 (ADP = -1), then FPRD it back
        let mut f = build_frame(&[(
            2,
            (0x0010u32 << 16) | 0xFFFF,
            0x1001u16.to_le_bytes().to_vec(),
        )]);
        b.process(&mut f, 0);
        assert_eq!(datagram(&f, 0).1, 1);
        assert_eq!(b.escs[1].station(), 0x1001);
        let mut f = build_frame(&[
            (4, (0x0010u32 << 16) | 0x1001, vec![0, 0]),
            (4, (0x0010 << 16) | 0x2222, vec![0, 0]),
        ]);
        b.process(&mut f, 0);
        assert_eq!(
            datagram(&f, 0),
            (vec![0x01, 0x10], 1, (0x0010 << 16) | 0x1001)
        );
        assert_eq!(datagram(&f, 1).1, 0, "nobody has 0x2222");
    }

    #[test]
    fn faults_drop_delay_corrupt_and_unplug() {
        let mut b = bus();
        b.faults.drop_next = 1;
        let mut f = build_frame(&[(7, 0, vec![0])]);
        assert_eq!(b.process(&mut f, 0), Verdict::Drop);
        b.faults.delay_us = 3000;
        b.faults.delay_every = 2;
        let mut v = vec![];
        for _ in 0..4 {
            let mut f = build_frame(&[(7, 0, vec![0])]);
            v.push(b.process(&mut f, 0));
        }
        assert_eq!(
            v.iter()
                .filter(|x| **x == Verdict::Reply { delay_us: 3000 })
                .count(),
            2
        );
        b.faults.delay_every = 0;
        b.faults.wkc_next = 1;
        let mut f = build_frame(&[(12, 0, vec![0; 4])]);
        b.process(&mut f, 0);
        assert_eq!(
            datagram(&f, 0).1,
            0xFFFF,
            "0 - 1: nothing mapped, corrupted"
        );
        b.unplug(1, 5);
        let mut f = build_frame(&[(7, 0, vec![0])]);
        b.process(&mut f, 10);
        assert_eq!(datagram(&f, 0).1, 1, "only the coupler");
        b.unplug(0, 20);
        let mut f = build_frame(&[(7, 0, vec![0])]);
        assert_eq!(b.process(&mut f, 30), Verdict::Drop);
        b.replug(40);
        let mut f = build_frame(&[(7, 0, vec![0])]);
        b.process(&mut f, 50);
        assert_eq!(datagram(&f, 0).1, 3);
        assert_eq!(b.stats.first_reply_after_replug_ns, 50);
    }

    #[test]
    fn frmw_distributes_the_reference_time() {
        let mut b = bus();
        for (i, e) in b.escs.iter_mut().enumerate() {
            e.write(0x0010, &(0x1000u16 + i as u16).to_le_bytes(), 0);
        }
        // the coupler (first, DC) is the reference: the drives take its time
        let t = 1_000_000_000;
        let before = b.escs[2].clock.system(t);
        let reference = b.escs[0].clock.system(t);
        assert_ne!(before, reference);
        for _ in 0..30 {
            let mut f = build_frame(&[(14, (0x0910u32 << 16) | 0x1000, vec![0; 8])]);
            b.process(&mut f, t);
        }
        let d = b.escs[2].clock.system(t + 2 * HOP_NS) as i64 - b.escs[0].clock.system(t) as i64;
        assert!(d.abs() < 5, "{d}");
    }
}
