//! The error codes of the ethercat stage's heartbeat (`Heartbeat::error_code`), documented in
//! `docs/drives.md`:
//!
//! | code | meaning |
//! |---|---|
//! | 0 | none |
//! | `0x0000_0001..=0x0000_FFFF` | a drive faulted: its CiA 402 error code (0x603F) |
//! | [`BUS_LOST`] `0x0001_0001` | no good exchange for `bus_lost_ms`: the drives stopped on their own, their state is unknown |
//! | [`BUS_DOWN`] `0x0001_0002` | the bus is not up (start-up or re-initialisation in progress or failing) |
//! | [`TOPOLOGY`] `0x0001_0003` | the bus does not match the drive table (the log says how) |
//! | [`ENABLE_INHIBITED`] `0x0001_0004` | the bus is back after a loss; the drives are held disabled until power is commanded on |
//! | [`AL_BASE`] `0x0002_0000 + code` | a SubDevice refused a state or left OP with this AL status code (ETG.1000.6), e.g. `0x0002_001B` SyncManager watchdog |

/// No good exchange for `bus_lost_ms`.
pub const BUS_LOST: u32 = 0x0001_0001;
/// The bus is not up.
pub const BUS_DOWN: u32 = 0x0001_0002;
/// The bus does not match the drive table.
pub const TOPOLOGY: u32 = 0x0001_0003;
/// The drives are held disabled after a bus loss.
pub const ENABLE_INHIBITED: u32 = 0x0001_0004;
/// Plus an AL status code.
pub const AL_BASE: u32 = 0x0002_0000;
