//! The ESC register map the emulator implements (ETG.1000.4 "Data Link Layer", chapter on the
//! ESC memory; register offsets as in every EtherCAT Slave Controller's datasheet).
//!
//! Registers are little endian. Process data RAM starts at [`PROCESS_RAM`].

/// Type of the ESC (u8, read only).
pub const TYPE: u16 = 0x0000;
/// Revision (u8).
pub const REVISION: u16 = 0x0001;
/// Build (u16).
pub const BUILD: u16 = 0x0002;
/// Number of FMMUs supported (u8).
pub const FMMUS_SUPPORTED: u16 = 0x0004;
/// Number of SyncManagers supported (u8).
pub const SMS_SUPPORTED: u16 = 0x0005;
/// Process RAM size in KiB (u8).
pub const RAM_SIZE: u16 = 0x0006;
/// Port descriptor (u8).
pub const PORT_DESCRIPTOR: u16 = 0x0007;
/// ESC features supported (u16): bit 2 distributed clocks, bit 3 64-bit DC.
pub const FEATURES: u16 = 0x0008;
/// Feature bit: distributed clocks.
pub const FEATURE_DC: u16 = 1 << 2;
/// Feature bit: 64-bit system time.
pub const FEATURE_DC64: u16 = 1 << 3;
/// Configured station address (u16).
pub const STATION_ADDRESS: u16 = 0x0010;
/// Configured station alias (u16, loaded from SII word 4).
pub const STATION_ALIAS: u16 = 0x0012;
/// DL control (u32).
pub const DL_CONTROL: u16 = 0x0100;
/// DL status (u16).
pub const DL_STATUS: u16 = 0x0110;
/// AL control (u16): requested state (bits 0..3), error acknowledge (bit 4).
pub const AL_CONTROL: u16 = 0x0120;
/// AL status (u16): current state (bits 0..3), error indication (bit 4).
pub const AL_STATUS: u16 = 0x0130;
/// AL status code (u16).
pub const AL_STATUS_CODE: u16 = 0x0134;
/// PDI control (u8).
pub const PDI_CONTROL: u16 = 0x0140;
/// Watchdog divider (u16), in units of 40 ns, minus 2.
pub const WATCHDOG_DIVIDER: u16 = 0x0400;
/// Watchdog time PDI (u16).
pub const WATCHDOG_TIME_PDI: u16 = 0x0410;
/// Watchdog time process data (u16), in divider units.
pub const WATCHDOG_TIME_PD: u16 = 0x0420;
/// Watchdog status process data (u16): bit 0 = 1 while not expired.
pub const WATCHDOG_STATUS_PD: u16 = 0x0440;
/// Watchdog counter process data (u8): expirations.
pub const WATCHDOG_COUNTER_PD: u16 = 0x0442;
/// SII EEPROM configuration (u8).
pub const SII_CONFIG: u16 = 0x0500;
/// SII EEPROM PDI access state (u8).
pub const SII_PDI_ACCESS: u16 = 0x0501;
/// SII EEPROM control/status (u16).
pub const SII_CONTROL: u16 = 0x0502;
/// SII EEPROM address, in words (u32).
pub const SII_ADDRESS: u16 = 0x0504;
/// SII EEPROM data (8 bytes read, 2 bytes written).
pub const SII_DATA: u16 = 0x0508;
/// First FMMU (16 bytes each).
pub const FMMU_BASE: u16 = 0x0600;
/// First SyncManager (8 bytes each).
pub const SM_BASE: u16 = 0x0800;
/// DC receive time port 0 (u32; a write latches the receive times of all ports).
pub const DC_RECEIVE_TIME_PORT0: u16 = 0x0900;
/// DC receive time port 1 (u32).
pub const DC_RECEIVE_TIME_PORT1: u16 = 0x0904;
/// DC system time (u64; read: the local system time, write: the reference's time for drift
/// compensation).
pub const DC_SYSTEM_TIME: u16 = 0x0910;
/// DC local time of the beginning of a frame at the ECAT processing unit (u64).
pub const DC_RECEIVE_TIME_EPU: u16 = 0x0918;
/// DC system time offset (u64).
pub const DC_SYSTEM_TIME_OFFSET: u16 = 0x0920;
/// DC system time transmission delay (u32).
pub const DC_SYSTEM_TIME_DELAY: u16 = 0x0928;
/// DC system time difference (u32, sign-magnitude: bit 31 set when the local copy is smaller).
pub const DC_SYSTEM_TIME_DIFF: u16 = 0x092C;
/// DC cyclic unit control (u8).
pub const DC_CYCLIC_UNIT_CONTROL: u16 = 0x0980;
/// DC activation (u8): bit 0 cyclic operation, bit 1 SYNC0, bit 2 SYNC1.
pub const DC_ACTIVATION: u16 = 0x0981;
/// DC SYNC0 status (u8).
pub const DC_SYNC0_STATUS: u16 = 0x098E;
/// DC start time of cyclic operation (u64, system time); reads the next SYNC0 pulse.
pub const DC_START_TIME: u16 = 0x0990;
/// DC SYNC0 cycle time (u32, ns).
pub const DC_SYNC0_CYCLE: u16 = 0x09A0;
/// DC SYNC1 cycle time (u32, ns).
pub const DC_SYNC1_CYCLE: u16 = 0x09A4;
/// Start of the process data RAM.
pub const PROCESS_RAM: u16 = 0x1000;
/// Size of the emulated memory (registers and 4 KiB of process RAM).
pub const MEMORY_SIZE: usize = 0x2000;

