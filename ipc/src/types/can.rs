//! [`CanFrame`]: one CAN or CAN FD frame (the sim CAN bus, recordings).

use super::*;
use crate::contract::contract;
use iceoryx2::prelude::ZeroCopySend;

contract! {
    /// One CAN or CAN FD frame, as on the sim CAN bus and in recordings.
    pub struct CanFrame as "touchplan.CanFrame.v1" {
        /// `t_produced_ns` is the reception (or, from the sim, transmission) time.
        pub header: Header,
        /// Identifier (11 or 29 bit, see `flags`).
        pub id: u32,
        /// [`CanFrame::EXTENDED`], [`CanFrame::RTR`], [`CanFrame::ERROR`], [`CanFrame::FD`].
        #[json(flags = crate::names::CAN_FRAME_FLAGS)]
        pub flags: u8,
        /// Number of valid bytes in `data` (0..=8, or up to 64 with `FD`).
        pub len: u8,
        /// Explicit padding, zero.
        #[json(skip)]
        pub pad: [u8; 2],
        /// Payload; bytes past `len` are zero.
        #[json(count = len)]
        pub data: [u8; CAN_MAX_DATA],
    }
}

impl CanFrame {
    /// 29-bit identifier.
    pub const EXTENDED: u8 = 1;
    /// Remote transmission request.
    pub const RTR: u8 = 2;
    /// Error frame.
    pub const ERROR: u8 = 4;
    /// CAN FD frame.
    pub const FD: u8 = 8;

    /// The valid bytes of the payload (`len` clamped to the capacity).
    pub fn payload(&self) -> &[u8] {
        &self.data[..usize::from(self.len).min(CAN_MAX_DATA)]
    }
}
