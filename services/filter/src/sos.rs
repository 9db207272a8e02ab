//! Second-order sections ([`Sos`]) and their filter state ([`SosFilter`], transposed direct
//! form II per section, in f64: the form and the arithmetic of scipy's `sosfilt`).

use std::f64::consts::PI;

use nalgebra::Complex;

/// Highest filter order supported.
pub const MAX_ORDER: usize = 16;
/// Most sections a filter has (`MAX_ORDER / 2`).
pub const MAX_SECTIONS: usize = MAX_ORDER / 2;

/// Why a set of sections was refused by [`Sos::from_sections`].
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SosError {
    /// No sections, or more than [`MAX_SECTIONS`].
    #[error("sections: must have 1..={max} sections, got {count}", max = MAX_SECTIONS)]
    Count {
        /// Number of sections given.
        count: usize,
    },
    /// A coefficient is NaN or infinite.
    #[error("sections[{section}]: coefficients must be finite")]
    NotFinite {
        /// Index of the section.
        section: usize,
    },
    /// `a0` is not 1 (scipy's `sosfilt` requires the same).
    #[error("sections[{section}]: a0 must be 1, got {a0}")]
    A0 {
        /// Index of the section.
        section: usize,
        /// The `a0` given.
        a0: f64,
    },
}

/// The coefficients of a cascade of second-order sections, each row
/// `[b0, b1, b2, a0, a1, a2]` with `a0 = 1`, as scipy's `output='sos'`. Fixed capacity
/// ([`MAX_SECTIONS`]) plus a count: no heap.
///
/// ```
/// use touchplan_filter::Sos;
///
/// let sos = Sos::butterworth(8, 10.0, 1000.0)?;
/// assert_eq!(sos.len(), 4);
/// // -3 dB at the cutoff.
/// let db = 20.0 * sos.magnitude_at(10.0, 1000.0).log10();
/// assert!((db + 3.0103).abs() < 1e-3);
/// # Ok::<(), touchplan_filter::DesignError>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sos {
    sections: [[f64; 6]; MAX_SECTIONS],
    len: usize,
}

impl Sos {
    pub(crate) fn from_parts(sections: [[f64; 6]; MAX_SECTIONS], len: usize) -> Self {
        debug_assert!((1..=MAX_SECTIONS).contains(&len));
        Self { sections, len }
    }

    /// A Butterworth low-pass, like scipy's `butter(order, cutoff_hz, fs=sample_rate_hz,
    /// output='sos')`.
    pub fn butterworth(
        order: usize,
        cutoff_hz: f64,
        sample_rate_hz: f64,
    ) -> Result<Self, crate::DesignError> {
        crate::FilterSpec::new(
            crate::FilterKind::Butterworth,
            order,
            cutoff_hz,
            sample_rate_hz,
        )
        .design()
    }

    /// A Bessel low-pass, like scipy's `bessel(order, cutoff_hz, fs=sample_rate_hz,
    /// output='sos')` (default `norm='phase'`).
    pub fn bessel(
        order: usize,
        cutoff_hz: f64,
        sample_rate_hz: f64,
    ) -> Result<Self, crate::DesignError> {
        crate::FilterSpec::new(crate::FilterKind::Bessel, order, cutoff_hz, sample_rate_hz).design()
    }

    /// Sections given as rows `[b0, b1, b2, a0, a1, a2]` (for example copied from scipy).
    pub fn from_sections(rows: &[[f64; 6]]) -> Result<Self, SosError> {
        if !(1..=MAX_SECTIONS).contains(&rows.len()) {
            return Err(SosError::Count { count: rows.len() });
        }
        let mut sections = [[0.0; 6]; MAX_SECTIONS];
        for (i, row) in rows.iter().enumerate() {
            if !row.iter().all(|c| c.is_finite()) {
                return Err(SosError::NotFinite { section: i });
            }
            if row[3] != 1.0 {
                return Err(SosError::A0 {
                    section: i,
                    a0: row[3],
                });
            }
            sections[i] = *row;
        }
        Ok(Self::from_parts(sections, rows.len()))
    }

    /// The sections, rows `[b0, b1, b2, a0, a1, a2]`.
    pub fn sections(&self) -> &[[f64; 6]] {
        &self.sections[..self.len]
    }

