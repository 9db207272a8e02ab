//! The decoder: every bad-frame kind counted under its own kind, good frames around it still
//! decode; a bounded proptest fuzz over arbitrary frames.

use proptest::prelude::*;
use touchplan_tactile::RawFrame;
use touchplan_tactile::wire::{DecodeStats, Decoder, FrameError, Reading, WireFormat};

fn wire() -> WireFormat {
    WireFormat::new([0x310, 0x311]).expect("valid ids")
}

fn counts(k: u8) -> [u16; 8] {
    core::array::from_fn(|i| (u16::from(k) * 13 + i as u16 * 501) % 4096)
}

fn frames(k: u8) -> [RawFrame; 2] {
    wire().encode(&counts(k), k).expect("12-bit counts")
}

/// Pushes a good reading `k` and checks it comes out.
fn good(dec: &mut Decoder, k: u8) {
    let [a, b] = frames(k);
    assert_eq!(dec.push(&a), Ok(None), "first half of reading {k}");
    assert_eq!(
        dec.push(&b),
        Ok(Some(Reading {
            counts: counts(k),
            counter: k
        })),
        "reading {k} completes"
    );
}

/// Runs good reading 0, then `bad`, then good readings 1 and 2; returns the stats.
fn around(bad: &[RawFrame], expect: FrameError) -> DecodeStats {
    let mut dec = Decoder::new(wire());
    good(&mut dec, 0);
    for f in bad {
        assert_eq!(dec.push(f), Err(expect));
    }
    good(&mut dec, 1);
    good(&mut dec, 2);
    let s = *dec.stats();
    assert_eq!(s.readings, 3);
    assert_eq!(s.frames, 6 + bad.len() as u64);
    assert_eq!(s.counter_gap, 0);
    assert_eq!(s.incomplete, 0);
    assert_eq!(
        s.dropped(),
        bad.len() as u64,
        "only the bad frames are dropped: {s:?}"
    );
    s
}

#[test]
fn wrong_length() {
    let mut short = frames(1)[0];
    short.len = 7;
    assert_eq!(around(&[short], FrameError::WrongLength(7)).wrong_length, 1);
    let mut empty = frames(1)[1];
    empty.len = 0;
    assert_eq!(
        around(&[empty, empty], FrameError::WrongLength(0)).wrong_length,
        2
    );
}

#[test]
fn wrong_length_long() {
    let mut long = frames(1)[1];
    long.len = 9;
    assert_eq!(around(&[long], FrameError::WrongLength(9)).wrong_length, 1);
}

#[test]
fn unknown_id() {
    let f = RawFrame::data_frame(0x312, &frames(1)[0].data[..8]);
    assert_eq!(around(&[f], FrameError::UnknownId(0x312)).unknown_id, 1);
}

#[test]
fn checksum() {
    let mut f = frames(1)[0];
    f.data[3] ^= 0x10;
    let s = match Decoder::new(wire()).push(&f) {
        Err(e @ FrameError::Checksum { .. }) => around(&[f], e),
        other => panic!("expected a checksum error, got {other:?}"),
    };
    assert_eq!(s.checksum, 1);
    // A frame of A with the identifier of B (one id bit flipped) fails the CRC too.
    let mut swapped = frames(1)[0];
    swapped.id = 0x311;
    assert!(matches!(
        Decoder::new(wire()).push(&swapped),
        Err(FrameError::Checksum { .. })
    ));
}

#[test]
fn extended_remote_error_fd() {
    let mut ext = frames(1)[0];
    ext.extended = true;
    assert_eq!(around(&[ext], FrameError::Extended(0x310)).extended, 1);
    let rtr = RawFrame::remote_frame(0x310, 8);
    assert_eq!(around(&[rtr], FrameError::Remote).remote, 1);
    let mut err = RawFrame::data_frame(0x004, &[0; 8]);
    err.error = true;
    assert_eq!(around(&[err], FrameError::ErrorFrame).error_frame, 1);
    let mut fd = frames(1)[0];
    fd.fd = true;
    assert_eq!(around(&[fd], FrameError::Fd).fd, 1);
}

