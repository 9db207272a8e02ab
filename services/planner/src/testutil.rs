//! Deterministic random numbers and random test matrices (unit tests only).

use crate::types::{JointVector, PositionJacobian};

/// A small linear congruential generator: reproducible without a dependency.
pub struct Lcg(u64);

impl Lcg {
    pub fn new(seed: u64) -> Self {
        Self(
            seed.wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407),
        )
    }

    pub fn next_f64(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// A random 3 x dof Jacobian (inactive columns zero).
pub fn random_jacobian(rng: &mut Lcg, dof: usize) -> PositionJacobian {
    PositionJacobian::from_fn(|_, c| if c < dof { rng.uniform(-1.0, 1.0) } else { 0.0 })
}

/// Random inverse weights in [0.2, 5] for the active joints, zero for the rest.
pub fn random_weights(rng: &mut Lcg, dof: usize) -> JointVector {
    JointVector::from_fn(|i, _| if i < dof { rng.uniform(0.2, 5.0) } else { 0.0 })
}
