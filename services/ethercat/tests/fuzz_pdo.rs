//! Property tests (proptest) of the process-data path of the cycle master: PDO image layout and
//! (de)coding ([`pdo`]), SI <-> count scaling ([`scaling`]), the cycle itself ([`cycle`]) fed with
//! arbitrary commands (NaN, inf, huge, wrong count/mode/cycle) and arbitrary drive inputs
//! (any statusword, position, velocity, bad working counters), and the configuration parser
//! fed with mutations of the shipped drive table.
//!
//! Properties: nothing panics; nothing writes outside its image; the decoded inputs are the
//! bytes at the layout's offsets; every output sent to a drive is within the joint's velocity
//! limit and (CSP) position range; every `JointState` value is finite; a command with a
//! non-finite value is rejected as a whole; every configuration error names the file and key.
//!
//! Case count: proptest's default (256 per property) unless `PROPTEST_CASES` is set; the long
//! run is `PROPTEST_CASES=100000 cargo test --release -p touchplan-ethercat --test fuzz_pdo`
//! (docs/testing.md).

use proptest::prelude::*;
use std::path::Path;
use touchplan_drive::objects::{self, known_bits};
use touchplan_drive::{AxisInputs, AxisOutputs};
use touchplan_drive::{DriveConfig, DriveImage, OperatingMode, PdoEntry, Scaling, parse_drives};
use touchplan_ethercat::cycle::{Cycle, CycleConfig, ExchangeStatus};
use touchplan_ethercat::limits::JointLimits;
use touchplan_ethercat::pdo::ImageLayout;
use touchplan_ipc::{JointCommand, JointState, MAX_JOINTS};

const DRIVES: &str = include_str!("../../../config/ethercat/drives.toml");
const DT: f64 = 0.001;

fn shipped_drive() -> DriveConfig {
    parse_drives(Path::new("drives.toml"), DRIVES).expect("shipped drives")[0].clone()
}

/// The known objects of one side with their sizes.
const OUTPUTS: [u16; 4] = [
    objects::CONTROLWORD,
    objects::MODE,
    objects::TARGET_POSITION,
    objects::TARGET_VELOCITY,
];
const INPUTS: [u16; 5] = [
    objects::STATUSWORD,
    objects::MODE_DISPLAY,
    objects::POSITION_ACTUAL,
    objects::VELOCITY_ACTUAL,
    objects::ERROR_CODE,
];

/// A mapping the configuration validator accepts: a shuffled subset of the known objects (the
/// required ones always in) with their true sizes, and vendor objects of 8/16/32 bits between.
fn valid_entries(
    known: &'static [u16],
    required: [u16; 2],
) -> impl Strategy<Value = Vec<PdoEntry>> {
    (
        prop::collection::vec(any::<bool>(), known.len()),
        prop::collection::vec(
            (
                0x2000u16..0x5FFF,
                0u8..4,
                prop::sample::select(vec![8u8, 16, 32]),
            ),
            0..5,
        ),
        any::<prop::sample::Index>(),
    )
        .prop_map(move |(keep, vendor, seed)| {
            let mut v: Vec<PdoEntry> = known
                .iter()
                .zip(keep)
                .filter(|(i, k)| *k || required.contains(i))
                .map(|(&i, _)| PdoEntry::new(i, 0, known_bits(i).expect("known")))
                .collect();
            v.extend(vendor.into_iter().map(|(i, s, b)| PdoEntry::new(i, s, b)));
            // A deterministic shuffle from the seed.
            let n = v.len();
            let mut s = seed.index(usize::MAX);
            for i in (1..n).rev() {
                v.swap(i, s % (i + 1));
                s = s / (i + 1) + 7;
            }
            v
        })
}

/// Any mapping at all (sizes not multiples of 8, repeated objects, subindex != 0).
fn any_entries() -> impl Strategy<Value = Vec<PdoEntry>> {
    prop::collection::vec(
        (
            prop_oneof![
                prop::sample::select(INPUTS.iter().chain(&OUTPUTS).copied().collect::<Vec<_>>()),
                any::<u16>()
            ],
            prop_oneof![Just(0u8), any::<u8>()],
            any::<u8>(),
        )
            .prop_map(|(i, s, b)| PdoEntry::new(i, s, b)),
        0..20,
    )
}

