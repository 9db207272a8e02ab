//! The filter design and the filter itself against scipy (reference vectors written by
//! `tests/oracle/gen_scipy.py`; CI has no Python, so the JSON is committed).

use std::collections::BTreeMap;

use serde::Deserialize;
use touchplan_filter::{FilterKind, FilterSpec, Sos, SosFilter};

const REFERENCE: &str = include_str!("oracle/scipy_reference.json");

#[derive(Deserialize)]
struct Reference {
    scipy_version: String,
    n_samples: usize,
    inputs: BTreeMap<String, Vec<f64>>,
    filters: Vec<FilterRef>,
    sweep: Vec<SweepRef>,
}

#[derive(Deserialize)]
struct FilterRef {
    kind: String,
    order: usize,
    cutoff_hz: f64,
    sample_rate_hz: f64,
    sos: Vec<[f64; 6]>,
    zi: Vec<[f64; 2]>,
    freqz_hz: Vec<f64>,
    freqz_abs: Vec<f64>,
    outputs: BTreeMap<String, Vec<f64>>,
    outputs_steady_state: BTreeMap<String, Vec<f64>>,
}

#[derive(Deserialize)]
struct SweepRef {
    kind: String,
    order: usize,
    cutoff_hz: f64,
    sample_rate_hz: f64,
    sos: Vec<[f64; 6]>,
}

fn reference() -> Reference {
    serde_json::from_str(REFERENCE).expect("reference JSON parses")
}

fn kind(name: &str) -> FilterKind {
    match name {
        "butter" => FilterKind::Butterworth,
        "bessel" => FilterKind::Bessel,
        other => panic!("unknown kind {other}"),
    }
}

fn design(kind_name: &str, order: usize, cutoff_hz: f64, fs: f64) -> Sos {
    FilterSpec::new(kind(kind_name), order, cutoff_hz, fs)
        .design()
        .expect("reference parameters are valid")
}

/// Coefficients equal to `rel` relative to the largest coefficient of the same polynomial
/// (b or a) of the section: a zero in scipy must be (nearly) zero here.
fn assert_sos_close(label: &str, ours: &Sos, theirs: &[[f64; 6]], rel: f64) {
    assert_eq!(ours.len(), theirs.len(), "{label}: section count");
    for (i, (a, b)) in ours.sections().iter().zip(theirs).enumerate() {
        for half in [0..3, 3..6] {
            let scale = b[half.clone()].iter().fold(0.0_f64, |m, c| m.max(c.abs()));
            for j in half {
                let err = (a[j] - b[j]).abs();
                assert!(
                    err <= rel * scale,
                    "{label}: section {i} coefficient {j}: ours {:e} scipy {:e} (rel {:e})",
                    a[j],
                    b[j],
                    err / scale
                );
            }
        }
    }
}

#[test]
fn reference_is_complete() {
    let r = reference();
    assert!(!r.scipy_version.is_empty());
    assert_eq!(r.filters.len(), 4);
    assert_eq!(r.sweep.len(), 2 * 16 * 4);
    for name in ["step", "impulse", "noise", "chirp"] {
        assert_eq!(r.inputs[name].len(), r.n_samples, "{name}");
    }
}

#[test]
fn coefficients_match_scipy() {
    let r = reference();
    for f in &r.filters {
        let label = format!(
            "{}({}, {}, fs={})",
            f.kind, f.order, f.cutoff_hz, f.sample_rate_hz
        );
        let sos = design(&f.kind, f.order, f.cutoff_hz, f.sample_rate_hz);
        assert_sos_close(&label, &sos, &f.sos, 1e-12);
    }
}

#[test]
fn paper_filter_has_the_measured_shape() {
    // FACTS.md: 4 sections, pole radii 0.9402, 0.9491, 0.9657, 0.9878.
    let sos = Sos::butterworth(8, 10.0, 1000.0).expect("valid");
    assert_eq!(sos.len(), 4);
    let radii: Vec<f64> = sos.sections().iter().map(|s| s[5].sqrt()).collect();
    for (r, expect) in radii.iter().zip([0.9402, 0.9491, 0.9657, 0.9878]) {
        assert!((r - expect).abs() < 5e-5, "radius {r} vs {expect}");
    }
}

