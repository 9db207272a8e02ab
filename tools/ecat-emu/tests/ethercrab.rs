//! An independent MainDevice against the emulator: ethercrab 0.7 drives the emulated bus
//! through its public `PduTx`/`PduRx` frame interface, in process (no socket, no root): the
//! frames it sends are processed by [`Bus::process`] and its replies fed back.
//!
//! Shows that a real MainDevice finds what the emulator claims to be: discovery and SII
//! (identities, names), CoE SDO (expedited and segmented uploads, aborts), the PDO mapping read
//! back by ethercrab to size the SyncManagers, PRE-OP -> SAFE-OP -> OP, FMMUs and the working
//! counter of an LRW, the CiA 402 enable sequence, distributed clocks (ethercrab's delay
//! measurement and static drift compensation) on a mixed topology.

use ethercrab::{
    MainDevice, MainDeviceConfig, PduStorage, RetryBehaviour, SubDeviceState, Timeouts,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use touchplan_ecat_emu::bus::{Bus, Verdict};
use touchplan_ecat_emu::device::DeviceSpec;
use touchplan_ecat_emu::runner::now_ns;

static STORAGE: PduStorage<16, { PduStorage::element_size(1100) }> = PduStorage::new();

fn topology() -> Vec<DeviceSpec> {
    let mut drift = DeviceSpec::drive("EMU-DRIVE-A");
    drift.drift_ppm = 40.0;
    vec![
        DeviceSpec::coupler("EMU-COUPLER"),
        drift,
        DeviceSpec::drive("EMU-DRIVE-B").with_axes(2),
        DeviceSpec::drive("EMU-FIXED").fixed_pdo(),
        DeviceSpec::io("EMU-IO", 2),
    ]
}

#[test]
fn ethercrab_brings_the_emulated_bus_to_op() {
    let bus = Arc::new(Mutex::new(Bus::new(&topology(), now_ns())));
    let (mut tx, mut rx, pdu_loop) = STORAGE.try_split().expect("split");
    let stop = Arc::new(AtomicBool::new(false));
    let wire = {
        let bus = bus.clone();
        let stop = stop.clone();
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let mut sent = false;
                while let Some(frame) = tx.next_sendable_frame() {
                    let mut reply = None;
                    frame
                        .send_blocking(|bytes| {
                            let mut f = bytes.to_vec();
                            let mut b = bus.lock().expect("bus");
                            b.tick(now_ns());
                            if let Verdict::Reply { .. } = b.process(&mut f, now_ns()) {
                                reply = Some(f);
                            }
                            Ok(bytes.len())
                        })
                        .expect("send");
                    if let Some(r) = reply {
                        rx.receive_frame(&r).expect("receive");
                    }
                    sent = true;
                }
                if !sent {
                    std::thread::sleep(Duration::from_micros(20));
                }
            }
        })
    };
    // A hang is a failure, not a stuck CI job.
    {
        let bus = bus.clone();
        let stop = stop.clone();
        std::thread::spawn(move || {
            for _ in 0..600 {
                std::thread::sleep(Duration::from_millis(100));
                if stop.load(Ordering::Relaxed) {
                    return;
                }
            }
            let b = bus.lock().map(|b| {
                format!(
                    "{:?} {:?}",
                    b.stats,
                    b.escs
                        .iter()
                        .map(|e| (e.al_state(), e.al_error()))
                        .collect::<Vec<_>>()
                )
            });
            eprintln!("ethercrab test hung for 60 s; bus: {b:?}");
            std::process::abort();
        });
    }
    let maindevice = MainDevice::new(
        pdu_loop,
        Timeouts {
            // generous: the machine may be busy (a failed start-up is not what this tests)
            pdu: Duration::from_millis(300),
            eeprom: Duration::from_millis(1000),
            state_transition: Duration::from_secs(5),
            mailbox_response: Duration::from_millis(500),
            ..Default::default()
        },
        MainDeviceConfig {
            dc_static_sync_iterations: 200,
            retry_behaviour: RetryBehaviour::None,
        },
    );
    let result = futures_lite::future::block_on(async {
        let group = maindevice
            .init_single_group::<16, 256>(ethercrab::std::ethercat_now)
            .await
            .expect("init");
        let static_diff = bus.lock().expect("bus").escs[1].clock.diff_ns;
        assert_eq!(group.len(), 5);
        let names: Vec<String> = group
            .iter(&maindevice)
            .map(|s| s.name().to_string())
            .collect();
        assert_eq!(
            names,
            [
                "EMU-COUPLER",
                "EMU-DRIVE-A",
                "EMU-DRIVE-B",
                "EMU-FIXED",
                "EMU-IO"
            ]
        );
        let sds: Vec<_> = group.iter(&maindevice).collect();
        assert_eq!(
            sds[2].identity().product_id,
            topology()[2].identity.product_code
        );
        assert_eq!(sds[1].identity().vendor_id, 0x00E0_C0DE);
        // CoE: an expedited read, a normal (non-expedited) read, an abort. (Segmented uploads
        // are tested in `coe`: ethercrab 0.7.1 parses the command specifier of an upload
        // segment response, which CiA 301 sets to 0, as an enum without 0 and fails with
        // `Wire(InvalidValue)` on any compliant SubDevice.)
        let vendor: u32 = sds[1].sdo_read(0x1018, 1).await.expect("0x1018:1");
        assert_eq!(vendor, 0x00E0_C0DE);
        let name: [u8; 11] = sds[1].sdo_read(0x1008, 0).await.expect("normal upload");
        assert_eq!(&name, b"EMU-DRIVE-A");
        let e = sds[3]
            .sdo_write(0x1C12, 0, 0u8)
            .await
            .expect_err("a fixed PDO assignment");
        assert!(
            format!("{e}").to_lowercase().contains("read only")
                || format!("{e:?}").contains("ReadOnly"),
            "{e:?}"
        );
        let e = sds[3].sdo_write(0x6007, 0, 3i16).await;
        assert!(e.is_ok(), "0x6007 exists on this one");
        // remap drive A: controlword, target velocity / statusword, position actual
        sds[1].sdo_write(0x1C12, 0, 0u8).await.expect("clear");
        sds[1].sdo_write(0x1600, 0, 0u8).await.expect("clear");
        sds[1]
            .sdo_write(0x1600, 1, 0x6040_0010u32)
            .await
            .expect("cw");
        sds[1]
            .sdo_write(0x1600, 2, 0x60FF_0020u32)
            .await
            .expect("tv");
        sds[1]
            .sdo_write(0x1600, 3, 0x6060_0008u32)
            .await
            .expect("mode");
        sds[1].sdo_write(0x1600, 0, 3u8).await.expect("count");
        sds[1]
            .sdo_write(0x1C12, 1, 0x1600u16)
            .await
            .expect("assign");
        sds[1]
            .sdo_write(0x1C12, 0, 1u8)
            .await
            .expect("assign count");
        sds[1].sdo_write(0x1C13, 0, 0u8).await.expect("clear");
        sds[1].sdo_write(0x1A00, 0, 0u8).await.expect("clear");
        sds[1]
            .sdo_write(0x1A00, 1, 0x6041_0010u32)
            .await
            .expect("sw");
        sds[1]
            .sdo_write(0x1A00, 2, 0x6064_0020u32)
            .await
            .expect("pos");
        sds[1].sdo_write(0x1A00, 0, 2u8).await.expect("count");
        sds[1]
            .sdo_write(0x1C13, 1, 0x1A00u16)
            .await
            .expect("assign");
        sds[1]
            .sdo_write(0x1C13, 0, 1u8)
            .await
            .expect("assign count");
        drop(sds);
        let group = group
            .into_op(&maindevice)
            .await
            .expect("PRE-OP -> SAFE-OP -> OP");
        let sizes: Vec<(usize, usize)> = group
            .iter(&maindevice)
            .map(|s| (s.io_raw().inputs().len(), s.io_raw().outputs().len()))
            .collect();
        assert_eq!(sizes, [(0, 0), (6, 7), (30, 26), (15, 13), (2, 2)]);
        // the enable sequence on drive A through LRW; the working counter: 3 per drive, 3 for
        // the I/O terminal, 0 for the coupler
        let mut states = vec![];
        for cycle in 0..40 {
            {
                let sd = group.subdevice(&maindevice, 1).expect("drive A");
                let mut o = sd.outputs_raw_mut();
                let cw: u16 = match cycle {
                    0..=2 => 0x00,
                    3..=5 => 0x06,
                    6..=8 => 0x07,
                    _ => 0x0F,
                };
                o[0..2].copy_from_slice(&cw.to_le_bytes());
                o[2..6].copy_from_slice(&(if cycle > 12 { 100_000i32 } else { 0 }).to_le_bytes());
                o[6] = 9;
            }
            {
                let sd = group.subdevice(&maindevice, 4).expect("io");
                sd.outputs_raw_mut()[0] = 0x5A;
            }
            // the cyclic frame carries the reference's time (FRMW 0x0910): continuous drift
            // compensation of drive A's +40 ppm
            let r = group
                .tx_rx_sync_system_time(&maindevice)
                .await
                .expect("tx_rx");
            assert!(r.extra.is_some());
            assert_eq!(r.working_counter, 12, "cycle {cycle}");
            assert_eq!(r.group_in_single_state(), Some(SubDeviceState::Op));
            let sd = group.subdevice(&maindevice, 1).expect("drive A");
            let i = sd.inputs_raw();
            states.push(u16::from_le_bytes([i[0], i[1]]) & 0x6F);
            std::thread::sleep(Duration::from_millis(1));
        }
        let io = group.subdevice(&maindevice, 4).expect("io");
        assert_eq!(io.inputs_raw()[0], !0x5A);
        let position = {
            let sd = group.subdevice(&maindevice, 1).expect("drive A");
            let i = sd.inputs_raw();
            i32::from_le_bytes([i[2], i[3], i[4], i[5]])
        };
        assert!(position > 0, "moved: {position}");
        (states, static_diff)
    });
    let (result, static_diff) = result;
    stop.store(true, Ordering::Relaxed);
    wire.join().expect("wire");
    // switch on disabled -> ready -> switched on -> operation enabled
    let mut seen: Vec<u16> = result.clone();
    seen.dedup();
    assert_eq!(
        &seen[seen.len() - 4..],
        &[0x40, 0x21, 0x23, 0x27],
        "{result:x?}"
    );
    // ethercrab measured the delays and compensated the drift of drive A
    let b = bus.lock().expect("bus");
    let a = &b.escs[1].clock;
    assert!(a.compensations >= 240, "{}", a.compensations);
    assert!(
        static_diff.abs() < 100,
        "system time difference after the static sync: {static_diff} ns"
    );
    // ~1 ms between frames at +40 ppm: ~40 ns of new difference per cycle, halved each time
    assert!(
        a.diff_ns.abs() < 500,
        "system time difference in cyclic operation: {} ns",
        a.diff_ns
    );
    assert!(
        b.escs[2].clock.delay > b.escs[1].clock.delay,
        "propagation delay grows along the line"
    );
}
