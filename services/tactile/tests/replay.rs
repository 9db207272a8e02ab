//! CAN sources end-to-end: a committed `candump -L` log (made by the encoder, with bad frames)
//! replayed through the decoder and the estimator; pacing; SocketCAN's open error.

mod common;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use nalgebra::{Rotation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use touchplan_tactile::source::{
    CanSource, CandumpReplay, Pacing, ReplayOptions, SocketCanSource, SourceError,
};
use touchplan_tactile::{
    DecodeStats, Decoder, Load, RawFrame, SensorModel, WrenchEstimator, candump_line,
};

const READINGS: u8 = 40;
const CYCLE_US: u64 = 4000;

fn log_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/link4_replay.log")
}

/// The load of reading k: a force growing to 4 N, pushing down on the top of the cover.
fn load(k: u8) -> Load {
    Load::force_at(
        Vector3::new(0.0, 0.0, -0.1 * f64::from(k)),
        Vector3::new(0.05, 0.0, 0.05),
    )
}

/// The log: 40 readings every 4 ms (frame B 150 us after A), with bad frames mixed in.
fn generate_log() -> String {
    let m = common::module();
    let wire = m.wire_format();
    let model = SensorModel::new(&m);
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut out = String::new();
    let mut line = |t: u64, dev: &str, f: &RawFrame| {
        out.push_str(&candump_line(t, dev, f).expect("representable"));
        out.push('\n');
    };
    let t0 = 1_765_000_000_000_000u64;
    for k in 0..READINGS {
        let t = t0 + u64::from(k) * CYCLE_US;
        let reading = model
            .synthesize(&load(k), &Rotation3::identity(), k, &mut rng)
            .expect("finite");
        let [mut a, b] = wire.encode_reading(&reading).expect("12-bit");
        match k {
            20 | 21 => continue,    // two whole readings lost: one counter gap
            8 => a.data[2] ^= 0x40, // checksum; B alone then is an incomplete reading
            _ => {}
        }
        line(t, "can0", &a);
        if k != 12 {
            // reading 12 loses B: incomplete
            line(t + 150, "can0", &b);
        }
        if k == 15 {
            line(t + 300, "can0", &b); // repeated
        }
        let extra = t + 2000;
        match k {
            3 => line(extra, "can0", &RawFrame::data_frame(0x120, &[1, 2, 3, 4])),
            25 => line(extra, "can0", &RawFrame::remote_frame(0x310, 8)),
            27 => line(extra, "can0", &RawFrame::data_frame(0x311, &b.data[..6])),
            29 => line(
                extra,
                "can0",
                &RawFrame::data_frame(0x18FF_0310, &b.data[..8]),
            ),
            31 => {
                let mut e = RawFrame::data_frame(0x004, &[0, 0x08, 0, 0, 0, 0, 0, 0]);
                e.error = true;
                line(extra, "can0", &e);
            }
            33 => line(extra, "can1", &a), // another bus in the same log
            _ => {}
        }
    }
    out
}

fn expected_stats() -> DecodeStats {
    DecodeStats {
        // 40 readings * 2 - 2 * 2 (lost) - 1 (B of 12) + 1 (repeat) + 5 extras on can0
        frames: 81,
        readings: 36,
        wrong_length: 1,
        unknown_id: 1,
        checksum: 1,
        repeated: 1,
        extended: 1,
        remote: 1,
        error_frame: 1,
        fd: 0,
        incomplete: 2,
        counter_gap: 1,
        lost_readings: 2,
    }
}

/// The committed log is exactly the generator's output (so it is reproducible).
/// `TOUCHPLAN_REGENERATE=1 cargo test -p touchplan-tactile --test replay` rewrites it.
#[test]
fn committed_log_is_what_the_encoder_makes() {
    if std::env::var_os("TOUCHPLAN_REGENERATE").is_some() {
        std::fs::write(log_path(), generate_log()).expect("write the log");
    }
    let committed = std::fs::read_to_string(log_path()).expect("tests/data/link4_replay.log");
    assert!(
        committed == generate_log(),
        "the committed log differs from the generator: rerun with TOUCHPLAN_REGENERATE=1"
    );
}

