//! Digital low-pass design: analog prototype -> pre-warped bilinear transform -> second-order
//! sections, the same steps and the same section ordering/pairing as scipy's
//! `butter(..., output='sos')` and `bessel(..., output='sos')` (`zpk2sos`, `pairing='nearest'`,
//! gain in the first section).
//!
//! Runs once at start-up; nothing here is on the 1 ms path. All buffers are fixed-size arrays
//! (at most [`MAX_ORDER`] poles), so designing allocates nothing either.

use std::f64::consts::PI;

use nalgebra::Complex;
use serde::{Deserialize, Serialize};

use crate::sos::{MAX_ORDER, MAX_SECTIONS, Sos};

type C64 = Complex<f64>;

/// The analog prototype of a low-pass filter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FilterKind {
    /// Maximally flat magnitude (scipy `butter`). The paper's choice (Sec. IV-E.5).
    Butterworth,
    /// Maximally flat group delay (scipy `bessel` with its default `norm='phase'`: the
    /// asymptotes match the Butterworth filter of the same order and cutoff). No step overshoot
    /// to speak of, a gentler roll-off.
    Bessel,
}

impl std::fmt::Display for FilterKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Butterworth => "butterworth",
            Self::Bessel => "bessel",
        })
    }
}

/// Why a filter could not be designed. Each message starts with the parameter at fault.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DesignError {
    /// The order is outside `1..=MAX_ORDER`.
    #[error("order: must be 1..={max}, got {order}", max = MAX_ORDER)]
    Order {
        /// The order asked for.
        order: usize,
    },
    /// The sample rate is not finite and positive.
    #[error("sample_rate_hz: must be finite and > 0, got {sample_rate_hz}")]
    SampleRate {
        /// The sample rate asked for.
        sample_rate_hz: f64,
    },
    /// The cutoff is not finite or not strictly between 0 and the Nyquist frequency.
    #[error(
        "cutoff_hz: must be finite and 0 < cutoff_hz < sample_rate_hz / 2 = {nyquist_hz} Hz, got {cutoff_hz}"
    )]
    Cutoff {
        /// The cutoff asked for.
        cutoff_hz: f64,
        /// Half the sample rate.
        nyquist_hz: f64,
    },
    /// The root search for the Bessel prototype's poles did not converge (not seen for any
    /// order `1..=16`; kept so that a numerical failure is an error, not a bad filter).
    #[error("order: Bessel prototype pole search did not converge for order {order}")]
    BesselPoles {
        /// The order asked for.
        order: usize,
    },
}

impl DesignError {
    /// The name of the parameter at fault (`order`, `cutoff_hz`, `sample_rate_hz`), as used in
    /// configuration files.
    pub fn parameter(&self) -> &'static str {
        match self {
            Self::Order { .. } | Self::BesselPoles { .. } => "order",
            Self::SampleRate { .. } => "sample_rate_hz",
            Self::Cutoff { .. } => "cutoff_hz",
        }
    }
}

/// What to design: a low-pass filter of one kind, order and cutoff at one sample rate.
///
/// ```
/// use touchplan_filter::{FilterKind, FilterSpec};
///
/// let sos = FilterSpec::new(FilterKind::Butterworth, 8, 10.0, 1000.0).design()?;
/// assert_eq!(sos.len(), 4);
/// # Ok::<(), touchplan_filter::DesignError>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterSpec {
    /// Prototype.
    pub kind: FilterKind,
    /// Filter order, `1..=16`.
    pub order: usize,
    /// -3 dB frequency for Butterworth; the phase-normalised corner for Bessel (Hz).
    pub cutoff_hz: f64,
    /// Sample rate (Hz).
    pub sample_rate_hz: f64,
}

impl FilterSpec {
    /// A spec from its four parameters (not checked until [`FilterSpec::validate`] or
    /// [`FilterSpec::design`]).
    pub fn new(kind: FilterKind, order: usize, cutoff_hz: f64, sample_rate_hz: f64) -> Self {
        Self {
            kind,
            order,
            cutoff_hz,
            sample_rate_hz,
        }
    }

    /// The paper's filter (Sec. IV-E.5): Butterworth, order 8, 10 Hz, at 1 kHz.
    pub fn paper() -> Self {
        Self::new(FilterKind::Butterworth, 8, 10.0, 1000.0)
    }

