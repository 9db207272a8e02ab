//! [`RawFrame`]: the crate's own plain CAN frame, independent of any bus backend.
//!
//! Every [`CanSource`](crate::source::CanSource) hands out `RawFrame`s and the
//! [`Decoder`](crate::wire::Decoder) takes them, so the decoding code is the same for
//! SocketCAN, a replayed `candump -L` log and the simulator's bus.

use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdFrame, CanFrame, CanRemoteFrame, EmbeddedFrame, Frame,
};

/// Largest payload of any frame (CAN FD); classic frames use at most 8 bytes.
pub const MAX_DATA_LEN: usize = 64;

/// A CAN frame as plain data: fixed size, `Copy`, no heap.
///
/// `data` is 64 bytes so that CAN FD frames fit; `len` says how many bytes are valid
/// (for a remote frame it is the requested DLC and `data` is all zero).
///
/// ```
/// use touchplan_tactile::RawFrame;
/// let f = RawFrame::data_frame(0x310, &[1, 2, 3]);
/// assert_eq!(f.payload(), &[1, 2, 3]);
/// assert!(!f.extended && !f.remote && !f.error && !f.fd);
/// ```
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct RawFrame {
    /// The identifier without flag bits: 11 bits (standard) or 29 bits (extended).
    pub id: u32,
    /// 29-bit identifier (IDE bit set).
    pub extended: bool,
    /// Number of valid bytes in `data` (0..=8 classic, 0..=64 FD).
    pub len: u8,
    /// Payload; bytes from `len` on are zero.
    pub data: [u8; MAX_DATA_LEN],
    /// Remote transmission request (RTR) frame.
    pub remote: bool,
    /// Error frame as reported by the controller (SocketCAN `CAN_ERR_FLAG`).
    pub error: bool,
    /// CAN FD frame.
    pub fd: bool,
}

impl RawFrame {
    /// A classic data frame with a standard or extended id (`extended` = id > 0x7FF).
    ///
    /// Bytes beyond [`MAX_DATA_LEN`] are cut off.
    pub fn data_frame(id: u32, payload: &[u8]) -> Self {
        let mut data = [0u8; MAX_DATA_LEN];
        let n = payload.len().min(MAX_DATA_LEN);
        data[..n].copy_from_slice(&payload[..n]);
        Self {
            id,
            extended: id > 0x7FF,
            len: n as u8,
            data,
            remote: false,
            error: false,
            fd: false,
        }
    }

    /// A remote (RTR) frame requesting `dlc` bytes.
    pub fn remote_frame(id: u32, dlc: u8) -> Self {
        Self {
            remote: true,
            len: dlc,
            ..Self::data_frame(id, &[])
        }
    }

    /// The valid bytes of the payload (`len` clamped to the buffer).
    pub fn payload(&self) -> &[u8] {
        &self.data[..usize::from(self.len).min(MAX_DATA_LEN)]
    }

    /// Converts a frame read from SocketCAN or parsed from a candump log.
    ///
    /// For FD frames the length is taken from `data().len()`: `len()` of socketcan 4.0
    /// returns the DLC code, which differs from the byte count above 8 bytes.
    pub fn from_socketcan(frame: &CanAnyFrame) -> Self {
        let payload = frame.data();
        let mut f = Self::data_frame(frame.raw_id(), payload);
        f.extended = frame.is_extended();
        match frame {
            CanAnyFrame::Normal(_) => {}
            CanAnyFrame::Remote(r) => {
                f.remote = true;
                f.len = r.dlc().min(MAX_DATA_LEN) as u8;
            }
            CanAnyFrame::Error(_) => f.error = true,
            CanAnyFrame::Fd(_) => f.fd = true,
        }
        f
    }

    /// Converts a frame read from a classic [`socketcan::CanSocket`].
    pub fn from_can_frame(frame: &CanFrame) -> Self {
        Self::from_socketcan(&CanAnyFrame::from(*frame))
    }

    /// Converts to a socketcan frame, e.g. to write a candump log.
    ///
    /// Returns `None` for frames socketcan cannot represent (id out of range, a classic
    /// frame longer than 8 bytes, an error frame whose id is not a valid error class).
    pub fn to_socketcan(&self) -> Option<CanAnyFrame> {
        if self.error {
            return socketcan::CanErrorFrame::new_error(self.id, self.payload())
                .ok()
                .map(CanAnyFrame::Error);
        }
        let id: socketcan::Id = if self.extended {
            socketcan::ExtendedId::new(self.id)?.into()
        } else {
            socketcan::StandardId::new(u16::try_from(self.id).ok()?)?.into()
        };
        if self.remote {
            return CanRemoteFrame::new_remote(id, usize::from(self.len)).map(CanAnyFrame::Remote);
        }
        if self.fd {
            return CanFdFrame::new(id, self.payload()).map(CanAnyFrame::Fd);
        }
        CanDataFrame::new(id, self.payload()).map(CanAnyFrame::Normal)
    }
}

impl core::fmt::Debug for RawFrame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("RawFrame")
            .field("id", &format_args!("{:#x}", self.id))
            .field("extended", &self.extended)
            .field("len", &self.len)
            .field("data", &self.payload())
            .field("remote", &self.remote)
            .field("error", &self.error)
            .field("fd", &self.fd)
            .finish()
    }
}

/// Formats one frame as a `candump -L` line (`(sec.usec) device frame`), e.g. to write a
/// log that [`CandumpReplay`](crate::source::CandumpReplay) replays. Not for the hot path
/// (it allocates the returned string).
///
/// Returns `None` if socketcan cannot represent the frame (see [`RawFrame::to_socketcan`]).
pub fn candump_line(t_us: u64, device: &str, frame: &RawFrame) -> Option<String> {
    let record = socketcan::dump::CanDumpRecord {
        t_us,
        device: device.to_owned(),
        frame: frame.to_socketcan()?,
        direction: None,
    };
    Some(record.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn socketcan_round_trip_keeps_every_kind() {
        let mut fd = RawFrame::data_frame(0x123, &[7u8; 12]);
        fd.fd = true;
        let mut err = RawFrame::data_frame(0x004, &[0, 4, 0, 0, 0, 0, 0, 0]);
        err.error = true;
        err.extended = false;
        let frames = [
            RawFrame::data_frame(0x310, &[1, 2, 3, 4, 5, 6, 7, 8]),
            RawFrame::data_frame(0x1234_5678, &[9]),
            RawFrame::remote_frame(0x311, 8),
            fd,
        ];
        for f in frames {
            let back = RawFrame::from_socketcan(&f.to_socketcan().expect("representable"));
            assert_eq!(back, f);
        }
        let back = RawFrame::from_socketcan(&err.to_socketcan().expect("representable"));
        assert!(back.error);
        assert_eq!(back.payload(), err.payload());
    }

    #[test]
    fn candump_line_is_parsed_back_by_socketcan() {
        let f = RawFrame::data_frame(0x310, &[0xde, 0xad, 0xbe, 0xef, 0, 1, 2, 3]);
        let line = candump_line(1_500_000, "can0", &f).expect("representable");
        assert_eq!(line, "(1.500000) can0 310#DEADBEEF00010203");
        let mut rdr = socketcan::dump::Reader::from_reader(line.as_bytes());
        let rec = rdr.next_record().expect("parse").expect("one record");
        assert_eq!(rec.t_us, 1_500_000);
        assert_eq!(RawFrame::from_socketcan(&rec.frame), f);
    }
}