fn drive_with(outputs: Vec<PdoEntry>, inputs: Vec<PdoEntry>) -> DriveConfig {
    let mut d = shipped_drive();
    d.pdo.outputs = outputs;
    d.pdo.inputs = inputs;
    d
}

fn le(buf: &[u8], at: Option<usize>, n: usize) -> u64 {
    let Some(at) = at else { return 0 };
    let mut v = 0u64;
    for k in 0..n {
        v |= u64::from(buf[at + k]) << (8 * k);
    }
    v
}

fn outputs() -> impl Strategy<Value = AxisOutputs> {
    (any::<u16>(), any::<i8>(), any::<i32>(), any::<i32>()).prop_map(|(c, m, p, v)| AxisOutputs {
        controlword: c,
        mode: m,
        target_position: p,
        target_velocity: v,
        target_torque: 0,
    })
}

proptest! {
    /// Valid mappings: outputs land at the layout's offsets and nowhere else; inputs decode
    /// from the layout's offsets; the configuration validator accepts the mapping.
    #[test]
    fn valid_mapping_round_trip(
        outs in valid_entries(&OUTPUTS, [objects::CONTROLWORD, objects::MODE]),
        ins in valid_entries(&INPUTS, [objects::STATUSWORD, objects::POSITION_ACTUAL]),
        o in outputs(),
        input_bytes in prop::collection::vec(any::<u8>(), 0..80),
    ) {
        let d = drive_with(outs, ins);
        let img = DriveImage::new(&d);
        prop_assert_eq!(img.output_len, d.pdo.output_bytes());
        prop_assert_eq!(img.input_len, d.pdo.input_bytes());

        let mut buf = vec![0xA5u8; img.output_len + 8];
        img.encode_outputs(&o, &mut buf);
        prop_assert!(buf[img.output_len..].iter().all(|&b| b == 0xA5), "wrote past the image");
        prop_assert_eq!(le(&buf, img.controlword, 2) as u16, if img.controlword.is_some() { o.controlword } else { 0 });
        prop_assert_eq!(le(&buf, img.mode, 1) as u8, if img.mode.is_some() { o.mode as u8 } else { 0 });
        prop_assert_eq!(le(&buf, img.target_position, 4) as u32, if img.target_position.is_some() { o.target_position as u32 } else { 0 });
        prop_assert_eq!(le(&buf, img.target_velocity, 4) as u32, if img.target_velocity.is_some() { o.target_velocity as u32 } else { 0 });

        let mut di = AxisInputs::default();
        img.decode_inputs(&input_bytes, &mut di);
        if input_bytes.len() >= img.input_len {
            prop_assert_eq!(di.statusword, le(&input_bytes, img.statusword, 2) as u16);
            prop_assert_eq!(di.position_actual, le(&input_bytes, img.position_actual, 4) as u32 as i32);
            prop_assert_eq!(di.velocity_actual, le(&input_bytes, img.velocity_actual, 4) as u32 as i32);
            prop_assert_eq!(di.mode_display, le(&input_bytes, img.mode_display, 1) as u8 as i8);
            prop_assert_eq!(di.error_code, le(&input_bytes, img.error_code, 2) as u16);
        }
        prop_assert_eq!(di.torque_actual, le(&input_bytes, img.torque_actual, 2) as u16 as i16);

        // The same mapping written as TOML passes the validator.
        let text = DRIVES.replacen("[[drive]]", "[[drive]]\npdo.outputs = OUTS\npdo.inputs = INS", 1);
        let list = |v: &[PdoEntry]| {
            let items: Vec<String> = v
                .iter()
                .map(|e| format!("{{ index = {}, subindex = {}, bits = {} }}", e.index, e.subindex, e.bits))
                .collect();
            format!("[{}]", items.join(", "))
        };
        let text = text.replace("OUTS", &list(&d.pdo.outputs)).replace("INS", &list(&d.pdo.inputs));
        if !DRIVES.contains("pdo") {
            let parsed = parse_drives(Path::new("drives.toml"), &text);
            prop_assert!(parsed.is_ok(), "{:?}", parsed.err());
        }
    }

    /// Arbitrary mappings (also ones the validator refuses) and buffers of any length: no
    /// panic, nothing written past the buffer or the image.
    #[test]
    fn arbitrary_mapping_never_panics(
        outs in any_entries(),
        ins in any_entries(),
        o in outputs(),
        out_len in 0usize..90,
        input_bytes in prop::collection::vec(any::<u8>(), 0..90),
        n_drives in 0usize..20,
    ) {
        let d = drive_with(outs, ins);
        let img = DriveImage::new(&d);
        let mut buf = vec![0x5Au8; out_len];
        img.encode_outputs(&o, &mut buf);
        let mut di = AxisInputs::default();
        img.decode_inputs(&input_bytes, &mut di);
        let drives = vec![d; n_drives];
        let layout = ImageLayout::new(&drives);
        prop_assert_eq!(layout.len(), n_drives.min(MAX_JOINTS));
        prop_assert!(layout.expected_working_counter() <= 3 * MAX_JOINTS as u16);
        let _ = (layout.output_bytes(), layout.input_bytes());
    }

    /// Scaling: any f64 maps to counts without panicking (NaN -> 0, saturated at the i32
    /// range); any count maps back to a finite value; in range, round trips within half a count.
    #[test]
    fn scaling_is_total_and_round_trips(
        cpu in prop_oneof![1e-3f64..1e9, Just(1.0), Just(8344302.68)],
        sign in any::<i8>(),
        offset in -10f64..10.0,
        x in prop_oneof![any::<f64>(), -5f64..5.0],
        c in any::<i32>(),
    ) {
        let s = Scaling::new(cpu, sign, offset);
        let pc = s.position_to_counts(x);
        let vc = s.velocity_to_counts(x);
        if x.is_nan() {
            prop_assert_eq!((pc, vc), (0, 0));
        }
        prop_assert!(s.position_from_counts(c).is_finite());
        prop_assert!(s.velocity_from_counts(c).is_finite());
        let exact = ((x - offset) * cpu).abs() < 2e9 && x.is_finite();
        if exact {
            prop_assert!((s.position_from_counts(pc) - x).abs() <= 0.5 / cpu * (1.0 + 1e-9) + 1e-12 * x.abs().max(1.0));
        }
        if x.is_finite() && (x * cpu).abs() < 2e9 {
            prop_assert!((s.velocity_from_counts(vc) - x).abs() <= 0.5 / cpu * (1.0 + 1e-9) + 1e-12 * x.abs().max(1.0));
        }
    }
}

