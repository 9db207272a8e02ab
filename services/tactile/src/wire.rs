//! The module's CAN wire format (touchplan's own), its [`encode`](WireFormat::encode)r and
//! the checking [`Decoder`].
//!
//! # Frames
//!
//! Classic CAN 2.0A (11-bit identifier), data frames of exactly 8 bytes. One *reading* of the
//! module (the 8 sensors sampled together by the microcontroller, paper Sec. III-D: two AD
//! converters with four sensors each) travels as **two frames**, one per AD converter:
//!
//! | frame | identifier (default) | sensors |
//! |-------|----------------------|---------|
//! | A     | `ids[0]` (`0x310`)   | 0, 1, 2, 3 (ADC 0) |
//! | B     | `ids[1]` (`0x311`)   | 4, 5, 6, 7 (ADC 1) |
//!
//! The identifiers come from the module configuration (`[can] ids` in
//! `config/tactile/link4.toml`). Frame A is sent first, but the decoder accepts either order.
//!
//! # Payload (both frames)
//!
//! The four 12-bit ADC counts `c0..c3` (the frame's sensors in ascending order) are packed
//! little-endian into a 48-bit word `w = c0 | c1 << 12 | c2 << 24 | c3 << 36`, bytes 0..=5 are
//! `w`'s bytes, least significant first:
//!
//! | byte | bits 7..4          | bits 3..0          |
//! |------|--------------------|--------------------|
//! | 0    | c0 bits 7..4       | c0 bits 3..0       |
//! | 1    | c1 bits 3..0       | c0 bits 11..8      |
//! | 2    | c1 bits 11..8      | c1 bits 7..4       |
//! | 3    | c2 bits 7..4       | c2 bits 3..0       |
//! | 4    | c3 bits 3..0       | c2 bits 11..8      |
//! | 5    | c3 bits 11..8      | c3 bits 7..4       |
//! | 6    | rolling counter, 8 bits (same value in A and B of one reading; +1 per reading, wraps 255 -> 0) ||
//! | 7    | CRC-8 (see below)  ||
//!
//! # Checksum
//!
//! CRC-8 SAE J1850: polynomial `0x1D`, initial value `0xFF`, no reflection, final XOR `0xFF`
//! (check value over ASCII `"123456789"`: `0x4B`). It is computed over 9 bytes: the 11-bit
//! identifier as two bytes big-endian (`id >> 8`, `id & 0xFF`) followed by payload bytes
//! 0..=6. Including the identifier catches a frame whose identifier was corrupted into the
//! other half's. At this length (72 bits + 8) the polynomial has Hamming distance 3: every
//! 1- and 2-bit error and every burst of up to 8 bits is detected, other errors with
//! probability 255/256 (CAN's own 15-bit CRC sits below this one on the bus).
//!
//! # Checks
//!
//! The [`Decoder`] takes frames one at a time; every frame either becomes half of a
//! [`Reading`] or is counted in [`DecodeStats`] under exactly one kind and dropped, checked in
//! this order: error frame, remote (RTR) frame, CAN FD frame, extended identifier, unknown
//! identifier, wrong length, checksum mismatch, repeated counter. Besides drops it counts two
//! events: an *incomplete* reading (one half arrived, then a frame of a different counter:
//! the other half was lost; the lone half is discarded) and a *counter gap* (a new reading's
//! counter is not the previous reading's + 1: whole readings were lost; `lost_readings`
//! adds how many). A repeated counter is a frame of the reading that was just completed, or
//! the same half twice. Any other counter is accepted (after a gap), so a module that
//! restarts its counter is followed at once. A bad frame never becomes a force.

use crate::frame::RawFrame;

/// Number of sensors in one reading.
pub const SENSORS: usize = 8;
/// Sensors per frame (per AD converter).
pub const SENSORS_PER_FRAME: usize = 4;
/// Payload length of every frame.
pub const FRAME_LEN: u8 = 8;
/// Largest count the 12-bit fields can carry.
pub const MAX_COUNT: u16 = 0x0FFF;

/// One complete reading of the module: the 8 raw ADC counts and the rolling counter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Reading {
    /// ADC counts, sensor 0..=7 (12 bits each).
    pub counts: [u16; SENSORS],
    /// Rolling counter of the reading.
    pub counter: u8,
}