#[test]
fn design_sweep_matches_scipy_ordering_and_pairing() {
    let r = reference();
    for s in &r.sweep {
        let label = format!(
            "{}({}, {}, fs={})",
            s.kind, s.order, s.cutoff_hz, s.sample_rate_hz
        );
        let sos = design(&s.kind, s.order, s.cutoff_hz, s.sample_rate_hz);
        // Butterworth poles are closed-form; Bessel poles come from a root search in both
        // (different methods), polished to the last few ulps here: measured worst 2.5e-15.
        let rel = 1e-12;
        assert_sos_close(&label, &sos, &s.sos, rel);
    }
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn outputs_match_sosfilt() {
    let r = reference();
    for f in &r.filters {
        let sos = design(&f.kind, f.order, f.cutoff_hz, f.sample_rate_hz);
        for (name, x) in &r.inputs {
            let mut filt = SosFilter::new(sos);
            let y: Vec<f64> = x.iter().map(|&v| filt.step(v)).collect();
            let err = max_abs_diff(&y, &f.outputs[name]);
            assert!(
                err < 1e-10,
                "{} {}: {name}: max error {err:e}",
                f.kind,
                f.order
            );
            // With scipy's own coefficients the arithmetic is the same as sosfilt's.
            let theirs = Sos::from_sections(&f.sos).expect("scipy's sections are valid");
            let mut filt = SosFilter::new(theirs);
            let y: Vec<f64> = x.iter().map(|&v| filt.step(v)).collect();
            assert_eq!(
                max_abs_diff(&y, &f.outputs[name]),
                0.0,
                "{} {}: {name}: not bit-identical with scipy's coefficients",
                f.kind,
                f.order
            );
        }
    }
}

#[test]
fn steady_state_start_matches_sosfilt_zi() {
    let r = reference();
    for f in &r.filters {
        let sos = design(&f.kind, f.order, f.cutoff_hz, f.sample_rate_hz);
        let zi = sos.steady_state_zi();
        for (i, (a, b)) in zi.iter().zip(&f.zi).enumerate() {
            for j in 0..2 {
                assert!(
                    (a[j] - b[j]).abs() <= 1e-12 * b[j].abs().max(1e-3),
                    "{} {}: zi[{i}][{j}] ours {:e} scipy {:e}",
                    f.kind,
                    f.order,
                    a[j],
                    b[j]
                );
            }
        }
        for (name, x) in &r.inputs {
            let mut filt = SosFilter::new(sos);
            filt.reset_to_steady_state(x[0]);
            let y: Vec<f64> = x.iter().map(|&v| filt.step(v)).collect();
            let err = max_abs_diff(&y, &f.outputs_steady_state[name]);
            assert!(
                err < 1e-10,
                "{} {}: {name}: max error {err:e}",
                f.kind,
                f.order
            );
        }
        // The step with a steady-state start has no transient at all.
        let step = &f.outputs_steady_state["step"];
        assert!(step.iter().all(|y| (y - 1.0).abs() < 1e-9));
    }
}

#[test]
fn frequency_response_matches_sosfreqz() {
    let r = reference();
    for f in &r.filters {
        let sos = design(&f.kind, f.order, f.cutoff_hz, f.sample_rate_hz);
        for (hz, expect) in f.freqz_hz.iter().zip(&f.freqz_abs) {
            let ours = sos.magnitude_at(*hz, f.sample_rate_hz);
            assert!(
                (ours - expect).abs() <= 1e-10 * expect.max(1e-12),
                "{} {} at {hz} Hz: ours {ours:e} scipy {expect:e}",
                f.kind,
                f.order
            );
        }
    }
    // Butterworth: -3.01 dB at the cutoff whatever the order; order 8 at 50 Hz is far down.
    let paper = Sos::butterworth(8, 10.0, 1000.0).expect("valid");
    let db = |m: f64| 20.0 * m.log10();
    assert!((db(paper.magnitude_at(10.0, 1000.0)) + 3.0103).abs() < 1e-3);
    let at_50 = db(paper.magnitude_at(50.0, 1000.0));
    assert!(at_50 < -100.0, "{at_50} dB at 50 Hz");
}

#[test]
fn paper_filter_step_response() {
    // FACTS.md: overshoot 16.4%, 2% settling 256 ms.
    let mut f = SosFilter::new(Sos::butterworth(8, 10.0, 1000.0).expect("valid"));
    let y: Vec<f64> = (0..2000).map(|_| f.step(1.0)).collect();
    let peak = y.iter().cloned().fold(f64::MIN, f64::max);
    let overshoot = (peak - 1.0) * 100.0;
    assert!((overshoot - 16.4).abs() < 0.05, "overshoot {overshoot}%");
    let last_outside = y
        .iter()
        .rposition(|v| (v - 1.0).abs() > 0.02)
        .expect("the response starts at 0");
    let settling_ms = (last_outside + 1) as f64;
    assert!(
        (settling_ms - 256.0).abs() <= 2.0,
        "settling {settling_ms} ms"
    );
    // Group delay at DC: the first moment of the impulse response.
    let mut g = SosFilter::new(Sos::butterworth(8, 10.0, 1000.0).expect("valid"));
    let h: Vec<f64> = (0..4000)
        .map(|i| g.step(if i == 0 { 1.0 } else { 0.0 }))
        .collect();
    let delay_ms =
        h.iter().enumerate().map(|(i, v)| i as f64 * v).sum::<f64>() / h.iter().sum::<f64>();
    assert!((delay_ms - 81.6).abs() < 0.1, "group delay {delay_ms} ms");
}