/// A joint's limits: finite ranges, unbounded (continuous) joints, a point range.
fn limits() -> impl Strategy<Value = JointLimits> {
    (
        prop_oneof![
            3 => (-3f64..3.0, 0f64..4.0).prop_map(|(lo, w)| (lo, lo + w)),
            1 => Just((f64::NEG_INFINITY, f64::INFINITY)),
            1 => (-1f64..1.0).prop_map(|x| (x, x)),
        ],
        prop_oneof![1e-3f64..10.0, Just(1e-6), Just(1e3)],
    )
        .prop_map(|((lower, upper), max_velocity)| JointLimits {
            lower,
            upper,
            max_velocity,
        })
}

fn nasty() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -5f64..5.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e308),
        1 => Just(-1e308),
        1 => any::<f64>(),
        1 => Just(5e-324),
    ]
}

/// A command of a step: (cycle offset from k, count (u32::MAX = the right one), mode,
/// velocities, positions).
type Cmd = (i64, u32, u32, Vec<f64>, Vec<f64>);

#[derive(Clone, Debug)]
struct Step {
    /// None: no command this tick.
    cmd: Option<Cmd>,
    /// Drive inputs: emulate a CiA 402 drive following the controlword, or random words.
    emulate: bool,
    words: Vec<(u16, i32, i32)>,
    wc_ok: bool,
    powered: bool,
}

