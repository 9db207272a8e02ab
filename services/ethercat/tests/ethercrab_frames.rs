//! The ethercrab backend's cyclic path without hardware: a real ethercrab `MainDevice` sends
//! its frames through the public `PduTx`/`PduRx` interface to an in-process responder thread
//! that plays 9 CiA 402 drives behind one logical read-write (LRW): it parses the EtherCAT
//! frame, decodes each drive's outputs from the image with the configured PDO layout, writes
//! the drive's inputs, sets the working counter and answers (with the locally administered
//! bit set in the source MAC, as a real first ESC does).
//!
//! Exercised: PDO image encode/decode through real frames, the working-counter check (good,
//! too low). NOT exercised: discovery, SII/EEPROM, mailbox SDO writes, state transitions, DC
//! (that needs a SubDevice emulation).

use ethercrab::{MainDevice, MainDeviceConfig, PduStorage, Timeouts};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU16, Ordering};
use std::time::Duration;
use touchplan_ethercat::backend::ethercrab::{flat, lrw_exchange};
use touchplan_ethercat::config::EthercatConfig;
use touchplan_ethercat::pdo::ImageLayout;
use touchplan_ipc::{DriveInputs, DriveOutputs};

static STORAGE: PduStorage<4, { PduStorage::element_size(1100) }> = PduStorage::new();

const LRW: u8 = 0x0C;

/// Answers one EtherCAT frame in place; returns the reply.
fn answer(frame: &[u8], layout: &ImageLayout, wkc_shortfall: u16) -> Vec<u8> {
    let mut f = frame.to_vec();
    f[6] |= 0x02; // source MAC: locally administered, as the first ESC sets it
    assert_eq!(&f[12..14], &[0x88, 0xA4], "EtherCAT ethertype");
    let header = u16::from_le_bytes([f[14], f[15]]);
    let total = usize::from(header & 0x07FF);
    let mut at = 16;
    let end = 16 + total;
    while at + 10 <= end {
        let cmd = f[at];
        let len_flags = u16::from_le_bytes([f[at + 6], f[at + 7]]);
        let len = usize::from(len_flags & 0x07FF);
        let data = at + 10;
        if cmd == LRW {
            let img = &mut f[data..data + len];
            let mut outputs = [DriveOutputs::default(); 16];
            let mut o_at = layout.input_bytes();
            let mut i_at = 0;
            for (i, out) in outputs.iter_mut().enumerate().take(layout.len()) {
                let d = layout.drive(i);
                // decode this drive's outputs with the same layout (read the raw bytes back)
                let raw = &img[o_at..o_at + d.output_len];
                out.controlword = u16::from_le_bytes([raw[0], raw[1]]);
                out.target_velocity = i32::from_le_bytes([raw[2], raw[3], raw[4], raw[5]]);
                out.target_position = i32::from_le_bytes([raw[6], raw[7], raw[8], raw[9]]);
                out.mode = raw[10] as i8;
                // the drive: statusword from the controlword, velocity echoed, position + 1
                let sw: u16 = if out.controlword == 0x000F {
                    0x0237
                } else {
                    0x0250
                };
                let inp = &mut img[i_at..i_at + d.input_len];
                inp[0..2].copy_from_slice(&sw.to_le_bytes());
                inp[2..6].copy_from_slice(&(out.target_position + 1).to_le_bytes());
                inp[6..10].copy_from_slice(&out.target_velocity.to_le_bytes());
                inp[10] = out.mode as u8;
                o_at += d.output_len;
                i_at += d.input_len;
            }
            let wkc = layout.expected_working_counter() - wkc_shortfall;
            f[data + len..data + len + 2].copy_from_slice(&wkc.to_le_bytes());
        }
        at = data + len + 2;
        if len_flags & 0x8000 == 0 {
            break;
        }
    }
    f
}

#[test]
fn lrw_image_and_working_counter_through_ethercrab_frames() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cfg = EthercatConfig::load_with_base(root.join("config/ethercat/sim.toml"), &root)
        .expect("config");
    let layout = ImageLayout::new(&cfg.drives);
    let n = layout.len();
    assert_eq!(n, 9);

    let (mut tx, mut rx, pdu_loop) = STORAGE.try_split().expect("split");
    let maindevice = MainDevice::new(
        pdu_loop,
        Timeouts {
            pdu: Duration::from_millis(200),
            ..Default::default()
        },
        MainDeviceConfig::default(),
    );
    let stop = Arc::new(AtomicBool::new(false));
    let shortfall = Arc::new(AtomicU16::new(0));
    let responder = {
        let stop = stop.clone();
        let shortfall = shortfall.clone();
        let layout = layout.clone();
        std::thread::spawn(move || {
            let mut frames = 0u32;
            while !stop.load(Ordering::Relaxed) {
                while let Some(frame) = tx.next_sendable_frame() {
                    let mut reply = Vec::new();
                    frame
                        .send_blocking(|bytes| {
                            reply = answer(bytes, &layout, shortfall.load(Ordering::Relaxed));
                            Ok(bytes.len())
                        })
                        .expect("send");
                    rx.receive_frame(&reply).expect("receive");
                    frames += 1;
                }
                std::thread::sleep(Duration::from_micros(50));
            }
            frames
        })
    };

    let mut buf = vec![0u8; flat::len(&layout)];
    let mut outputs = [DriveOutputs::default(); 16];
    for (i, o) in outputs.iter_mut().enumerate().take(n) {
        o.controlword = 0x000F;
        o.mode = 9;
        o.target_velocity = -1000 * i as i32 - 7;
        o.target_position = 100_000 * i as i32;
    }
    let mut inputs = [DriveInputs::default(); 16];
    let ok = futures_lite::future::block_on(lrw_exchange(
        &maindevice,
        0,
        &layout,
        &outputs[..n],
        &mut inputs[..n],
        &mut buf,
    ))
    .expect("exchange");
    assert!(ok, "working counter 3 per drive");
    for i in 0..n {
        assert_eq!(inputs[i].statusword, 0x0237);
        assert_eq!(inputs[i].velocity_actual, outputs[i].target_velocity);
        assert_eq!(inputs[i].position_actual, outputs[i].target_position + 1);
        assert_eq!(inputs[i].mode_display, 9);
    }

    // one drive did not process the frame: a bad working counter, the inputs stay as they were
    shortfall.store(3, Ordering::Relaxed);
    let before = inputs;
    outputs[0].target_velocity = 42;
    let ok = futures_lite::future::block_on(lrw_exchange(
        &maindevice,
        0,
        &layout,
        &outputs[..n],
        &mut inputs[..n],
        &mut buf,
    ))
    .expect("exchange");
    assert!(!ok, "a short working counter is a missed cycle");
    assert_eq!(inputs, before);

    stop.store(true, Ordering::Relaxed);
    let frames = responder.join().expect("responder");
    assert!(frames >= 2);
}