/// Why a frame was dropped (each kind has its own counter in [`DecodeStats`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// An error frame from the CAN controller.
    #[error("error frame")]
    ErrorFrame,
    /// A remote transmission request.
    #[error("remote (RTR) frame")]
    Remote,
    /// A CAN FD frame (the module speaks classic CAN).
    #[error("CAN FD frame")]
    Fd,
    /// A 29-bit identifier (the module uses 11-bit identifiers).
    #[error("extended identifier {0:#x}")]
    Extended(u32),
    /// Not one of the module's two identifiers.
    #[error("unknown identifier {0:#x}")]
    UnknownId(u32),
    /// One of the module's identifiers with a length other than 8.
    #[error("wrong length {0} (expected 8)")]
    WrongLength(u8),
    /// The CRC-8 in byte 7 does not match.
    #[error("checksum mismatch: frame says {found:#04x}, computed {computed:#04x}")]
    Checksum {
        /// Byte 7 of the frame.
        found: u8,
        /// CRC computed over identifier and bytes 0..=6.
        computed: u8,
    },
    /// The counter of a reading already complete, or a half already received.
    #[error("repeated counter {0}")]
    Repeated(u8),
}

/// Counters of the decoder, one per kind of bad frame or event.
///
/// Invariant: `frames == 2 * readings + dropped() + incomplete + pending`, where `pending`
/// (0 or 1) is a half waiting for its partner.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct DecodeStats {
    /// Every frame pushed.
    pub frames: u64,
    /// Complete readings produced.
    pub readings: u64,
    /// Dropped: one of our identifiers with length != 8.
    pub wrong_length: u64,
    /// Dropped: identifier not ours.
    pub unknown_id: u64,
    /// Dropped: CRC mismatch.
    pub checksum: u64,
    /// Dropped: repeated counter (duplicate half, or a half of the reading just completed).
    pub repeated: u64,
    /// Dropped: extended (29-bit) identifier.
    pub extended: u64,
    /// Dropped: remote (RTR) frame.
    pub remote: u64,
    /// Dropped: error frame.
    pub error_frame: u64,
    /// Dropped: CAN FD frame.
    pub fd: u64,
    /// Event: a reading with only one of its two frames (its half is discarded).
    pub incomplete: u64,
    /// Event: a counter jump between consecutive readings (whole readings lost).
    pub counter_gap: u64,
    /// Readings lost in all counter gaps together.
    pub lost_readings: u64,
}

impl DecodeStats {
    /// Frames dropped by a check (sum of the per-kind drop counters; `incomplete` not included).
    pub fn dropped(&self) -> u64 {
        self.wrong_length
            + self.unknown_id
            + self.checksum
            + self.repeated
            + self.extended
            + self.remote
            + self.error_frame
            + self.fd
    }
}

/// CRC-8 SAE J1850 lookup table (polynomial 0x1D), built at compile time.
const CRC8_TABLE: [u8; 256] = {
    let mut table = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = i as u8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x1D
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xorout 0xFF) of `bytes`.
///
/// ```
/// assert_eq!(touchplan_tactile::wire::crc8_j1850(b"123456789"), 0x4B);
/// ```
pub fn crc8_j1850(bytes: &[u8]) -> u8 {
    crc8_update(0xFF, bytes) ^ 0xFF
}

fn crc8_update(mut crc: u8, bytes: &[u8]) -> u8 {
    for &b in bytes {
        crc = CRC8_TABLE[usize::from(crc ^ b)];
    }
    crc
}

/// The frame checksum: CRC-8 SAE J1850 over the identifier (2 bytes big-endian) and bytes 0..=6.
pub fn frame_checksum(id: u32, data: &[u8; 8]) -> u8 {
    let id_bytes = [(id >> 8) as u8, id as u8];
    let crc = crc8_update(0xFF, &id_bytes);
    crc8_update(crc, &data[..7]) ^ 0xFF
}

/// Invalid wire-format parameters or values to encode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// An identifier does not fit 11 bits.
    #[error("identifier {0:#x} is not an 11-bit standard identifier (max 0x7ff)")]
    IdOutOfRange(u32),
    /// Both frames would have the same identifier.
    #[error("the two frame identifiers must differ (both {0:#x})")]
    SameIds(u32),
    /// A count does not fit 12 bits.
    #[error("sensor {sensor}: count {count} does not fit 12 bits (max 4095)")]
    CountOutOfRange {
        /// Sensor index 0..=7.
        sensor: usize,
        /// The offending count.
        count: u16,
    },
}

/// The two identifiers of the module's frames; encodes readings into frames.
///
/// ```
/// use touchplan_tactile::wire::{Decoder, WireFormat};
/// let wire = WireFormat::new([0x310, 0x311])?;
/// let frames = wire.encode(&[1, 2, 3, 4, 5, 6, 7, 4095], 42)?;
/// let mut dec = Decoder::new(wire);
/// assert_eq!(dec.push(&frames[0]), Ok(None));
/// let reading = dec.push(&frames[1])?.expect("both halves");
/// assert_eq!(reading.counts, [1, 2, 3, 4, 5, 6, 7, 4095]);
/// assert_eq!(reading.counter, 42);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WireFormat {
    ids: [u32; 2],
}