fn step() -> impl Strategy<Value = Step> {
    (
        prop::option::weighted(
            0.8,
            (
                prop_oneof![6 => Just(-1i64), 1 => -3i64..3],
                prop_oneof![8 => Just(u32::MAX), 1 => any::<u32>()],
                prop_oneof![
                    4 => Just(JointCommand::VELOCITY),
                    4 => Just(JointCommand::POSITION),
                    1 => any::<u32>()
                ],
                prop::collection::vec(nasty(), MAX_JOINTS),
                prop::collection::vec(nasty(), MAX_JOINTS),
            ),
        ),
        prop::bool::weighted(0.8),
        prop::collection::vec((any::<u16>(), any::<i32>(), any::<i32>()), MAX_JOINTS),
        prop::bool::weighted(0.9),
        prop::bool::weighted(0.9),
    )
        .prop_map(|(cmd, emulate, words, wc_ok, powered)| Step {
            cmd,
            emulate,
            words,
            wc_ok,
            powered,
        })
}

fn emulate(statusword: u16, cw: u16) -> u16 {
    match (statusword, cw & 0x8F) {
        (_, 0x0000) => 0x0250,
        (0x0250, 0x0006) | (0x0040, 0x0006) => 0x0231,
        (0x0231, 0x0007) => 0x0233,
        (0x0233, 0x000F) | (0x0237, 0x000F) => 0x0237,
        (_, 0x0080) => 0x0250,
        (s, _) => s,
    }
}

