//! Unit tests of one ESC: SII interface, AL state machine, FMMUs, watchdog, mailbox, DC checks.

use super::*;

fn drive() -> Esc {
    Esc::new(DeviceSpec::drive("d"), 1_000, 0)
}

fn write_sm(e: &mut Esc, i: usize, start: u16, len: u16, control: u8, enable: bool) {
    let mut b = [0u8; 8];
    b[0..2].copy_from_slice(&start.to_le_bytes());
    b[2..4].copy_from_slice(&len.to_le_bytes());
    b[4] = control;
    b[6] = u8::from(enable);
    e.write(regs::sm(i), &b, 0);
}

fn al_status(e: &mut Esc) -> (u16, u16) {
    let mut b = [0u8; 6];
    e.read(regs::AL_STATUS, &mut b, 0);
    (le16(&b, 0), le16(&b, 4))
}

#[test]
fn the_sii_interface_reads_the_identity() {
    let mut e = drive();
    // read command at word 8 (vendor id)
    let mut req = [0u8; 6];
    req[0..2].copy_from_slice(&0x0100u16.to_le_bytes());
    req[2..6].copy_from_slice(&8u32.to_le_bytes());
    e.write(regs::SII_CONTROL, &req, 0);
    let mut ctl = [0u8; 2];
    e.read(regs::SII_CONTROL, &mut ctl, 0);
    assert_eq!(le16(&ctl, 0) & 0x8000, 0, "not busy");
    assert_ne!(le16(&ctl, 0) & 0x0040, 0, "8-byte reads");
    let mut d = [0u8; 8];
    e.read(regs::SII_DATA, &mut d, 0);
    assert_eq!(le32(&d, 0), crate::device::TEST_VENDOR);
    assert_eq!(le32(&d, 4), e.spec.identity.product_code);
}

#[test]
fn al_transitions_check_the_sync_managers() {
    let mut e = drive();
    assert_eq!(al_status(&mut e), (1, 0));
    // PRE-OP without mailbox SMs: refused with 0x0016, error flag set
    e.write(regs::AL_CONTROL, &[2, 0], 0);
    assert_eq!(al_status(&mut e), (0x11, al_code::INVALID_MAILBOX_CONFIG));
    // without acknowledge nothing changes
    write_sm(&mut e, 0, sii::MBX_OUT, 128, 0x26, true);
    write_sm(&mut e, 1, sii::MBX_IN, 128, 0x22, true);
    e.write(regs::AL_CONTROL, &[2, 0], 0);
    assert_eq!(al_status(&mut e).0, 0x11);
    e.write(regs::AL_CONTROL, &[2 | 0x10, 0], 0);
    assert_eq!(al_status(&mut e), (2, 0));
    // SAFE-OP needs SM2/SM3 of the mapped sizes (13 / 15 bytes by default)
    e.write(regs::AL_CONTROL, &[4, 0], 0);
    assert_eq!(al_status(&mut e), (0x12, al_code::INVALID_OUTPUT_CONFIG));
    write_sm(&mut e, 2, sii::PD_OUT, 13, 0x64, true);
    e.write(regs::AL_CONTROL, &[4 | 0x10, 0], 0);
    assert_eq!(al_status(&mut e), (0x12, al_code::INVALID_INPUT_CONFIG));
    write_sm(&mut e, 3, sii::PD_IN, 15, 0x20, true);
    e.write(regs::AL_CONTROL, &[4 | 0x10, 0], 0);
    assert_eq!(al_status(&mut e), (4, 0));
    // OP directly from PRE-OP is invalid; BOOT unsupported
    e.write(regs::AL_CONTROL, &[2, 0], 0);
    e.write(regs::AL_CONTROL, &[8, 0], 0);
    assert_eq!(al_status(&mut e), (0x12, al_code::INVALID_STATE_CHANGE));
    e.write(regs::AL_CONTROL, &[3 | 0x10, 0], 0);
    assert_eq!(al_status(&mut e), (0x12, al_code::BOOTSTRAP_NOT_SUPPORTED));
}

fn to_op(e: &mut Esc) {
    write_sm(e, 0, sii::MBX_OUT, 128, 0x26, true);
    write_sm(e, 1, sii::MBX_IN, 128, 0x22, true);
    write_sm(e, 2, sii::PD_OUT, 13, 0x64, true);
    write_sm(e, 3, sii::PD_IN, 15, 0x20, true);
    // FMMU0: outputs at logical 0x100 (write), FMMU1: inputs at logical 0 (read)
    let fmmu = |l: u32, len: u16, p: u16, kind: u8| {
        let mut b = [0u8; 16];
        b[0..4].copy_from_slice(&l.to_le_bytes());
        b[4..6].copy_from_slice(&len.to_le_bytes());
        b[7] = 7;
        b[8..10].copy_from_slice(&p.to_le_bytes());
        b[11] = kind;
        b[12] = 1;
        b
    };
    e.write(regs::fmmu(0), &fmmu(0x100, 13, sii::PD_OUT, 2), 0);
    e.write(regs::fmmu(1), &fmmu(0, 15, sii::PD_IN, 1), 0);
    for s in [2u8, 4, 8] {
        e.write(regs::AL_CONTROL, &[s, 0], 0);
    }
    assert_eq!(e.al_state(), al::OP);
}

