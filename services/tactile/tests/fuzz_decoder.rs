//! Property tests (proptest) of the whole receive path of the tactile module: arbitrary CAN
//! frames -> [`Decoder`] -> [`WrenchEstimator`] (and [`Tare`]), and of the module file parser.
//!
//! `tests/decoder.rs` already fuzzes the decoder's bookkeeping on mutated good frames; this file
//! adds what it does not cover:
//!
//! - valid encodings round-trip exactly, in either half order, and every counter step is
//!   accounted for (`counter_gap`, `lost_readings`);
//! - arbitrary frames (any id including 29-bit ones, any `len` up to 255, any flag combination,
//!   and *forged* frames with a correct CRC-8 and arbitrary payload) never panic the decoder,
//!   `payload()`, `to_socketcan()` or `candump_line()`; every bad frame is counted once and
//!   dropped; every reading that comes out has 12-bit counts;
//! - nothing non-finite ever leaves the estimator: any reading, at any orientation (also
//!   non-unit quaternions, huge angles), after any tare, gives a finite wrench or an error;
//!   NaN/inf orientations and sensor forces are refused with the right error;
//! - random mutations of `config/tactile/link4.toml` never panic `Module::from_toml_str` and
//!   every error names the file.
//!
//! Case count: proptest's default (256 per property) unless `PROPTEST_CASES` is set; the long
//! run is `PROPTEST_CASES=100000 cargo test --release -p touchplan-tactile --test fuzz_decoder`
//! (docs/testing.md).