proptest! {
    /// The cycle with arbitrary commands and drive inputs: no panic, every drive output within
    /// the joint's limits, every JointState value finite, non-finite commands rejected whole.
    #[test]
    fn cycle_outputs_stay_finite_and_within_limits(
        n in 1usize..=MAX_JOINTS,
        csp in any::<bool>(),
        lim in prop::collection::vec(limits(), MAX_JOINTS),
        cpu in prop::collection::vec(prop_oneof![1e2f64..1e7, Just(8344302.68)], MAX_JOINTS),
        signs in prop::collection::vec(any::<bool>(), MAX_JOINTS),
        offsets in prop::collection::vec(-1f64..1.0, MAX_JOINTS),
        miss_limit in 1u32..6,
        hold_ramp_s in prop_oneof![Just(DT), 0.001f64..2.0],
        steps in prop::collection::vec(step(), 1..120),
    ) {
        let mode = if csp { OperatingMode::Csp } else { OperatingMode::Csv };
        let scaling: Vec<Scaling> = (0..n)
            .map(|i| Scaling::new(cpu[i], if signs[i] { 1 } else { -1 }, offsets[i]))
            .collect();
        let cfg = CycleConfig {
            mode,
            dt: DT,
            miss_limit,
            bus_lost_ns: 100_000_000,
            hold_ramp_s,
            fault_reset_retries: 3,
            limits: lim[..n].to_vec(),
            scaling: scaling.clone(),
            torque: vec![None; n],
        };
        let mut cycle = Cycle::new(&cfg).expect("valid parameters");
        let mut out = [AxisOutputs::default(); MAX_JOINTS];
        let mut inputs = [AxisInputs::default(); MAX_JOINTS];
        for (k, st) in steps.iter().enumerate() {
            let k = k as u64 + 1;
            let cmd = st.cmd.as_ref().map(|(dc, count, m, v, p)| {
                let mut c = JointCommand::default();
                c.header.cycle = (k as i64 + dc).max(0) as u64;
                c.count = if *count == u32::MAX { n as u32 } else { *count };
                c.mode = *m;
                c.velocity.copy_from_slice(v);
                c.position.copy_from_slice(p);
                c
            });
            cycle.prepare(k, cmd.as_ref(), &mut out);
            if let Some(c) = &cmd {
                let used = c.velocity[..n].iter().chain(if csp && c.mode == JointCommand::POSITION { &c.position[..n] } else { &[][..] });
                let finite = used.clone().all(|x| x.is_finite());
                let well_formed = c.count as usize == n
                    && (c.mode == JointCommand::VELOCITY || c.mode == JointCommand::POSITION);
                prop_assert_eq!(cycle.rejected_last(), !(finite && well_formed), "{:?}", c);
            }
            for i in 0..n {
                let v = cycle.applied_velocity()[i];
                let l = lim[i];
                prop_assert!(v.is_finite() && v.abs() <= l.max_velocity * (1.0 + 1e-12), "drive {i}: applied {v}, limit {l:?}");
                let sent = scaling[i].velocity_from_counts(out[i].target_velocity);
                prop_assert!(sent.abs() <= l.max_velocity + scaling[i].resolution(), "drive {i}: sent {sent} > {l:?}");
                if csp && cycle.drive_state(i) == touchplan_drive::DriveState::OperationEnabled && l.lower.is_finite() {
                    let p = scaling[i].position_from_counts(out[i].target_position);
                    let r = scaling[i].resolution();
                    // The CSP reference of an enabled drive never leaves the range.
                    prop_assert!(
                        p >= l.lower - r && p <= l.upper + r,
                        "drive {i}: CSP target {p} outside {l:?}"
                    );
                }
                prop_assert_eq!(out[i].mode, mode.code());
            }
            for i in 0..n {
                let (w, p, v) = st.words[i];
                inputs[i] = if st.emulate {
                    let sw = emulate(inputs[i].statusword, out[i].controlword);
                    AxisInputs {
                        statusword: sw,
                        mode_display: mode.code(),
                        position_actual: if csp { out[i].target_position } else {
                            inputs[i].position_actual.wrapping_add(out[i].target_velocity / 1000)
                        },
                        velocity_actual: out[i].target_velocity,
                        ..Default::default()
                    }
                } else {
                    AxisInputs { statusword: w, position_actual: p, velocity_actual: v, ..Default::default() }
                };
            }
            let js: JointState = cycle.finish(
                k,
                k * 1_000_000,
                &inputs[..n],
                ExchangeStatus { working_counter_ok: st.wc_ok, powered: st.powered },
            );
            prop_assert_eq!(js.count as usize, n);
            prop_assert_eq!(js.header.cycle, k);
            prop_assert!(js.position.iter().chain(&js.velocity).all(|x| x.is_finite()), "{js:?}");
            let _ = cycle.stage_state();
        }
    }

    /// Cycle parameters of any kind: `Cycle::new` refuses what it cannot run, and what it
    /// accepts runs without panicking (NaN limits, zero velocity limits, NaN dt, ...).
    #[test]
    fn cycle_parameters_are_checked(
        n in 0usize..=MAX_JOINTS + 1,
        csp in any::<bool>(),
        lower in nasty(),
        upper in nasty(),
        max_velocity in nasty(),
        dt in nasty(),
        hold_ramp_s in nasty(),
        miss_limit in 0u32..3,
        v in nasty(),
        p in nasty(),
    ) {
        let cfg = CycleConfig {
            mode: if csp { OperatingMode::Csp } else { OperatingMode::Csv },
            dt,
            miss_limit,
            bus_lost_ns: 100_000_000,
            hold_ramp_s,
            fault_reset_retries: 1,
            limits: vec![JointLimits { lower, upper, max_velocity }; n],
            scaling: vec![Scaling::new(1e5, 1, 0.0); n],
            torque: vec![None; n],
        };
        let Ok(mut cycle) = Cycle::new(&cfg) else { return Ok(()); };
        let mut out = [AxisOutputs::default(); MAX_JOINTS];
        let mut inputs = [AxisInputs::default(); MAX_JOINTS];
        for k in 1..40u64 {
            let mut c = JointCommand { count: n as u32, mode: if k % 2 == 0 { JointCommand::POSITION } else { JointCommand::VELOCITY }, ..Default::default() };
            c.header.cycle = k - 1;
            c.velocity = [v; MAX_JOINTS];
            c.position = [p; MAX_JOINTS];
            cycle.prepare(k, Some(&c), &mut out);
            for i in 0..n {
                inputs[i].statusword = emulate(inputs[i].statusword, out[i].controlword);
                inputs[i].position_actual = out[i].target_position;
                prop_assert!(cycle.applied_velocity()[i].is_finite());
            }
            let js = cycle.finish(k, 0, &inputs[..n], ExchangeStatus { working_counter_ok: true, powered: true });
            prop_assert!(js.position.iter().all(|x| x.is_finite()));
        }
    }
}

/// One mutation of a TOML text.
#[derive(Clone, Debug)]
enum TomlMutation {
    Value(usize, String),
    DeleteLine(usize),
    RenameKey(usize, String),
    Truncate(f64),
}