    /// Checks the parameters: order `1..=16`, sample rate finite and positive,
    /// `0 < cutoff < sample_rate / 2`, finite.
    pub fn validate(&self) -> Result<(), DesignError> {
        if !(1..=MAX_ORDER).contains(&self.order) {
            return Err(DesignError::Order { order: self.order });
        }
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(DesignError::SampleRate {
                sample_rate_hz: self.sample_rate_hz,
            });
        }
        let nyquist_hz = self.sample_rate_hz / 2.0;
        if !(self.cutoff_hz.is_finite() && self.cutoff_hz > 0.0 && self.cutoff_hz < nyquist_hz) {
            return Err(DesignError::Cutoff {
                cutoff_hz: self.cutoff_hz,
                nyquist_hz,
            });
        }
        Ok(())
    }

    /// Designs the filter as second-order sections, like scipy's
    /// `butter/bessel(order, cutoff_hz, fs=sample_rate_hz, output='sos')`.
    pub fn design(&self) -> Result<Sos, DesignError> {
        self.validate()?;
        let n = self.order;

        // Analog prototype poles (cutoff 1 rad/s), no finite zeros, gain 1.
        let mut poles = [C64::new(0.0, 0.0); MAX_ORDER];
        match self.kind {
            FilterKind::Butterworth => butterworth_poles(n, &mut poles),
            FilterKind::Bessel => bessel_poles(n, &mut poles)?,
        }

        // Pre-warp the cutoff (scipy normalises to fs = 2 first, so do the same operations).
        let wn = self.cutoff_hz / (self.sample_rate_hz / 2.0);
        let fs = 2.0;
        let warped = 2.0 * fs * (PI * wn / fs).tan();

        // lp2lp_zpk: scale the poles; k_lp = warped^degree (no zeros, so degree = n).
        let mut k = warped.powi(n as i32);
        for p in poles.iter_mut().take(n) {
            *p *= warped;
        }

        // bilinear_zpk with fs = 2: p_z = (4 + p) / (4 - p); the n zeros at infinity go to -1.
        let fs2 = 2.0 * fs;
        let mut denom = C64::new(1.0, 0.0);
        for p in poles.iter_mut().take(n) {
            denom *= C64::new(fs2, 0.0) - *p;
            *p = cdiv(C64::new(fs2, 0.0) + *p, C64::new(fs2, 0.0) - *p);
        }
        k *= cdiv(C64::new(1.0, 0.0), denom).re;

        Ok(zpk2sos_lowpass(&poles[..n], k))
    }
}

/// Butterworth prototype poles in scipy's order: `-exp(i*pi*m/(2n))`, `m = -n+1, -n+3, ..., n-1`.
fn butterworth_poles(n: usize, out: &mut [C64; MAX_ORDER]) {
    for (j, p) in out.iter_mut().take(n).enumerate() {
        let m = -(n as f64) + 1.0 + 2.0 * j as f64;
        let theta = PI * m / (2.0 * n as f64);
        // -exp(i theta), with m = 0 giving exactly -1 (a real pole).
        *p = -C64::new(theta.cos(), theta.sin());
    }
}