use nalgebra::{Quaternion, Rotation3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use touchplan_tactile::wire::{
    Decoder, FrameError, MAX_COUNT, Reading, WireFormat, frame_checksum,
};
use touchplan_tactile::{Module, RawFrame, Tare, TareOffsets, WrenchError, WrenchEstimator};

const IDS: [u32; 2] = [0x310, 0x311];
const MODULE_FILE: &str = include_str!("../../../config/tactile/link4.toml");

fn wire() -> WireFormat {
    WireFormat::new(IDS).expect("valid ids")
}

fn module() -> Module {
    Module::from_toml_str(MODULE_FILE, "link4.toml").expect("the shipped module file loads")
}

fn counts12() -> impl Strategy<Value = [u16; 8]> {
    prop::array::uniform8(0u16..=MAX_COUNT)
}

/// Any frame at all: every field independent.
fn any_frame() -> impl Strategy<Value = RawFrame> {
    (
        prop_oneof![
            3 => prop::sample::select(IDS.to_vec()),
            1 => 0u32..0x800,
            1 => any::<u32>(),
        ],
        any::<bool>(),
        prop_oneof![3 => Just(8u8), 1 => any::<u8>()],
        prop::collection::vec(any::<u8>(), 64),
        prop::array::uniform3(prop::bool::weighted(0.1)),
    )
        .prop_map(|(id, ext, len, data, [remote, error, fd])| {
            let mut f = RawFrame::data_frame(id, &data);
            f.extended = ext && (id > 0x7FF || id % 17 == 0);
            f.len = len;
            f.remote = remote;
            f.error = error;
            f.fd = fd;
            f
        })
}

/// A frame on one of our ids with an arbitrary payload but a *correct* checksum: the decoder
/// must take it (its counts are whatever the bits say), and the estimator must cope.
fn forged_frame() -> impl Strategy<Value = RawFrame> {
    (prop::sample::select(IDS.to_vec()), any::<[u8; 7]>()).prop_map(|(id, bytes)| {
        let mut data = [0u8; 8];
        data[..7].copy_from_slice(&bytes);
        data[7] = frame_checksum(id, &data);
        RawFrame::data_frame(id, &data)
    })
}

fn stream() -> impl Strategy<Value = Vec<RawFrame>> {
    prop::collection::vec(prop_oneof![2 => any_frame(), 1 => forged_frame()], 1..120)
}

/// Orientations a caller might pass: proper rotations from arbitrary (also huge or tiny)
/// quaternions and angles.
fn rotation() -> impl Strategy<Value = Rotation3<f64>> {
    prop_oneof![
        prop::array::uniform4(-1e6f64..1e6).prop_filter_map("zero quaternion", |[w, i, j, k]| {
            let q = Quaternion::new(w, i, j, k);
            (q.norm() > 1e-9).then(|| UnitQuaternion::from_quaternion(q).to_rotation_matrix())
        }),
        prop::array::uniform3(-1e9f64..1e9)
            .prop_map(|[r, p, y]| Rotation3::from_euler_angles(r, p, y)),
        Just(Rotation3::identity()),
    ]
}

fn assert_finite_wrench(w: &touchplan_tactile::Wrench) -> Result<(), TestCaseError> {
    let vecs: [&Vector3<f64>; 5] = [
        &w.force,
        &w.torque,
        &w.contact_point,
        &w.resultant_force,
        &w.resultant_torque,
    ];
    for v in vecs {
        prop_assert!(v.iter().all(|x| x.is_finite()), "non-finite wrench {w:?}");
    }
    if let Some(p) = w.line_point {
        prop_assert!(
            p.iter().all(|x| x.is_finite()),
            "non-finite line point {w:?}"
        );
    }
    prop_assert!(w.sensor_forces.iter().all(|x| x.is_finite()), "{w:?}");
    Ok(())
}

fn invariant(dec: &Decoder) -> Result<(), TestCaseError> {
    let s = dec.stats();
    prop_assert_eq!(
        s.frames,
        2 * s.readings + s.dropped() + s.incomplete + u64::from(dec.has_pending()),
        "stats do not add up: {:?}",
        s
    );
    prop_assert!(s.lost_readings >= s.counter_gap);
    Ok(())
}

proptest! {
    /// Valid encodings decode to exactly what was encoded, in either half order, and every
    /// counter step > 1 is one gap of `step - 1` lost readings.
    #[test]
    fn valid_encodings_round_trip(
        readings in prop::collection::vec((counts12(), 1u8..=255, any::<bool>()), 1..60),
        start in any::<u8>(),
    ) {
        let w = wire();
        let mut dec = Decoder::new(w);
        let mut counter = start;
        let (mut gaps, mut lost) = (0u64, 0u64);
        for (n, (counts, step, swap)) in readings.iter().enumerate() {
            if n > 0 {
                counter = counter.wrapping_add(*step);
                if *step != 1 {
                    gaps += 1;
                    lost += u64::from(*step - 1);
                }
            }
            let frames = w.encode(counts, counter).expect("12-bit counts");
            let (first, second) = if *swap { (frames[1], frames[0]) } else { (frames[0], frames[1]) };
            prop_assert_eq!(dec.push(&first), Ok(None));
            prop_assert_eq!(dec.push(&second), Ok(Some(Reading { counts: *counts, counter })));
            // The same reading again is a repeat, never a second reading.
            prop_assert_eq!(dec.push(&first), Err(FrameError::Repeated(counter)));
        }
        let s = dec.stats();
        prop_assert_eq!(s.readings, readings.len() as u64);
        prop_assert_eq!((s.counter_gap, s.lost_readings), (gaps, lost));
        prop_assert_eq!((s.incomplete, s.repeated, s.dropped()), (0, readings.len() as u64, readings.len() as u64));
        invariant(&dec)?;
    }

    /// Any byte of a good frame changed (1..=2 bits) is caught by the CRC, whatever the counts.
    #[test]
    fn single_and_double_bit_errors_are_dropped(
        counts in counts12(),
        counter in any::<u8>(),
        half in 0usize..2,
        bits in prop::collection::btree_set(0usize..64, 1..=2),
    ) {
        let mut f = wire().encode(&counts, counter).expect("12-bit")[half];
        for b in bits {
            f.data[b / 8] ^= 1 << (b % 8);
        }
        let mut dec = Decoder::new(wire());
        let r = dec.push(&f);
        prop_assert!(matches!(r, Err(FrameError::Checksum { .. })), "{:?}", r);
        prop_assert_eq!(dec.stats().checksum, 1);
        prop_assert!(!dec.has_pending());
    }

    /// Arbitrary and forged frames through decoder and estimator: no panic, every drop
    /// counted, 12-bit counts only, and only finite wrenches come out.
    #[test]
    fn arbitrary_frames_never_give_a_non_finite_wrench(
        frames in stream(),
        rot in rotation(),
        tare_samples in 1usize..4,
    ) {
        let module = module();
        let mut est = WrenchEstimator::new(&module);
        let mut tare = Tare::new(tare_samples);
        let mut dec = Decoder::new(module.wire_format());
        for f in &frames {
            // Never panics, whatever the fields say.
            let _ = f.payload();
            let _ = f.to_socketcan();
            let _ = touchplan_tactile::candump_line(0, "can0", f);
            let before = *dec.stats();
            match dec.push(f) {
                Err(_) => prop_assert_eq!(dec.stats().dropped(), before.dropped() + 1),
                Ok(None) => prop_assert!(dec.has_pending()),
                Ok(Some(r)) => {
                    prop_assert!(r.counts.iter().all(|&c| c <= MAX_COUNT), "{r:?}");
                    prop_assert_eq!(r.counts, r.counts.map(|c| c & MAX_COUNT));
                    // Tare from whatever came in (an attacker-controlled bus at rest).
                    if let Some(offsets) = tare.push(&est, &r, &rot).expect("finite rotation") {
                        prop_assert!(offsets.0.iter().all(|x| x.is_finite()), "{offsets:?}");
                        est.set_tare(&offsets);
                    }
                    let w = est.estimate(&r, &rot).expect("finite reading and rotation");
                    prop_assert_eq!(w.counter, r.counter);
                    assert_finite_wrench(&w)?;
                }
            }
            invariant(&dec)?;
        }
    }

    /// Non-finite inputs are refused with the right error; nothing non-finite comes out, not
    /// even through a tare that was set to NaN/inf by the caller.
    #[test]
    fn non_finite_inputs_are_refused(
        counts in counts12(),
        forces in prop::array::uniform8(-100f64..100.0),
        bad_at in 0usize..8,
        bad in prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY]),
        entry in 0usize..9,
        tare_at in 0usize..8,
    ) {
        let module = module();
        let mut est = WrenchEstimator::new(&module);
        let reading = Reading { counts, counter: 0 };

        let mut m = *Rotation3::<f64>::identity().matrix();
        m[entry] = bad;
        let nan_rot = Rotation3::from_matrix_unchecked(m);
        prop_assert_eq!(est.estimate(&reading, &nan_rot), Err(WrenchError::NonFiniteOrientation));
        prop_assert_eq!(
            Tare::new(1).push(&est, &reading, &nan_rot),
            Err(WrenchError::NonFiniteOrientation)
        );

        let mut f = forces;
        f[bad_at] = bad;
        prop_assert_eq!(
            est.estimate_from_forces(&f, &Rotation3::identity(), 0),
            Err(WrenchError::NonFiniteForce(bad_at))
        );

        let mut offsets = [0.0; 8];
        offsets[tare_at] = bad;
        est.set_tare(&TareOffsets(offsets));
        match est.estimate(&reading, &Rotation3::identity()) {
            Ok(w) => assert_finite_wrench(&w)?,
            Err(e) => prop_assert!(matches!(e, WrenchError::NonFiniteForce(_)), "{e}"),
        }
    }
}