#[test]
fn replayed_log_decodes_to_the_applied_loads() {
    let m = common::module();
    let options = ReplayOptions {
        device: Some("can0".into()),
        ..ReplayOptions::default()
    };
    let mut replay = CandumpReplay::open(&log_path(), options).expect("log parses");
    assert_eq!(replay.len(), 81);
    let mut dec = Decoder::new(m.wire_format());
    let est = WrenchEstimator::new(&m);
    let mut counters = Vec::new();
    loop {
        match replay.recv(Duration::ZERO) {
            Ok(Some(frame)) => {
                if let Ok(Some(reading)) = dec.push(&frame) {
                    let w = est
                        .estimate(&reading, &Rotation3::identity())
                        .expect("finite");
                    let want = load(reading.counter);
                    assert!(
                        (w.force - want.force).norm() < 0.1,
                        "reading {}: {:?} vs {:?}",
                        reading.counter,
                        w.force,
                        want.force
                    );
                    counters.push(reading.counter);
                }
            }
            Ok(None) => panic!("an unpaced replay always has a frame"),
            Err(SourceError::EndOfLog) => break,
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(*dec.stats(), expected_stats());
    let want: Vec<u8> = (0..READINGS)
        .filter(|k| ![8, 12, 20, 21].contains(k))
        .collect();
    assert_eq!(counters, want, "bad readings never come out");
    assert_eq!(replay.remaining(), 0);
    replay.rewind();
    assert_eq!(replay.remaining(), 81);

    // Without the device filter the can1 frame is in too.
    let all = CandumpReplay::open(&log_path(), ReplayOptions::default()).expect("log parses");
    assert_eq!(all.len(), 82);
}

#[test]
fn paced_replay_follows_the_timestamps() {
    let log = "(10.000000) can0 120#01\n(10.020000) can0 120#02\n(10.040000) can0 120#03\n";
    let options = ReplayOptions {
        pacing: Pacing::Timestamps { speed: 1.0 },
        device: None,
    };
    let mut replay = CandumpReplay::from_text(log, "inline", options).expect("parses");
    let start = Instant::now();
    assert_eq!(
        replay
            .recv(Duration::ZERO)
            .expect("ok")
            .expect("first at once")
            .data[0],
        1
    );
    // The second frame is due 20 ms later: a zero timeout returns nothing.
    assert_eq!(replay.recv(Duration::ZERO).expect("ok"), None);
    let mut got = Vec::new();
    while got.len() < 2 {
        if let Some(f) = replay.recv(Duration::from_millis(100)).expect("ok") {
            got.push(f.data[0]);
        }
    }
    assert_eq!(got, [2, 3]);
    // A lower bound only (sleep never returns early); no upper bound on a loaded VM.
    assert!(start.elapsed() >= Duration::from_millis(40));
    assert!(matches!(
        replay.recv(Duration::ZERO),
        Err(SourceError::EndOfLog)
    ));
}

#[test]
fn fd_frames_keep_their_byte_length() {
    // A 12-byte FD frame: DLC code 9. The replay keeps 12 bytes (data().len()).
    let log = "(0.000000) can0 310##0112233445566778899AABBCC\n";
    let mut replay =
        CandumpReplay::from_text(log, "inline", ReplayOptions::default()).expect("parses");
    let f = replay.recv(Duration::ZERO).expect("ok").expect("frame");
    assert!(f.fd);
    assert_eq!(f.len, 12);
    assert_eq!(f.payload()[11], 0xCC);
    let m = common::module();
    let mut dec = Decoder::new(m.wire_format());
    assert!(dec.push(&f).is_err());
    assert_eq!(dec.stats().fd, 1);
}

#[test]
fn bad_log_line_names_file_and_line() {
    let log = "(0.000000) can0 310#01\nthis is not candump\n";
    let e = CandumpReplay::from_text(log, "bad.log", ReplayOptions::default()).expect_err("line 2");
    let msg = e.to_string();
    assert!(
        msg.starts_with("bad.log:2: not a candump -L record"),
        "{msg}"
    );
    let e = CandumpReplay::open(
        &log_path().with_file_name("missing.log"),
        ReplayOptions::default(),
    )
    .expect_err("no file");
    assert!(e.to_string().contains("missing.log"), "{e}");
}

#[test]
fn socketcan_open_fails_with_a_clear_error() {
    // No such interface anywhere (and this kernel has no AF_CAN at all).
    let e = SocketCanSource::open("tpnocan7").expect_err("no interface tpnocan7");
    let msg = e.to_string();
    assert!(matches!(e, SourceError::Open { .. }), "{msg}");
    assert!(
        msg.contains("cannot open SocketCAN interface `tpnocan7`"),
        "{msg}"
    );
    assert!(
        msg.contains("AF_CAN"),
        "the message hints at the kernel support: {msg}"
    );
    println!("{msg}");
    // The configured interface: works on target, fails clearly here.
    match SocketCanSource::open("can0") {
        Ok(mut s) => {
            assert!(s.as_raw_fd().is_some());
            let _ = s.recv(Duration::from_millis(1));
        }
        Err(e) => assert!(e.to_string().contains("`can0`"), "{e}"),
    }
}