/// Bessel prototype poles with scipy's default `norm='phase'`: the roots of the reverse Bessel
/// polynomial, scaled by `a_last^(-1/n)` where `a_last = (2n)! / (2^n n!)` is its constant term.
///
/// Found directly as the roots of the normalised polynomial `theta_n(alpha s) / alpha^n`
/// (`alpha = a_last^(1/n)`), which is monic with constant term 1 and roots of modulus about 1:
/// Aberth-Ehrlich iteration, then Newton polishing.
fn bessel_poles(n: usize, out: &mut [C64; MAX_ORDER]) -> Result<(), DesignError> {
    // Reverse Bessel polynomial: theta_n(s) = sum_k c_k s^k, c_k = (2n-k)! / (2^(n-k) k! (n-k)!).
    // Exact integers (u128 holds 32!/16!), rounded once to f64.
    let mut exact = [0_u128; MAX_ORDER + 1];
    for (k, ck) in exact.iter_mut().enumerate().take(n + 1) {
        // (2n-k)! / (n-k)! = product of (n-k+1 ..= 2n-k)
        let mut num: u128 = 1;
        for f in (n - k + 1)..=(2 * n - k) {
            num *= f as u128;
        }
        let mut den: u128 = 1 << (n - k);
        for f in 1..=k {
            den *= f as u128;
        }
        *ck = num / den;
    }
    let mut c = [0.0_f64; MAX_ORDER + 1];
    let mut c_dd = [Dd::ZERO; MAX_ORDER + 1];
    for k in 0..=n {
        c[k] = exact[k] as f64;
        c_dd[k] = Dd::from_u128(exact[k]);
    }
    let a_last = c[0];
    // scipy: p *= 10**(-log10(a_last)/n)
    let scale = 10f64.powf(-a_last.log10() / n as f64);
    let alpha = 1.0 / scale;
    // Normalised monic polynomial d(s) = theta(alpha s) / alpha^n, coefficients low -> high.
    let mut d = [0.0_f64; MAX_ORDER + 1];
    for k in 0..=n {
        d[k] = c[k] * alpha.powi(k as i32 - n as i32);
    }
    d[n] = 1.0;

    let roots = &mut out[..n];
    // Starting points: Campos-Calderon (2011) approximations of the zeros x_k of the ordinary
    // Bessel polynomial (what scipy starts from too); the poles are 1/x_k, scaled.
    let nf = n as f64;
    if n == 1 {
        roots[0] = C64::new(-scale, 0.0);
    } else {
        let s = 2.0 * nf.powi(2) - 3.0 * nf.powi(4) + nf.powi(5);
        let b3 = (16.0 - 8.0 * nf) / s;
        let b2 = (-24.0 - 12.0 * nf + 12.0 * nf.powi(2)) / s;
        let b1 = (8.0 + 24.0 * nf - 12.0 * nf.powi(2) - 2.0 * nf.powi(3)) / s;
        let b0 = (-6.0 * nf + 5.0 * nf.powi(3) - nf.powi(4)) / s;
        let r = 2.0 * nf.powi(2) + nf.powi(3);
        let a1 = (-6.0 - 6.0 * nf) / r;
        let a2 = 6.0 / r;
        for (j, root) in roots.iter_mut().enumerate() {
            let k = (j + 1) as f64;
            let x = C64::new(
                a1 * k + a2 * k * k,
                b0 * k + b1 * k * k + b2 * k.powi(3) + b3 * k.powi(4),
            );
            *root = cdiv(C64::new(scale, 0.0), x);
        }
    }
    for _ in 0..500 {
        let mut max_step = 0.0_f64;
        for i in 0..n {
            let (pv, dv) = horner(&d[..=n], roots[i]);
            let ratio = cdiv(pv, dv);
            let mut repulsion = C64::new(0.0, 0.0);
            for (j, rj) in roots.iter().enumerate() {
                if j != i {
                    repulsion += cdiv(C64::new(1.0, 0.0), roots[i] - *rj);
                }
            }
            let step = cdiv(ratio, C64::new(1.0, 0.0) - ratio * repulsion);
            roots[i] -= step;
            max_step = max_step.max(step.norm());
        }
        if !roots.iter().all(|r| r.re.is_finite() && r.im.is_finite()) {
            return Err(DesignError::BesselPoles { order: n });
        }
        // Only a starting point for the polishing below: f64 evaluation stalls near 1e-10
        // for the high orders.
        if max_step <= 1e-12 {
            break;
        }
    }
    // Polish: Newton on the unscaled polynomial with its exact integer coefficients, evaluated
    // in double-double arithmetic. In plain f64 the clustered poles near the real axis of the
    // high orders come out only to about 1e-9 (poor conditioning); this gets them to the last
    // few ulps, like scipy's.
    for r in roots.iter_mut() {
        let mut s = *r * alpha;
        let mut last_step = f64::INFINITY;
        for _ in 0..8 {
            let v = horner_dd(&c_dd[..=n], s);
            let (_, dv) = horner(&c[..=n], s);
            if dv.norm() == 0.0 {
                break;
            }
            let step = cdiv(v, dv);
            s -= step;
            last_step = step.norm();
            if last_step <= 1e-15 * s.norm() {
                break;
            }
        }
        if !(last_step <= 1e-13 * s.norm() && s.re.is_finite() && s.im.is_finite()) {
            return Err(DesignError::BesselPoles { order: n });
        }
        *r = s * scale;
    }
    // Make conjugate pairs exact and real roots exactly real: keep the upper-half roots and
    // the real one, and rebuild the lower half as their conjugates.
    let tol = 1e-9;
    let mut upper = [C64::new(0.0, 0.0); MAX_ORDER];
    let mut n_upper = 0;
    let mut real = None;
    for r in roots.iter() {
        if r.im > tol * r.norm() {
            upper[n_upper] = *r;
            n_upper += 1;
        } else if r.im.abs() <= tol * r.norm() {
            if real.is_some() {
                return Err(DesignError::BesselPoles { order: n });
            }
            real = Some(r.re);
        }
    }
    if n_upper != n / 2 || real.is_some() != (n % 2 == 1) {
        return Err(DesignError::BesselPoles { order: n });
    }
    let mut k = 0;
    for u in &upper[..n_upper] {
        roots[k] = *u;
        roots[k + 1] = u.conj();
        k += 2;
    }
    if let Some(re) = real {
        roots[k] = C64::new(re, 0.0);
    }
    Ok(())
}