impl WireFormat {
    /// Frame A (sensors 0..=3) uses `ids[0]`, frame B (sensors 4..=7) `ids[1]`.
    pub fn new(ids: [u32; 2]) -> Result<Self, WireError> {
        for id in ids {
            if id > 0x7FF {
                return Err(WireError::IdOutOfRange(id));
            }
        }
        if ids[0] == ids[1] {
            return Err(WireError::SameIds(ids[0]));
        }
        Ok(Self { ids })
    }

    /// The two identifiers.
    pub fn ids(&self) -> [u32; 2] {
        self.ids
    }

    /// Encodes one reading into its two frames (frame A first).
    pub fn encode(&self, counts: &[u16; SENSORS], counter: u8) -> Result<[RawFrame; 2], WireError> {
        if let Some(sensor) = counts.iter().position(|&c| c > MAX_COUNT) {
            return Err(WireError::CountOutOfRange {
                sensor,
                count: counts[sensor],
            });
        }
        let half = |h: usize| {
            let c = &counts[h * SENSORS_PER_FRAME..(h + 1) * SENSORS_PER_FRAME];
            let w = u64::from(c[0])
                | u64::from(c[1]) << 12
                | u64::from(c[2]) << 24
                | u64::from(c[3]) << 36;
            let mut data = [0u8; 8];
            data[..6].copy_from_slice(&w.to_le_bytes()[..6]);
            data[6] = counter;
            data[7] = frame_checksum(self.ids[h], &data);
            RawFrame::data_frame(self.ids[h], &data)
        };
        Ok([half(0), half(1)])
    }

    /// [`encode`](Self::encode) of a [`Reading`] with its own counter.
    pub fn encode_reading(&self, reading: &Reading) -> Result<[RawFrame; 2], WireError> {
        self.encode(&reading.counts, reading.counter)
    }

    /// Checks one frame and unpacks it: `(half, counts, counter)`, half 0 = frame A.
    /// Does not look at counters across frames (that is the [`Decoder`]'s job).
    pub fn check(&self, frame: &RawFrame) -> Result<(usize, [u16; 4], u8), FrameError> {
        if frame.error {
            return Err(FrameError::ErrorFrame);
        }
        if frame.remote {
            return Err(FrameError::Remote);
        }
        if frame.fd {
            return Err(FrameError::Fd);
        }
        if frame.extended {
            return Err(FrameError::Extended(frame.id));
        }
        let half = if frame.id == self.ids[0] {
            0
        } else if frame.id == self.ids[1] {
            1
        } else {
            return Err(FrameError::UnknownId(frame.id));
        };
        if frame.len != FRAME_LEN {
            return Err(FrameError::WrongLength(frame.len));
        }
        let mut data = [0u8; 8];
        data.copy_from_slice(&frame.data[..8]);
        let computed = frame_checksum(frame.id, &data);
        if computed != data[7] {
            return Err(FrameError::Checksum {
                found: data[7],
                computed,
            });
        }
        let mut w = [0u8; 8];
        w[..6].copy_from_slice(&data[..6]);
        let w = u64::from_le_bytes(w);
        let m = u64::from(MAX_COUNT);
        let counts = [
            (w & m) as u16,
            (w >> 12 & m) as u16,
            (w >> 24 & m) as u16,
            (w >> 36 & m) as u16,
        ];
        Ok((half, counts, data[6]))
    }
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    counter: u8,
    /// Bit h set: half h received.
    halves: u8,
    counts: [u16; SENSORS],
}

/// Stateful decoder: frames in, complete [`Reading`]s out, every bad frame counted.
///
/// Allocation-free; `push` is O(1).
#[derive(Clone, Debug)]
pub struct Decoder {
    format: WireFormat,
    pending: Option<Pending>,
    /// Counter of the most recent reading started (complete or not).
    last: Option<u8>,
    stats: DecodeStats,
}

impl Decoder {
    /// A decoder for the given identifiers, with no history.
    pub fn new(format: WireFormat) -> Self {
        Self {
            format,
            pending: None,
            last: None,
            stats: DecodeStats::default(),
        }
    }

    /// The wire format (identifiers) decoded.
    pub fn format(&self) -> &WireFormat {
        &self.format
    }

    /// The counters so far.
    pub fn stats(&self) -> &DecodeStats {
        &self.stats
    }

    /// `true` if one half of a reading waits for the other.
    pub fn has_pending(&self) -> bool {
        self.pending.is_some()
    }

    /// Forgets the counter history and a pending half (e.g. after the source reconnected);
    /// keeps the statistics.
    pub fn reset(&mut self) {
        self.pending = None;
        self.last = None;
    }