    /// Number of sections.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a filter has at least one section.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Complex frequency response `H(e^{jw})` at `freq_hz` (the product of the sections'
    /// responses, as scipy's `sosfreqz`).
    pub fn response_at(&self, freq_hz: f64, sample_rate_hz: f64) -> Complex<f64> {
        let w = 2.0 * PI * freq_hz / sample_rate_hz;
        // z^-1 and z^-2 on the unit circle.
        let z1 = Complex::new(w.cos(), -w.sin());
        let z2 = z1 * z1;
        let mut h = Complex::new(1.0, 0.0);
        for s in self.sections() {
            let num = z2 * s[2] + z1 * s[1] + s[0];
            let den = z2 * s[5] + z1 * s[4] + s[3];
            h *= num / den;
        }
        h
    }

    /// `|H(e^{jw})|` at `freq_hz`.
    pub fn magnitude_at(&self, freq_hz: f64, sample_rate_hz: f64) -> f64 {
        self.response_at(freq_hz, sample_rate_hz).norm()
    }

    /// Gain at DC, `H(1)`: 1 for a low-pass designed here (to rounding).
    pub fn dc_gain(&self) -> f64 {
        self.sections()
            .iter()
            .map(|s| (s[0] + s[1] + s[2]) / (s[3] + s[4] + s[5]))
            .product()
    }

    /// Steady-state initial conditions for a unit input, like scipy's `sosfilt_zi(sos)`:
    /// with the state `zi * x` the filter's output is `x` (times the DC gain) from the
    /// first sample on. Rows `[z0, z1]`, one per section.
    pub fn steady_state_zi(&self) -> [[f64; 2]; MAX_SECTIONS] {
        let mut zi = [[0.0; 2]; MAX_SECTIONS];
        let mut scale = 1.0;
        for (s, z) in self.sections().iter().zip(zi.iter_mut()) {
            let (b0, b1, b2, a1, a2) = (s[0], s[1], s[2], s[4], s[5]);
            // Section gain at DC and the TDF-II state that holds it:
            // y = g x; z0 = y - b0 x; z1 = b2 x - a2 y.
            let g = (b0 + b1 + b2) / (1.0 + a1 + a2);
            *z = [scale * (g - b0), scale * (b2 - a2 * g)];
            scale *= g;
        }
        zi
    }
}

/// One channel of a second-order-section filter: the coefficients and the state (transposed
/// direct form II per section). `step` costs `5 * len` multiplies, allocates nothing.
///
/// A new filter starts from zero state (like scipy's `sosfilt` without `zi`); use
/// [`SosFilter::reset_to_steady_state`] to start at a value without a transient.
///
/// Non-finite input is rejected: the state is left as it was and the previous output is
/// returned (see [`SosFilter::step`]), so a NaN never enters the state.
///
/// ```
/// use touchplan_filter::{Sos, SosFilter};
///
/// let mut f = SosFilter::new(Sos::butterworth(8, 10.0, 1000.0)?);
/// f.reset_to_steady_state(2.5);
/// assert!((f.step(2.5) - 2.5).abs() < 1e-9);
/// # Ok::<(), touchplan_filter::DesignError>(())
/// ```
#[derive(Clone, Debug)]
pub struct SosFilter {
    sos: Sos,
    state: [[f64; 2]; MAX_SECTIONS],
    zi: [[f64; 2]; MAX_SECTIONS],
    last_output: f64,
    initialised: bool,
    rejected: u64,
}

impl SosFilter {
    /// A filter with zero state.
    pub fn new(sos: Sos) -> Self {
        Self {
            zi: sos.steady_state_zi(),
            sos,
            state: [[0.0; 2]; MAX_SECTIONS],
            last_output: 0.0,
            initialised: false,
            rejected: 0,
        }
    }

    /// The coefficients.
    pub fn sos(&self) -> &Sos {
        &self.sos
    }