/// A double-double number `hi + lo` (about 106 bits), for evaluating a polynomial near its
/// roots without losing them to cancellation.
#[derive(Clone, Copy, Debug)]
struct Dd {
    hi: f64,
    lo: f64,
}

impl Dd {
    const ZERO: Self = Self { hi: 0.0, lo: 0.0 };

    fn from_f64(x: f64) -> Self {
        Self { hi: x, lo: 0.0 }
    }

    /// Exact for integers below 2^106.
    fn from_u128(x: u128) -> Self {
        let hi = x as f64;
        // |x - hi| < 2^75 here (x < 2^128), exactly representable as an i128 and then rounded
        // once: the pair is exact for x < 2^106.
        let rest = x as i128 - hi as i128;
        Self::quick(hi, rest as f64)
    }

    fn quick(a: f64, b: f64) -> Self {
        let s = a + b;
        Self {
            hi: s,
            lo: b - (s - a),
        }
    }

    fn add(self, o: Self) -> Self {
        let s = self.hi + o.hi;
        let bb = s - self.hi;
        let e = (self.hi - (s - bb)) + (o.hi - bb);
        Self::quick(s, e + self.lo + o.lo)
    }

    fn neg(self) -> Self {
        Self {
            hi: -self.hi,
            lo: -self.lo,
        }
    }

    fn mul(self, o: Self) -> Self {
        let p = self.hi * o.hi;
        let e = self.hi.mul_add(o.hi, -p);
        Self::quick(p, e + (self.hi * o.lo + self.lo * o.hi))
    }
}

/// Value of the real polynomial `sum c[k] s^k` at `s`, in double-double, rounded to f64.
fn horner_dd(c: &[Dd], s: C64) -> C64 {
    let (sr, si) = (Dd::from_f64(s.re), Dd::from_f64(s.im));
    let (mut pr, mut pi) = (Dd::ZERO, Dd::ZERO);
    for &ck in c.iter().rev() {
        let nr = pr.mul(sr).add(pi.mul(si).neg()).add(ck);
        let ni = pr.mul(si).add(pi.mul(sr));
        pr = nr;
        pi = ni;
    }
    C64::new(pr.hi + pr.lo, pi.hi + pi.lo)
}

/// Value and derivative of the real polynomial `sum c[k] s^k` at `s`.
fn horner(c: &[f64], s: C64) -> (C64, C64) {
    let mut p = C64::new(0.0, 0.0);
    let mut dp = C64::new(0.0, 0.0);
    for &ck in c.iter().rev() {
        dp = dp * s + p;
        p = p * s + ck;
    }
    (p, dp)
}

/// Complex division as numpy does it (Smith's method), so that poles round like scipy's.
fn cdiv(a: C64, b: C64) -> C64 {
    let (ar, ai, br, bi) = (a.re, a.im, b.re, b.im);
    if br.abs() >= bi.abs() {
        if br == 0.0 && bi == 0.0 {
            return C64::new(ar / br.abs(), ai / bi.abs());
        }
        let rat = bi / br;
        let scl = 1.0 / (br + bi * rat);
        C64::new((ar + ai * rat) * scl, (ai - ar * rat) * scl)
    } else {
        let rat = br / bi;
        let scl = 1.0 / (bi + br * rat);
        C64::new((ar * rat + ai) * scl, (ai * rat - ar) * scl)
    }
}

/// One pole of the digital filter: a complex one stands for itself and its conjugate.
#[derive(Clone, Copy, Debug)]
struct Pole {
    z: C64,
    real: bool,
}