#[test]
fn repeated_counter() {
    // A duplicate of a complete reading's frame.
    let mut dec = Decoder::new(wire());
    good(&mut dec, 0);
    assert_eq!(dec.push(&frames(0)[1]), Err(FrameError::Repeated(0)));
    assert_eq!(dec.push(&frames(0)[0]), Err(FrameError::Repeated(0)));
    good(&mut dec, 1);
    // The same half twice while the reading is pending.
    let [a, b] = frames(2);
    assert_eq!(dec.push(&a), Ok(None));
    assert_eq!(dec.push(&a), Err(FrameError::Repeated(2)));
    assert!(dec.push(&b).expect("good").is_some());
    good(&mut dec, 3);
    let s = dec.stats();
    assert_eq!(
        (s.repeated, s.readings, s.counter_gap, s.incomplete),
        (3, 4, 0, 0)
    );
    assert_eq!(s.dropped(), 3);
}

#[test]
fn counter_gap() {
    let mut dec = Decoder::new(wire());
    good(&mut dec, 0);
    good(&mut dec, 1);
    good(&mut dec, 5); // 2, 3, 4 lost
    good(&mut dec, 6);
    let s = dec.stats();
    assert_eq!(
        (s.counter_gap, s.lost_readings, s.readings, s.dropped()),
        (1, 3, 4, 0)
    );
}

#[test]
fn reading_with_one_half_lost() {
    let mut dec = Decoder::new(wire());
    good(&mut dec, 0);
    assert_eq!(dec.push(&frames(1)[0]), Ok(None)); // B of reading 1 is lost
    good(&mut dec, 2); // detected here
    assert_eq!(dec.push(&frames(3)[1]), Ok(None)); // A of reading 3 is lost (B first)
    good(&mut dec, 4);
    let s = dec.stats();
    assert_eq!(
        (s.incomplete, s.counter_gap, s.readings, s.dropped()),
        (2, 0, 3, 0)
    );
    assert_eq!(s.frames, 2 * s.readings + s.incomplete);
}

#[test]
fn every_kind_in_one_stream() {
    let mut dec = Decoder::new(wire());
    let mut bad_len = frames(1)[0];
    bad_len.len = 6;
    let mut bad_crc = frames(1)[1];
    bad_crc.data[7] ^= 1;
    let mut ext = frames(1)[0];
    ext.extended = true;
    good(&mut dec, 0);
    let _ = dec.push(&bad_len);
    let _ = dec.push(&RawFrame::data_frame(0x100, &[0; 8]));
    let _ = dec.push(&bad_crc);
    let _ = dec.push(&ext);
    let _ = dec.push(&RawFrame::remote_frame(0x311, 8));
    good(&mut dec, 1);
    let _ = dec.push(&frames(1)[0]); // repeat
    let _ = dec.push(&frames(2)[0]); // half only
    good(&mut dec, 3);
    good(&mut dec, 7); // gap of 3
    let s = *dec.stats();
    let want = DecodeStats {
        frames: 15,
        readings: 4,
        wrong_length: 1,
        unknown_id: 1,
        checksum: 1,
        repeated: 1,
        extended: 1,
        remote: 1,
        error_frame: 0,
        fd: 0,
        incomplete: 1,
        counter_gap: 1,
        lost_readings: 3,
    };
    assert_eq!(s, want);
}

