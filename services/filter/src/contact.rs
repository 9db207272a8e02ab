//! [`ContactFilter`]: the per-module pipeline of the filter stage.

use nalgebra::Vector3;

use crate::{ContactFilterConfig, DirectionFilter, ValidationError, VectorFilter, threshold};

/// The forces one [`ContactFilter::step`] produces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactForces {
    /// `F_sen`: the sensor force after the low-pass and the direction filter (N).
    pub f_sen: Vector3<f64>,
    /// `F_p`: the internal contact force after the threshold, eq. (35) (N); equals `f_sen` when
    /// the threshold is off.
    pub f_p: Vector3<f64>,
    /// True if this step's input had a non-finite component and was rejected: the forces are
    /// the previous step's (zero before the first accepted sample) and no state changed.
    pub input_rejected: bool,
}

impl ContactForces {
    const ZERO: Self = Self {
        f_sen: Vector3::new(0.0, 0.0, 0.0),
        f_p: Vector3::new(0.0, 0.0, 0.0),
        input_rejected: false,
    };
}

/// Filtering for one contact module, stepped once per control cycle (Sec. IV-E.4, IV-E.5):
///
/// 1. low-pass each force component ([`VectorFilter`]; warm start on the first sample);
/// 2. limit the rotation rate of the force direction ([`DirectionFilter`]) -> `F_sen`;
/// 3. the threshold, eq. (35) ([`threshold`]) -> `F_p`.
///
/// `step` allocates nothing. A non-finite input is rejected (see
/// [`ContactForces::input_rejected`]); NaN never reaches the outputs.
///
/// ```
/// use nalgebra::Vector3;
/// use touchplan_filter::{ContactFilter, ContactFilterConfig};
///
/// let mut f = ContactFilter::new(&ContactFilterConfig::default())?;
/// let out = f.step(Vector3::new(0.0, 5.0, 0.0));
/// // Warm start: F_sen is the first sample; F_p has F_th = 2 N taken off.
/// assert!((out.f_sen - Vector3::new(0.0, 5.0, 0.0)).norm() < 1e-9);
/// assert!((out.f_p - Vector3::new(0.0, 3.0, 0.0)).norm() < 1e-9);
/// # Ok::<(), touchplan_filter::ValidationError>(())
/// ```
#[derive(Clone, Debug)]
pub struct ContactFilter {
    config: ContactFilterConfig,
    lowpass: VectorFilter,
    direction: DirectionFilter,
    last: ContactForces,
    rejected: u64,
}

impl ContactFilter {
    /// Validates the configuration and designs the low-pass.
    pub fn new(config: &ContactFilterConfig) -> Result<Self, ValidationError> {
        config.validate()?;
        let sos = config.spec().design()?;
        let direction = DirectionFilter::new(config.omega_max_rad_s, config.sample_rate_hz)?;
        Ok(Self {
            config: config.clone(),
            lowpass: VectorFilter::new(sos),
            direction,
            last: ContactForces::ZERO,
            rejected: 0,
        })
    }

    /// One cycle: raw sensor force in, `F_sen` and `F_p` out.
    #[inline]
    pub fn step(&mut self, f_raw: Vector3<f64>) -> ContactForces {
        if !(f_raw.x.is_finite() && f_raw.y.is_finite() && f_raw.z.is_finite()) {
            self.rejected += 1;
            return ContactForces {
                input_rejected: true,
                ..self.last
            };
        }
        let low = self.lowpass.step(f_raw);
        let f_sen = self.direction.step(low);
        let f_p = if self.config.apply_threshold {
            threshold(f_sen, self.config.threshold_n)
        } else {
            f_sen
        };
        self.last = ContactForces {
            f_sen,
            f_p,
            input_rejected: false,
        };
        self.last
    }

    /// Forgets all state (a restart): the next sample warm-starts the low-pass and sets the
    /// direction directly.
    pub fn reset(&mut self) {
        self.lowpass.reset();
        self.direction.reset();
        self.last = ContactForces::ZERO;
    }

    /// The configuration in use.
    pub fn config(&self) -> &ContactFilterConfig {
        &self.config
    }

    /// The most recent outputs.
    pub fn last(&self) -> ContactForces {
        self.last
    }

    /// Number of inputs rejected for a non-finite component since creation.
    pub fn rejected_count(&self) -> u64 {
        self.rejected
    }

    /// The low-pass stage.
    pub fn lowpass(&self) -> &VectorFilter {
        &self.lowpass
    }

    /// The direction stage.
    pub fn direction_filter(&self) -> &DirectionFilter {
        &self.direction
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_nan_and_keeps_last_output() {
        let mut f = ContactFilter::new(&ContactFilterConfig::default()).expect("valid");
        let first = f.step(Vector3::new(f64::NAN, 0.0, 0.0));
        assert!(first.input_rejected);
        assert_eq!(first.f_sen, Vector3::zeros());
        let a = f.step(Vector3::new(3.0, 0.0, 4.0));
        assert!(!a.input_rejected);
        let b = f.step(Vector3::new(3.0, f64::NAN, 4.0));
        assert!(b.input_rejected);
        assert_eq!((b.f_sen, b.f_p), (a.f_sen, a.f_p));
        assert_eq!(f.rejected_count(), 2);
        // The rejected sample left no trace: same as a filter that never saw it.
        let mut g = ContactFilter::new(&ContactFilterConfig::default()).expect("valid");
        g.step(Vector3::new(3.0, 0.0, 4.0));
        for i in 0..200 {
            let x = Vector3::new(3.0, (i as f64 * 0.05).sin(), 4.0);
            assert_eq!(f.step(x), g.step(x));
        }
    }

    #[test]
    fn threshold_can_be_switched_off() {
        let config = ContactFilterConfig {
            apply_threshold: false,
            ..Default::default()
        };
        let mut f = ContactFilter::new(&config).expect("valid");
        let out = f.step(Vector3::new(1.0, 0.0, 0.0));
        assert_eq!(out.f_p, out.f_sen);
        let mut g = ContactFilter::new(&ContactFilterConfig::default()).expect("valid");
        assert_eq!(g.step(Vector3::new(1.0, 0.0, 0.0)).f_p, Vector3::zeros());
    }

    #[test]
    fn reset_warm_starts_again() {
        let mut f = ContactFilter::new(&ContactFilterConfig::default()).expect("valid");
        for _ in 0..100 {
            f.step(Vector3::new(0.0, 0.0, 10.0));
        }
        f.reset();
        let out = f.step(Vector3::new(6.0, 0.0, 0.0));
        // Warm start and a fresh direction: no lag, no rotation from +z.
        assert!((out.f_sen - Vector3::new(6.0, 0.0, 0.0)).norm() < 1e-9);
        assert!((out.f_p - Vector3::new(4.0, 0.0, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn outputs_finite_for_noisy_input() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut f = ContactFilter::new(&ContactFilterConfig::default()).expect("valid");
        for i in 0..20_000 {
            let on = (i / 2000) % 2 == 1;
            let base = if on {
                Vector3::new(5.0, -2.0, 8.0)
            } else {
                Vector3::zeros()
            };
            let noise = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let out = f.step(base + noise);
            assert!(
                out.f_sen
                    .iter()
                    .chain(out.f_p.iter())
                    .all(|c| c.is_finite())
            );
            assert!(out.f_p.norm() <= out.f_sen.norm());
        }
    }
}