/// scipy's `zpk2sos(z, p, k, pairing='nearest')` for a low-pass digital filter, whose zeros
/// are all real (`n` zeros at -1 from the bilinear transform, plus a zero at 0 padded with a
/// pole at 0 for odd orders).
///
/// Sections are filled from the last to the first, each time taking the remaining pole closest
/// to the unit circle and pairing it with the nearest remaining zeros; the gain goes into the
/// first section.
fn zpk2sos_lowpass(poles_all: &[C64], k: f64) -> Sos {
    let n = poles_all.len();
    let n_sections = n.div_ceil(2);

    // Zeros: n at -1 (+ one at 0 for odd orders), sorted ascending like `_cplxreal` does.
    let mut zeros = [0.0_f64; MAX_ORDER + 1];
    let mut n_zeros = 0;
    for _ in 0..n {
        zeros[n_zeros] = -1.0;
        n_zeros += 1;
    }
    // Poles: `_cplxreal` keeps one of each conjugate pair (upper half), sorted by real part then
    // |imag|, followed by the real poles sorted by value. Odd orders get a pole at 0.
    let mut complex = [Pole {
        z: C64::new(0.0, 0.0),
        real: false,
    }; MAX_ORDER + 1];
    let mut n_complex = 0;
    let mut reals = [0.0_f64; MAX_ORDER + 1];
    let mut n_reals = 0;
    let tol = 100.0 * f64::EPSILON;
    for p in poles_all {
        if p.im.abs() <= tol * p.norm() {
            reals[n_reals] = p.re;
            n_reals += 1;
        } else if p.im > 0.0 {
            complex[n_complex] = Pole { z: *p, real: false };
            n_complex += 1;
        }
    }
    if n % 2 == 1 {
        reals[n_reals] = 0.0;
        n_reals += 1;
        zeros[n_zeros] = 0.0;
        n_zeros += 1;
    }
    complex[..n_complex].sort_by(|a, b| {
        a.z.re
            .total_cmp(&b.z.re)
            .then(a.z.im.abs().total_cmp(&b.z.im.abs()))
    });
    reals[..n_reals].sort_by(f64::total_cmp);
    zeros[..n_zeros].sort_by(f64::total_cmp);

    let mut p = [Pole {
        z: C64::new(0.0, 0.0),
        real: false,
    }; MAX_ORDER + 1];
    let mut n_p = 0;
    for c in &complex[..n_complex] {
        p[n_p] = *c;
        n_p += 1;
    }
    for r in &reals[..n_reals] {
        p[n_p] = Pole {
            z: C64::new(*r, 0.0),
            real: true,
        };
        n_p += 1;
    }

    let worst = |p: &[Pole], only_real: bool| -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (i, q) in p.iter().enumerate() {
            if only_real && !q.real {
                continue;
            }
            let d = (1.0 - q.z.norm()).abs();
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((i, d));
            }
        }
        best.map(|(i, _)| i)
    };
    let nearest_zero = |zeros: &[f64], to: C64| -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (i, z) in zeros.iter().enumerate() {
            let d = (C64::new(*z, 0.0) - to).norm();
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((i, d));
            }
        }
        best.map(|(i, _)| i)
    };
    fn remove<T: Copy>(a: &mut [T], len: &mut usize, i: usize) -> T {
        let v = a[i];
        a.copy_within(i + 1..*len, i);
        *len -= 1;
        v
    }

    let mut sections = [[0.0_f64; 6]; MAX_SECTIONS];
    for si in (0..n_sections).rev() {
        let Some(i1) = worst(&p[..n_p], false) else {
            break;
        };
        let p1 = remove(&mut p, &mut n_p, i1);
        let any_real_left = p[..n_p].iter().any(|q| q.real);
        let section = if p1.real && !any_real_left {
            // Special case (1): the last real pole, paired with the nearest zero and padded
            // with a pole and a zero at the origin.
            let z1 = match nearest_zero(&zeros[..n_zeros], p1.z) {
                Some(i) => remove(&mut zeros, &mut n_zeros, i),
                None => 0.0,
            };
            single_section(&[z1, 0.0], (p1.z.re, 0.0))
        } else {
            // (scipy's special case (2) needs a complex zero; a low-pass has none.)
            let p2 = if p1.real {
                match worst(&p[..n_p], true) {
                    Some(i2) => remove(&mut p, &mut n_p, i2).z.re,
                    None => 0.0,
                }
            } else {
                0.0
            };
            let mut zs = [0.0_f64; 2];
            let mut nz = 0;
            if let Some(i) = nearest_zero(&zeros[..n_zeros], p1.z) {
                zs[0] = remove(&mut zeros, &mut n_zeros, i);
                nz = 1;
                if let Some(j) = nearest_zero(&zeros[..n_zeros], p1.z) {
                    zs[1] = remove(&mut zeros, &mut n_zeros, j);
                    nz = 2;
                }
            }
            let mut s = if p1.real {
                real_pair_section(&zs[..nz], p1.z.re, p2)
            } else {
                complex_pair_section(&zs[..nz], p1.z)
            };
            // A section with fewer than two zeros is right-aligned (`_single_zpksos`).
            if nz < 2 {
                let b = match nz {
                    0 => [0.0, 0.0, 1.0],
                    _ => [0.0, 1.0, -zs[0]],
                };
                s[..3].copy_from_slice(&b);
            }
            s
        };
        sections[si] = section;
    }
    for b in &mut sections[0][..3] {
        *b *= k;
    }
    Sos::from_parts(sections, n_sections)
}