/// DC activation bit: cyclic operation enabled.
pub const DC_CYCLIC_ENABLE: u8 = 1 << 0;
/// DC activation bit: SYNC0 generation.
pub const DC_SYNC0_ENABLE: u8 = 1 << 1;

/// Address of FMMU `i`.
pub const fn fmmu(i: usize) -> u16 {
    FMMU_BASE + 16 * i as u16
}

/// Address of SyncManager `i`.
pub const fn sm(i: usize) -> u16 {
    SM_BASE + 8 * i as u16
}

/// AL states (AL control / AL status bits 0..3).
pub mod al {
    /// INIT.
    pub const INIT: u8 = 1;
    /// PRE-OPERATIONAL.
    pub const PRE_OP: u8 = 2;
    /// BOOTSTRAP.
    pub const BOOT: u8 = 3;
    /// SAFE-OPERATIONAL.
    pub const SAFE_OP: u8 = 4;
    /// OPERATIONAL.
    pub const OP: u8 = 8;
    /// AL status bit: error indication; AL control bit: error acknowledge.
    pub const ERROR: u16 = 1 << 4;
}

/// AL status codes (ETG.1000.6, table "AL Status Codes").
pub mod al_code {
    /// No error.
    pub const NONE: u16 = 0x0000;
    /// Invalid requested state change.
    pub const INVALID_STATE_CHANGE: u16 = 0x0011;
    /// Unknown requested state.
    pub const UNKNOWN_STATE: u16 = 0x0012;
    /// Bootstrap not supported.
    pub const BOOTSTRAP_NOT_SUPPORTED: u16 = 0x0013;
    /// Invalid mailbox configuration (PRE-OP).
    pub const INVALID_MAILBOX_CONFIG: u16 = 0x0016;
    /// Invalid sync manager configuration.
    pub const INVALID_SM_CONFIG: u16 = 0x0017;
    /// Sync manager watchdog.
    pub const SM_WATCHDOG: u16 = 0x001B;
    /// Invalid output configuration.
    pub const INVALID_OUTPUT_CONFIG: u16 = 0x001D;
    /// Invalid input configuration.
    pub const INVALID_INPUT_CONFIG: u16 = 0x001E;
    /// Invalid DC SYNC configuration.
    pub const INVALID_DC_SYNC_CONFIG: u16 = 0x0030;
    /// Invalid sync cycle time.
    pub const INVALID_SYNC_CYCLE_TIME: u16 = 0x0035;
}