/// One mutation of a TOML text.
#[derive(Clone, Debug)]
enum TomlMutation {
    /// Replace the value of the `n`-th `key = value` line.
    Value(usize, String),
    /// Delete the `n`-th line.
    DeleteLine(usize),
    /// Rename the key of the `n`-th `key = value` line.
    RenameKey(usize, String),
    /// Cut the text at a byte fraction.
    Truncate(f64),
    /// Insert a garbage line at line `n`.
    Insert(usize, String),
}

fn value_garbage() -> impl Strategy<Value = String> {
    prop_oneof![
        prop::sample::select(vec![
            "nan",
            "inf",
            "-inf",
            "-1.0",
            "0",
            "0.0",
            "1e309",
            "-1e-300",
            "\"text\"",
            "[]",
            "[nan, 0.0, 0.0]",
            "[1.0, 2.0]",
            "[0.0, 0.0, 0.0]",
            "[inf, 1.0, 1.0]",
            "true",
            "{}",
            "0x7ff",
            "0x800",
            "[0x310, 0x310]",
            "[0x310]",
            "-5",
            "99999999999",
            "\"\"",
            "\"can0can0can0can0can0\"",
            "1970-01-01",
            "",
        ])
        .prop_map(str::to_string),
        any::<f64>().prop_map(|x| format!("{x:?}")),
        any::<i64>().prop_map(|x| x.to_string()),
        "[ -~]{0,12}",
    ]
}