/// `b = poly(zeros)`, for exactly two real zeros.
fn zeros_poly(z: &[f64]) -> [f64; 3] {
    match z {
        [z1, z2] => [1.0, -z2 + -z1, z1 * z2],
        [z1] => [0.0, 1.0, -z1],
        _ => [0.0, 0.0, 1.0],
    }
}

fn single_section(z: &[f64; 2], p: (f64, f64)) -> [f64; 6] {
    let b = zeros_poly(z);
    [b[0], b[1], b[2], 1.0, -p.1 + -p.0, p.0 * p.1]
}

fn real_pair_section(z: &[f64], p1: f64, p2: f64) -> [f64; 6] {
    let b = zeros_poly(z);
    [b[0], b[1], b[2], 1.0, -p2 + -p1, p1 * p2]
}

fn complex_pair_section(z: &[f64], p: C64) -> [f64; 6] {
    let b = zeros_poly(z);
    // poly([p, conj(p)]) = [1, -(p + conj p), p * conj p], real parts.
    [
        b[0],
        b[1],
        b[2],
        1.0,
        -p.re + -p.re,
        p.re * p.re - p.im * -p.im,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_parameters_naming_them() {
        let e = FilterSpec::new(FilterKind::Butterworth, 0, 10.0, 1000.0)
            .design()
            .expect_err("invalid input must be refused");
        assert_eq!(e.parameter(), "order");
        assert_eq!(e.to_string(), "order: must be 1..=16, got 0");
        let e = FilterSpec::new(FilterKind::Butterworth, 17, 10.0, 1000.0)
            .design()
            .expect_err("invalid input must be refused");
        assert_eq!(e, DesignError::Order { order: 17 });
        for cutoff in [0.0, -1.0, 500.0, 600.0, f64::NAN, f64::INFINITY] {
            let e = FilterSpec::new(FilterKind::Bessel, 4, cutoff, 1000.0)
                .design()
                .expect_err("invalid input must be refused");
            assert_eq!(e.parameter(), "cutoff_hz", "{cutoff}");
        }
        for fs in [0.0, -1000.0, f64::NAN, f64::INFINITY] {
            let e = FilterSpec::new(FilterKind::Butterworth, 4, 10.0, fs)
                .design()
                .expect_err("invalid input must be refused");
            assert_eq!(e.parameter(), "sample_rate_hz", "{fs}");
        }
    }

    #[test]
    fn bessel_poles_are_roots_of_the_reverse_polynomial() {
        // Order 3 reverse Bessel polynomial s^3 + 6 s^2 + 15 s + 15, phase-normalised.
        let mut p = [C64::new(0.0, 0.0); MAX_ORDER];
        bessel_poles(3, &mut p).expect("order 3 converges");
        let alpha = 15f64.powf(1.0 / 3.0);
        for r in &p[..3] {
            let s = *r * alpha;
            let v = s * s * s + s * s * 6.0 + s * 15.0 + 15.0;
            assert!(v.norm() < 1e-12, "{v}");
        }
    }

    #[test]
    fn every_order_designs() {
        for kind in [FilterKind::Butterworth, FilterKind::Bessel] {
            for order in 1..=MAX_ORDER {
                let sos = FilterSpec::new(kind, order, 10.0, 1000.0)
                    .design()
                    .expect("valid spec");
                assert_eq!(sos.len(), order.div_ceil(2));
                let dc = sos.dc_gain();
                assert!((dc - 1.0).abs() < 1e-9, "{kind} {order}: dc {dc}");
            }
        }
    }
}