fn toml_mutation() -> impl Strategy<Value = TomlMutation> {
    let idx = || any::<prop::sample::Index>().prop_map(|i| i.index(1 << 16));
    prop_oneof![
        4 => (idx(), prop_oneof![
            prop::sample::select(vec![
                "nan", "inf", "-inf", "-1", "0", "0.0", "1e309", "\"x\"", "[]", "2", "-2",
                "65536", "-1.0", "6553.6", "99", "\"joint1\"", "{}", "[{ index = 0x6040, bits = 8 }]",
                "true", "",
            ]).prop_map(str::to_string),
            any::<f64>().prop_map(|x| format!("{x:?}")),
            any::<i64>().prop_map(|x| x.to_string()),
        ]).prop_map(|(i, v)| TomlMutation::Value(i, v)),
        1 => idx().prop_map(TomlMutation::DeleteLine),
        1 => (idx(), "[a-z_]{1,12}").prop_map(|(i, k)| TomlMutation::RenameKey(i, k)),
        1 => (0.0f64..1.0).prop_map(TomlMutation::Truncate),
    ]
}

fn apply(text: &str, m: &TomlMutation) -> String {
    let mut out: Vec<String> = text.lines().map(str::to_string).collect();
    let kv: Vec<usize> = out
        .iter()
        .enumerate()
        .filter(|(_, l)| !l.trim_start().starts_with(['#', '[']) && l.contains('='))
        .map(|(i, _)| i)
        .collect();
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
        TomlMutation::Truncate(f) => {
            let j = out.join("\n");
            let mut cut = (j.len() as f64 * f) as usize;
            while !j.is_char_boundary(cut) {
                cut -= 1;
            }
            return j[..cut].to_string();
        }
        _ => {}
    }
    out.join("\n")
}

proptest! {
    /// Mutated drive tables: no panic; errors name the file and, for a value, the key; a table
    /// that still loads has usable scalings.
    #[test]
    fn drive_table_mutations(ms in prop::collection::vec(toml_mutation(), 1..4)) {
        let mut text = DRIVES.to_string();
        for m in &ms {
            text = apply(&text, m);
        }
        match parse_drives(Path::new("fuzz/drives.toml"), &text) {
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.starts_with("fuzz/drives.toml: "), "{msg}");
            }
            Ok(drives) => {
                prop_assert!(!drives.is_empty() && drives.len() <= MAX_JOINTS);
                for d in &drives {
                    let s = d.scaling();
                    prop_assert!(s.position_from_counts(i32::MAX).is_finite(), "{d:?}");
                    prop_assert!(s.resolution().is_finite() && s.resolution() > 0.0, "{d:?}");
                    let img = DriveImage::new(d);
                    prop_assert!(img.controlword.is_some() && img.statusword.is_some());
                }
            }
        }
    }
}

/// Regression (found by `cycle_parameters_are_checked`): a NaN position limit was accepted by
/// `Cycle::new` (`lower > upper` is false for NaN) and panicked in `f64::clamp` in CSP.
#[test]
fn nan_limits_are_refused() {
    for (lower, upper) in [(f64::NAN, 1.0), (-1.0, f64::NAN), (f64::NAN, f64::NAN)] {
        let cfg = CycleConfig {
            mode: OperatingMode::Csp,
            dt: DT,
            miss_limit: 3,
            bus_lost_ns: 100_000_000,
            hold_ramp_s: 0.1,
            fault_reset_retries: 1,
            limits: vec![JointLimits {
                lower,
                upper,
                max_velocity: 1.0,
            }],
            scaling: vec![Scaling::new(1e5, 1, 0.0)],
            torque: vec![None; 1],
        };
        assert!(
            Cycle::new(&cfg).is_err(),
            "limits {lower}..{upper} accepted"
        );
    }
}

/// Regression (found by `drive_table_mutations`): a subnormal `counts_per_unit` passed the
/// check (`finite and > 0`) and turned large encoder counts into an infinite joint position.
#[test]
fn a_tiny_counts_per_unit_is_refused() {
    let text = DRIVES.replacen("counts_per_unit = ", "counts_per_unit = 8.85e-309 #", 1);
    let e = parse_drives(Path::new("drives.toml"), &text).expect_err("subnormal factor accepted");
    let msg = e.to_string();
    assert!(
        msg.contains("drives.toml") && msg.contains("drive[0].counts_per_unit"),
        "{msg}"
    );
}