/// A mutation of a good frame.
#[derive(Clone, Debug)]
enum Mutation {
    None,
    /// Flip 1 or 2 bits of the 8 data bytes (CRC-8 0x1D has Hamming distance 3 at this length:
    /// it detects every such error, but not every 3-bit error).
    Flip(Vec<(usize, u8)>),
    Id(u32),
    Len(u8),
    Extended,
    Remote,
    Error,
    Fd,
    Drop,
    Duplicate,
    /// Arbitrary bytes and length on one of our identifiers.
    Garbage(Vec<u8>),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        6 => Just(Mutation::None),
        2 => prop::collection::vec((0usize..8, 0u8..8), 1..=2).prop_map(Mutation::Flip),
        1 => (0u32..0x2000_0000).prop_map(Mutation::Id),
        1 => (0u8..=64).prop_map(Mutation::Len),
        1 => Just(Mutation::Extended),
        1 => Just(Mutation::Remote),
        1 => Just(Mutation::Error),
        1 => Just(Mutation::Fd),
        1 => Just(Mutation::Drop),
        1 => Just(Mutation::Duplicate),
        1 => prop::collection::vec(any::<u8>(), 0..=64).prop_map(Mutation::Garbage),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Arbitrary streams: no panic, the stats add up, and no frame damaged by 1 or 2 bit
    /// flips (or any other structural mutation) ever becomes part of a reading.
    #[test]
    fn fuzz_decoder(
        steps in prop::collection::vec((any::<[u16; 8]>(), 1u8..=3, mutation(), mutation(), any::<bool>()), 1..40),
        start in any::<u8>(),
    ) {
        let w = wire();
        let mut dec = Decoder::new(w);
        let mut sent = Vec::new();
        let mut garbage = false;
        // Counters advance by 1..=3 (a step of 2 or 3 is a lost reading), fewer than 256 in
        // all, so two readings never share a counter and halves cannot legitimately mix.
        let mut counter = start;
        for (raw_counts, inc, ma, mb, swap) in steps {
            counter = counter.wrapping_add(inc);
            let c = raw_counts.map(|x| x & 0x0FFF);
            sent.push((c, counter));
            let fr = w.encode(&c, counter).expect("12-bit");
            let order = if swap { [1, 0] } else { [0, 1] };
            for (h, m) in order.into_iter().zip([ma, mb]) {
                let mut f = fr[h];
                let mut dup = false;
                match m {
                    Mutation::None => {}
                    Mutation::Flip(bits) => {
                        let mut flipped = [0u8; 8];
                        for (byte, bit) in bits { flipped[byte] ^= 1 << bit; }
                        for (d, x) in f.data.iter_mut().zip(flipped) { *d ^= x; }
                    }
                    Mutation::Id(id) => { f.id = id; f.extended = id > 0x7FF; }
                    Mutation::Len(l) => f.len = l,
                    Mutation::Extended => f.extended = true,
                    Mutation::Remote => f.remote = true,
                    Mutation::Error => f.error = true,
                    Mutation::Fd => f.fd = true,
                    Mutation::Drop => continue,
                    Mutation::Duplicate => dup = true,
                    Mutation::Garbage(bytes) => {
                        garbage = true;
                        f = RawFrame::data_frame(f.id, &bytes);
                    }
                }
                for _ in 0..(1 + usize::from(dup)) {
                    let before = *dec.stats();
                    match dec.push(&f) {
                        Ok(Some(r)) => {
                            // A reading is only ever made of frames as encoded (with 1/256
                            // luck a garbage frame can pass CRC-8: skip the check then).
                            if !garbage {
                                prop_assert!(sent.contains(&(r.counts, r.counter)), "forged reading {r:?}");
                            }
                        }
                        Ok(None) => prop_assert!(dec.has_pending()),
                        Err(_) => prop_assert_eq!(dec.stats().dropped(), before.dropped() + 1),
                    }
                    let s = dec.stats();
                    prop_assert_eq!(
                        s.frames,
                        2 * s.readings + s.dropped() + s.incomplete + u64::from(dec.has_pending())
                    );
                    prop_assert!(s.lost_readings >= s.counter_gap);
                }
            }
        }
    }

    /// Arbitrary frames, not derived from good ones.
    #[test]
    fn fuzz_raw_frames(
        frames in prop::collection::vec(
            (0u32..0x800, any::<bool>(), 0u8..=255, prop::array::uniform8(any::<u8>()), any::<[bool; 3]>()),
            1..60)
    ) {
        let mut dec = Decoder::new(wire());
        for (id, ext, len, data, [remote, error, fd]) in frames {
            let mut f = RawFrame::data_frame(id, &data);
            f.id = match id % 4 { 0 => 0x310, 1 => 0x311, _ => id };
            f.extended = ext && id % 7 == 0;
            f.len = if len % 3 == 0 { 8 } else { len };
            f.remote = remote && id % 5 == 0;
            f.error = error && id % 11 == 0;
            f.fd = fd && id % 13 == 0;
            let _ = dec.push(&f);
            let s = dec.stats();
            prop_assert_eq!(
                s.frames,
                2 * s.readings + s.dropped() + s.incomplete + u64::from(dec.has_pending())
            );
        }
    }
}