#[test]
fn lrw_maps_through_the_fmmus_and_the_watchdog_fires() {
    let mut e = drive();
    to_op(&mut e);
    // 0x0400/0x0420: 100 us units, 10 ms
    e.write(regs::WATCHDOG_DIVIDER, &2498u16.to_le_bytes(), 0);
    e.write(regs::WATCHDOG_TIME_PD, &100u16.to_le_bytes(), 0);
    let mut image = vec![0u8; 0x100 + 13];
    image[0x100] = 0x06; // shutdown
    image[0x100 + 12] = 9;
    let wkc = e.logical(12, 0, &mut image, 1_000_000);
    assert_eq!(wkc, 3);
    // an LRW that misses every FMMU counts nothing
    let mut other = vec![0u8; 8];
    assert_eq!(e.logical(12, 0x4000, &mut other, 1_000_000), 0);
    // the reply carries the inputs from before the frame's outputs: Not ready -> Switch on
    // disabled at the first step, Ready to switch on (the shutdown) at the second
    e.logical(12, 0, &mut image, 2_000_000);
    assert_eq!(le16(&image, 0) & 0x4F, 0x40);
    assert_eq!(e.logical(12, 0, &mut image, 3_000_000), 3);
    let sw = le16(&image, 0);
    assert_eq!(sw & 0x6F, 0x21, "ready to switch on: {sw:#x}");
    e.tick(5_000_000);
    assert_eq!(e.al_state(), al::OP);
    e.tick(13_500_000); // 10.5 ms after the last outputs
    assert_eq!(e.al_state(), al::SAFE_OP);
    assert_eq!(al_status(&mut e), (0x14, al_code::SM_WATCHDOG));
    assert_eq!(e.stats.watchdog_expirations, 1);
    let mut st = [0u8; 2];
    e.read(regs::WATCHDOG_STATUS_PD, &mut st, 0);
    assert_eq!(st[0] & 1, 0, "expired");
    // in SAFE-OP the inputs are still read, outputs not applied
    assert_eq!(e.logical(12, 0, &mut image, 14_000_000), 3);
}

#[test]
fn the_mailbox_answers_an_sdo_upload() {
    let mut e = drive();
    write_sm(&mut e, 0, sii::MBX_OUT, 128, 0x26, true);
    write_sm(&mut e, 1, sii::MBX_IN, 128, 0x22, true);
    e.write(regs::AL_CONTROL, &[2, 0], 0);
    let mut m = vec![0u8; 128];
    m[0..2].copy_from_slice(&10u16.to_le_bytes());
    m[5] = 0x13; // CoE, counter 1
    m[6..8].copy_from_slice(&(2u16 << 12).to_le_bytes());
    m[8] = 0x40;
    m[9..11].copy_from_slice(&0x1018u16.to_le_bytes());
    m[11] = 2;
    e.write(sii::MBX_OUT, &m, 0);
    let mut status = [0u8; 1];
    e.read(regs::sm(1) + 5, &mut status, 0);
    assert_ne!(status[0] & 0x08, 0, "response ready");
    let mut r = vec![0u8; 128];
    e.read(sii::MBX_IN, &mut r, 0);
    assert_eq!(r[5] & 0x0F, 3);
    assert_eq!(r[8], 0x43);
    assert_eq!(le32(&r, 12), e.spec.identity.product_code);
    e.read(regs::sm(1) + 5, &mut status, 0);
    assert_eq!(status[0] & 0x08, 0, "read empties the mailbox");
}

#[test]
fn dc_sync_is_checked_at_safe_op() {
    let mut e = drive();
    to_op(&mut e);
    e.write(regs::AL_CONTROL, &[2, 0], 0);
    // sync mode DC SYNC0 requested through 0x1C32, SYNC0 not active: refused
    e.od.write(0x1C32, 1, &2u16.to_le_bytes(), al::PRE_OP)
        .expect("sync mode");
    e.write(regs::AL_CONTROL, &[4, 0], 0);
    assert_eq!(al_status(&mut e), (0x12, al_code::INVALID_DC_SYNC_CONFIG));
    e.write(regs::DC_SYNC0_CYCLE, &1_000_000u32.to_le_bytes(), 0);
    e.write(regs::DC_START_TIME, &50_000_000u64.to_le_bytes(), 0);
    e.write(regs::DC_ACTIVATION, &[3], 0);
    e.write(regs::AL_CONTROL, &[4 | 0x10, 0], 0);
    assert_eq!(al_status(&mut e), (4, 0));
}
