//! # touchplan-ecat-emu: an EtherCAT SubDevice emulator (a test tool)
//!
//! One job: be the SubDevices on the other end of an Ethernet cable, so the ethercat stage's
//! real MainDevice can be tested end to end without hardware. Written from the EtherCAT
//! specification (ETG.1000.4 data link layer, ETG.1000.6 application layer and CoE, ETG.2010
//! SII, CiA 402 for the drive profile); it shares no code with the stage.
//!
//! - [`regs`]: the ESC register map;
//! - [`sii`]: the SII EEPROM image (identity, mailbox and SyncManager defaults, PDOs);
//! - [`od`], [`coe`]: a drive's object dictionary and its SDO server (expedited, normal,
//!   segmented, aborts);
//! - [`pdo`], [`axis`], [`app`]: PDO mapping, the CiA 402 axis model (csp/csv/cst), the
//!   application behind the process data;
//! - [`dc`]: the distributed clock (system time, offset, delay, drift compensation, SYNC0);
//! - [`esc`]: one ESC (registers, SyncManagers, FMMUs, AL state machine and status codes,
//!   SII interface, mailbox, SM watchdog);
//! - [`bus`]: a line of ESCs processing frames (every command type, working counters), and
//!   fault injection (drop, hold back, wrong working counter, unplug/replug);
//! - [`device`]: what a SubDevice is (drive with N axes and fixed or configurable PDOs,
//!   coupler, I/O terminal; identity);
//! - [`net`], [`netns`], [`runner`], [`thread`]: the raw socket, the namespace/veth guard for
//!   tests, the loop with its control commands, the emulator on a thread inside a namespace.

pub mod app;
pub mod axis;
pub mod bus;
pub mod coe;
pub mod dc;
pub mod device;
pub mod esc;
pub mod net;
pub mod netns;
pub mod od;
pub mod pdo;
pub mod regs;
pub mod runner;
pub mod sii;
pub mod thread;
