//! [`VectorFilter`]: the same low-pass on the three components of a force vector.

use nalgebra::Vector3;

use crate::sos::{MAX_SECTIONS, Sos};

/// One low-pass ([`Sos`]) applied to each of the three components of a vector, warm-started at
/// steady state on its first sample (and on the first sample after [`VectorFilter::reset`]),
/// so a stage that starts or restarts in the middle of a contact reports the contact force at
/// once instead of ramping up through the filter's step response.
///
/// Per component the arithmetic is exactly that of [`crate::SosFilter`] (and scipy's
/// `sosfilt`); the three channels are stepped together, section by section.
///
/// A sample with any non-finite component is rejected as a whole: the state does not change
/// and the previous output is returned (zero before the first accepted sample).
///
/// ```
/// use nalgebra::Vector3;
/// use touchplan_filter::{Sos, VectorFilter};
///
/// let mut f = VectorFilter::new(Sos::butterworth(8, 10.0, 1000.0)?);
/// let f0 = Vector3::new(1.0, -2.0, 3.0);
/// // Warm start: the first output is the first input.
/// assert!((f.step(f0) - f0).norm() < 1e-9);
/// # Ok::<(), touchplan_filter::DesignError>(())
/// ```
#[derive(Clone, Debug)]
pub struct VectorFilter {
    sos: Sos,
    zi: [[f64; 2]; MAX_SECTIONS],
    dc_gain: f64,
    /// `state[section][z index][component]`.
    state: [[[f64; 3]; 2]; MAX_SECTIONS],
    last_output: Vector3<f64>,
    initialised: bool,
    rejected: u64,
}

impl VectorFilter {
    /// A filter that warm-starts on its first sample.
    pub fn new(sos: Sos) -> Self {
        Self {
            zi: sos.steady_state_zi(),
            dc_gain: sos.dc_gain(),
            sos,
            state: [[[0.0; 3]; 2]; MAX_SECTIONS],
            last_output: Vector3::zeros(),
            initialised: false,
            rejected: 0,
        }
    }

    /// The coefficients.
    pub fn sos(&self) -> &Sos {
        &self.sos
    }

    /// Filters one vector sample (warm start on the first one).
    #[inline]
    pub fn step(&mut self, x: Vector3<f64>) -> Vector3<f64> {
        if !(x.x.is_finite() && x.y.is_finite() && x.z.is_finite()) {
            self.rejected += 1;
            return self.last_output;
        }
        if !self.initialised {
            self.reset_to_steady_state(x);
        }
        let mut v = [x.x, x.y, x.z];
        let n = self.sos.len();
        for (s, z) in self.sos.sections()[..n]
            .iter()
            .zip(self.state[..n].iter_mut())
        {
            for c in 0..3 {
                let xc = v[c];
                let y = s[0] * xc + z[0][c];
                z[0][c] = s[1] * xc - s[4] * y + z[1][c];
                z[1][c] = s[2] * xc - s[5] * y;
                v[c] = y;
            }
        }
        let y = Vector3::new(v[0], v[1], v[2]);
        self.last_output = y;
        y
    }

    /// Sets the state to the steady state for the constant input `x` (scipy's
    /// `sosfilt_zi(sos) * x` per component). A vector with a non-finite component resets to
    /// the uninitialised state instead.
    pub fn reset_to_steady_state(&mut self, x: Vector3<f64>) {
        if !(x.x.is_finite() && x.y.is_finite() && x.z.is_finite()) {
            self.reset();
            return;
        }
        let v = [x.x, x.y, x.z];
        for (s, zi) in self.state.iter_mut().zip(self.zi.iter()) {
            for c in 0..3 {
                s[0][c] = zi[0] * v[c];
                s[1][c] = zi[1] * v[c];
            }
        }
        self.last_output = x * self.dc_gain;
        self.initialised = true;
    }

    /// Forgets the state: the next sample warm-starts the filter again (what a stage restart
    /// implies).
    pub fn reset(&mut self) {
        self.state = [[[0.0; 3]; 2]; MAX_SECTIONS];
        self.last_output = Vector3::zeros();
        self.initialised = false;
    }

    /// True once a sample has been accepted (or a steady state set) since the last reset.
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// The most recent output.
    pub fn last_output(&self) -> Vector3<f64> {
        self.last_output
    }

    /// Number of samples rejected for a non-finite component since creation.
    pub fn rejected_count(&self) -> u64 {
        self.rejected
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SosFilter;

    #[test]
    fn matches_three_scalar_filters_after_warm_start() {
        let sos = Sos::butterworth(8, 10.0, 1000.0).expect("valid");
        let mut v = VectorFilter::new(sos);
        let mut s = [
            SosFilter::new(sos),
            SosFilter::new(sos),
            SosFilter::new(sos),
        ];
        let x0 = Vector3::new(1.0, 2.0, -0.5);
        for (f, x) in s.iter_mut().zip(x0.iter()) {
            f.reset_to_steady_state(*x);
        }
        for i in 0..500 {
            let t = i as f64 * 1e-3;
            let x = Vector3::new((30.0 * t).sin(), (7.0 * t).cos() + 1.0, -0.5 + t);
            let y = v.step(if i == 0 { x0 } else { x });
            for c in 0..3 {
                let ys = s[c].step(if i == 0 { x0[c] } else { x[c] });
                assert_eq!(y[c], ys, "sample {i} component {c}");
            }
        }
    }

    #[test]
    fn rejects_non_finite_vectors_whole() {
        let mut v = VectorFilter::new(Sos::butterworth(4, 10.0, 1000.0).expect("valid"));
        assert_eq!(v.step(Vector3::new(f64::NAN, 0.0, 0.0)), Vector3::zeros());
        assert!(!v.is_initialised());
        let y = v.step(Vector3::new(1.0, 1.0, 1.0));
        assert_eq!(v.step(Vector3::new(1.0, f64::NAN, 1.0)), y);
        assert_eq!(v.step(Vector3::new(1.0, 1.0, f64::NEG_INFINITY)), y);
        assert_eq!(v.rejected_count(), 3);
        v.reset();
        let y = v.step(Vector3::new(4.0, 5.0, 6.0));
        assert!((y - Vector3::new(4.0, 5.0, 6.0)).norm() < 1e-9);
    }
}