fn toml_mutation() -> impl Strategy<Value = TomlMutation> {
    prop_oneof![
        4 => (any::<prop::sample::Index>(), value_garbage())
            .prop_map(|(i, v)| TomlMutation::Value(i.index(1 << 16), v)),
        1 => any::<prop::sample::Index>().prop_map(|i| TomlMutation::DeleteLine(i.index(1 << 16))),
        1 => (any::<prop::sample::Index>(), "[a-z_]{1,10}")
            .prop_map(|(i, k)| TomlMutation::RenameKey(i.index(1 << 16), k)),
        1 => (0.0f64..1.0).prop_map(TomlMutation::Truncate),
        1 => (any::<prop::sample::Index>(), "[ -~]{0,24}")
            .prop_map(|(i, l)| TomlMutation::Insert(i.index(1 << 16), l)),
    ]
}

/// Applies `m` to `text` (a TOML file); used by the launch and config fuzzers alike.
fn apply(text: &str, m: &TomlMutation) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let kv: Vec<usize> = lines
        .iter()
        .enumerate()
        .filter(|(_, l)| {
            let t = l.trim_start();
            !t.starts_with('#') && !t.starts_with('[') && t.contains('=')
        })
        .map(|(i, _)| i)
        .collect();
    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    match m {
        TomlMutation::Value(n, v) if !kv.is_empty() => {
            let i = kv[n % kv.len()];
            let key = out[i].split('=').next().unwrap_or("").to_string();
            out[i] = format!("{key}= {v}");
        }
        TomlMutation::RenameKey(n, k) if !kv.is_empty() => {
            let i = kv[n % kv.len()];
            let rest = out[i]
                .split_once('=')
                .map(|(_, r)| r.to_string())
                .unwrap_or_default();
            out[i] = format!("{k} ={rest}");
        }
        TomlMutation::DeleteLine(n) if !out.is_empty() => {
            let i = n % out.len();
            out.remove(i);
        }
        TomlMutation::Insert(n, l) => {
            let i = n % (out.len() + 1);
            out.insert(i, l.clone());
        }
        TomlMutation::Truncate(frac) => {
            let joined = out.join("\n");
            let mut cut = (joined.len() as f64 * frac) as usize;
            while !joined.is_char_boundary(cut) {
                cut -= 1;
            }
            return joined[..cut].to_string();
        }
        _ => {}
    }
    out.join("\n")
}

proptest! {
    /// Mutations of the module file: never a panic; an error always names the file; a file
    /// that still loads yields a usable module (finite wrench of a mid-range reading).
    #[test]
    fn module_file_mutations(muts in prop::collection::vec(toml_mutation(), 1..4)) {
        let mut text = MODULE_FILE.to_string();
        for m in &muts {
            text = apply(&text, m);
        }
        match Module::from_toml_str(&text, "fuzz/link4.toml") {
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.starts_with("fuzz/link4.toml"), "error does not name the file: {msg}");
            }
            Ok(module) => {
                let est = WrenchEstimator::new(&module);
                let r = Reading { counts: [2048; 8], counter: 1 };
                match est.estimate(&r, &Rotation3::identity()) {
                    Ok(w) => assert_finite_wrench(&w)?,
                    Err(e) => prop_assert!(false, "a module that loaded cannot estimate: {e}"),
                }
            }
        }
    }
}

/// Regression (found by `non_finite_inputs_are_refused`): a NaN tare offset set through
/// `set_tare` gave a NaN wrench (the finiteness check ran before the tare was subtracted).
#[test]
fn a_nan_tare_is_refused() {
    let module = module();
    let mut est = WrenchEstimator::new(&module);
    let mut offsets = [0.0; 8];
    offsets[3] = f64::NAN;
    est.set_tare(&TareOffsets(offsets));
    let r = Reading {
        counts: [2048; 8],
        counter: 0,
    };
    assert_eq!(
        est.estimate(&r, &Rotation3::identity()),
        Err(WrenchError::NonFiniteForce(3))
    );
}