    /// Takes one frame. Returns `Ok(Some(reading))` when this frame completed a reading,
    /// `Ok(None)` when it was accepted as a first half, `Err(kind)` when it was dropped
    /// (already counted in [`stats`](Self::stats)).
    pub fn push(&mut self, frame: &RawFrame) -> Result<Option<Reading>, FrameError> {
        self.stats.frames += 1;
        let (half, counts, counter) = match self.format.check(frame) {
            Ok(v) => v,
            Err(e) => {
                self.count_drop(&e);
                return Err(e);
            }
        };
        let bit = 1u8 << half;
        let base = half * SENSORS_PER_FRAME;

        if let Some(p) = self.pending.as_mut().filter(|p| p.counter == counter) {
            if p.halves & bit != 0 {
                self.stats.repeated += 1;
                return Err(FrameError::Repeated(counter));
            }
            p.counts[base..base + SENSORS_PER_FRAME].copy_from_slice(&counts);
            let reading = Reading {
                counts: p.counts,
                counter,
            };
            self.pending = None;
            self.stats.readings += 1;
            return Ok(Some(reading));
        }

        // Not the pending reading: either a repeat of the reading just completed, or a new one.
        if self.pending.is_none() && self.last == Some(counter) {
            self.stats.repeated += 1;
            return Err(FrameError::Repeated(counter));
        }
        if self.pending.take().is_some() {
            self.stats.incomplete += 1;
        }
        if let Some(last) = self.last {
            let step = counter.wrapping_sub(last);
            if step != 1 {
                self.stats.counter_gap += 1;
                self.stats.lost_readings += u64::from(step.wrapping_sub(1));
            }
        }
        self.last = Some(counter);
        let mut p = Pending {
            counter,
            halves: bit,
            counts: [0; SENSORS],
        };
        p.counts[base..base + SENSORS_PER_FRAME].copy_from_slice(&counts);
        self.pending = Some(p);
        Ok(None)
    }

    fn count_drop(&mut self, e: &FrameError) {
        let s = &mut self.stats;
        match e {
            FrameError::ErrorFrame => s.error_frame += 1,
            FrameError::Remote => s.remote += 1,
            FrameError::Fd => s.fd += 1,
            FrameError::Extended(_) => s.extended += 1,
            FrameError::UnknownId(_) => s.unknown_id += 1,
            FrameError::WrongLength(_) => s.wrong_length += 1,
            FrameError::Checksum { .. } => s.checksum += 1,
            FrameError::Repeated(_) => s.repeated += 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wire() -> WireFormat {
        WireFormat::new([0x310, 0x311]).expect("valid ids")
    }

    #[test]
    fn crc_check_value() {
        assert_eq!(crc8_j1850(b"123456789"), 0x4B);
        assert_eq!(crc8_j1850(&[]), 0x00);
    }

    #[test]
    fn packing_matches_the_byte_table() {
        let f = wire()
            .encode(&[0xABC, 0x123, 0x456, 0x789, 0, 0, 0, 0], 7)
            .expect("in range");
        let d = f[0].payload();
        assert_eq!(&d[..7], &[0xBC, 0x3A, 0x12, 0x56, 0x94, 0x78, 7]);
        let mut payload = [0u8; 8];
        payload.copy_from_slice(d);
        // CRC over id 0x310 as [0x03, 0x10] + bytes 0..=6.
        let mut crc_in = vec![0x03, 0x10];
        crc_in.extend_from_slice(&d[..7]);
        assert_eq!(d[7], crc8_j1850(&crc_in));
        assert_eq!(d[7], frame_checksum(0x310, &payload));
    }

    #[test]
    fn encode_rejects_counts_over_12_bits_and_bad_ids() {
        assert_eq!(
            wire().encode(&[0, 0, 4096, 0, 0, 0, 0, 0], 0),
            Err(WireError::CountOutOfRange {
                sensor: 2,
                count: 4096
            })
        );
        assert_eq!(
            WireFormat::new([0x800, 1]),
            Err(WireError::IdOutOfRange(0x800))
        );
        assert_eq!(WireFormat::new([5, 5]), Err(WireError::SameIds(5)));
    }

    #[test]
    fn halves_in_either_order() {
        let w = wire();
        let mut dec = Decoder::new(w);
        let counts = [4095, 0, 1, 2048, 3, 4, 5, 6];
        let f = w.encode(&counts, 200).expect("in range");
        assert_eq!(dec.push(&f[1]), Ok(None));
        assert_eq!(
            dec.push(&f[0]),
            Ok(Some(Reading {
                counts,
                counter: 200
            }))
        );
    }

    #[test]
    fn counter_wraps_without_gap() {
        let w = wire();
        let mut dec = Decoder::new(w);
        for c in 250u16..270 {
            let f = w.encode(&[c; 8], c as u8).expect("in range");
            assert_eq!(dec.push(&f[0]), Ok(None));
            assert!(dec.push(&f[1]).expect("good").is_some());
        }
        assert_eq!(dec.stats().counter_gap, 0);
        assert_eq!(dec.stats().readings, 20);
    }
}