    /// Filters one sample. A non-finite `x` (NaN, +-inf) is rejected: the state does not
    /// change, the previous output is returned (0 before the first sample) and
    /// [`SosFilter::rejected_count`] goes up.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        if !x.is_finite() {
            self.rejected += 1;
            return self.last_output;
        }
        let y = step_sections(self.sos.sections(), &mut self.state, x);
        self.initialised = true;
        self.last_output = y;
        y
    }

    /// Sets the state to the steady state for a constant input `x` (scipy's
    /// `sosfilt_zi(sos) * x`): the next outputs equal `x` (for a DC gain of 1) with no start-up
    /// transient. A non-finite `x` resets to zero state instead.
    pub fn reset_to_steady_state(&mut self, x: f64) {
        if !x.is_finite() {
            self.reset();
            return;
        }
        for (s, z) in self.state.iter_mut().zip(self.zi.iter()) {
            *s = [z[0] * x, z[1] * x];
        }
        self.last_output = x * self.sos.dc_gain();
        self.initialised = true;
    }

    /// Back to zero state, not initialised.
    pub fn reset(&mut self) {
        self.state = [[0.0; 2]; MAX_SECTIONS];
        self.last_output = 0.0;
        self.initialised = false;
    }

    /// True once the filter has taken a sample or been set to a steady state since the last
    /// [`SosFilter::reset`] (or since [`SosFilter::new`]).
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// The most recent output.
    pub fn last_output(&self) -> f64 {
        self.last_output
    }

    /// Number of non-finite samples rejected since creation.
    pub fn rejected_count(&self) -> u64 {
        self.rejected
    }

    /// The per-section state `[z0, z1]`.
    pub fn state(&self) -> &[[f64; 2]] {
        &self.state[..self.sos.len()]
    }
}

/// One sample through the cascade, TDF-II per section, with scipy `sosfilt`'s operation order:
/// `y = b0 x + z0; z0 = b1 x - a1 y + z1; z1 = b2 x - a2 y`.
#[inline]
pub(crate) fn step_sections(sections: &[[f64; 6]], state: &mut [[f64; 2]], x: f64) -> f64 {
    let mut x = x;
    for (s, z) in sections.iter().zip(state.iter_mut()) {
        let y = s[0] * x + z[0];
        z[0] = s[1] * x - s[4] * y + z[1];
        z[1] = s[2] * x - s[5] * y;
        x = y;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_sections_checks_rows() {
        assert_eq!(
            Sos::from_sections(&[]).expect_err("invalid input must be refused"),
            SosError::Count { count: 0 }
        );
        assert_eq!(
            Sos::from_sections(&[[1.0, 0.0, 0.0, 2.0, 0.0, 0.0]])
                .expect_err("invalid input must be refused"),
            SosError::A0 {
                section: 0,
                a0: 2.0
            }
        );
        assert_eq!(
            Sos::from_sections(&[[1.0, 0.0, 0.0, 1.0, 0.0, 0.0], [f64::NAN; 6]])
                .expect_err("invalid input must be refused"),
            SosError::NotFinite { section: 1 }
        );
        let sos = Sos::from_sections(&[[0.5, 0.5, 0.0, 1.0, 0.0, 0.0]]).expect("valid");
        let mut f = SosFilter::new(sos);
        assert_eq!(f.step(1.0), 0.5);
        assert_eq!(f.step(1.0), 1.0);
    }

    #[test]
    fn nan_is_rejected_and_state_kept() {
        let mut f = SosFilter::new(Sos::butterworth(4, 10.0, 1000.0).expect("valid"));
        let mut g = f.clone();
        for i in 0..50 {
            let x = (i as f64 * 0.1).sin();
            let y = f.step(x);
            assert_eq!(f.step(f64::NAN), y);
            assert_eq!(f.step(f64::INFINITY), y);
            assert_eq!(g.step(x), y);
        }
        assert_eq!(f.rejected_count(), 100);
        assert_eq!(g.rejected_count(), 0);
    }

    #[test]
    fn steady_state_has_no_transient() {
        let mut f = SosFilter::new(Sos::butterworth(8, 10.0, 1000.0).expect("valid"));
        assert!(!f.is_initialised());
        f.reset_to_steady_state(-3.0);
        assert!(f.is_initialised());
        for _ in 0..1000 {
            let y = f.step(-3.0);
            assert!((y + 3.0).abs() < 1e-9, "{y}");
        }
        f.reset();
        assert!(!f.is_initialised());
        assert_eq!(f.step(0.0), 0.0);
    }
}
