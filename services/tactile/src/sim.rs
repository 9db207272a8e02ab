//! The inverse of eqs. (1)-(4) for the simulator: from a load on the cover to the 8 sensor
//! forces and the ADC counts the module would send.
//!
//! The 6 equilibrium equations of the cover, `A s = [F + F_G; p x F + tau_c + r_G x F_G]`,
//! do not fix the 8 sensor forces; the simulator takes the minimum-norm solution `A^+ w`
//! on top of the self-equilibrated preload, clips to the one-sided range `0..range`
//! (saturation), then adds Gaussian noise, the per-sensor offset and quantizes.

use nalgebra::{Rotation3, SVector, Vector3};
use rand::Rng;

use crate::module::{Module, SensorVector};
use crate::wire::{Reading, SENSORS};
use crate::wrench::WrenchError;

/// An external load on the cover (module frame): a force through a point plus a couple.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Load {
    /// The force (N).
    pub force: Vector3<f64>,
    /// A point on its line of action (m), e.g. the contact point on the cover.
    pub point: Vector3<f64>,
    /// A pure torque (couple) in addition (N m); zero for a single contact.
    pub couple: Vector3<f64>,
}

impl Load {
    /// No external load (the cover's weight only).
    pub fn none() -> Self {
        Self {
            force: Vector3::zeros(),
            point: Vector3::zeros(),
            couple: Vector3::zeros(),
        }
    }

    /// A force applied at a point.
    pub fn force_at(force: Vector3<f64>, point: Vector3<f64>) -> Self {
        Self {
            force,
            point,
            couple: Vector3::zeros(),
        }
    }

    /// A pure torque.
    pub fn couple(torque: Vector3<f64>) -> Self {
        Self {
            couple: torque,
            ..Self::none()
        }
    }

    /// Its torque about the module origin O: `point x force + couple`.
    pub fn torque(&self) -> Vector3<f64> {
        self.point.cross(&self.force) + self.couple
    }

    fn is_finite(&self) -> bool {
        self.force
            .iter()
            .chain(self.point.iter())
            .chain(self.couple.iter())
            .all(|x| x.is_finite())
    }
}

/// The sensor forces of a load: clipped to the sensors' range, and which were clipped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorForces {
    /// Compression of each sensor (N), within `0..=range`.
    pub forces: [f64; SENSORS],
    /// Bit i: sensor i was clipped (would be outside `0..=range`).
    pub clipped: u8,
}

/// Synthesizes what the module measures: the lead's simulator calls
/// [`synthesize`](Self::synthesize) every module cycle and sends the two frames of
/// [`WireFormat::encode_reading`](crate::wire::WireFormat::encode_reading).
///
/// ```
/// use nalgebra::Rotation3;
/// use rand::SeedableRng;
/// use touchplan_tactile::{Load, Module, SensorModel};
/// let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/tactile/link4.toml");
/// let module = Module::load(path.as_ref())?;
/// let model = SensorModel::new(&module);
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
/// let load = Load::force_at([3.0, 0.0, 0.0].into(), [-0.1, 0.0, 0.02].into());
/// let reading = model.synthesize(&load, &Rotation3::identity(), 7, &mut rng)?;
/// assert_eq!(reading.counter, 7);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct SensorModel {
    module: Module,
    noise_std: f64,
    weight_world: Vector3<f64>,
}

impl SensorModel {
    /// A model with the configured noise (`sensor.noise_std_n`).
    pub fn new(module: &Module) -> Self {
        Self {
            module: module.clone(),
            noise_std: module.noise_std(),
            weight_world: module.gravity() * module.cover_mass(),
        }
    }

    /// Replaces the noise standard deviation (N); 0 disables noise. Negative or NaN counts as 0.
    pub fn with_noise_std(mut self, std_n: f64) -> Self {
        self.noise_std = if std_n.is_finite() && std_n > 0.0 {
            std_n
        } else {
            0.0
        };
        self
    }

    /// The module description.
    pub fn module(&self) -> &Module {
        &self.module
    }

    /// Unclipped sensor forces: `preload + A^+ [F + F_G; tau + r_G x F_G]`, with the cover's
    /// weight F_G for the module at `orientation` (module -> world).
    pub fn ideal_forces(
        &self,
        load: &Load,
        orientation: &Rotation3<f64>,
    ) -> Result<[f64; SENSORS], WrenchError> {
        if !load.is_finite() {
            return Err(WrenchError::NonFiniteLoad);
        }
        if !orientation.matrix().iter().all(|x| x.is_finite()) {
            return Err(WrenchError::NonFiniteOrientation);
        }
        let m = &self.module;
        let weight = orientation.inverse_transform_vector(&self.weight_world);
        let f = load.force + weight;
        let t = load.torque() + m.cover_com().cross(&weight);
        let w = SVector::<f64, 6>::new(f.x, f.y, f.z, t.x, t.y, t.z);
        let s: SensorVector = m.preload() + m.wrench_map_pinv() * w;
        Ok(s.into())
    }

    /// Sensor forces clipped to the one-sided range `0..=range`.
    pub fn sensor_forces(
        &self,
        load: &Load,
        orientation: &Rotation3<f64>,
    ) -> Result<SensorForces, WrenchError> {
        let mut forces = self.ideal_forces(load, orientation)?;
        let range = self.module.range();
        let mut clipped = 0u8;
        for (i, f) in forces.iter_mut().enumerate() {
            if *f < 0.0 || *f > range {
                clipped |= 1 << i;
                *f = f.clamp(0.0, range);
            }
        }
        Ok(SensorForces { forces, clipped })
    }

    /// ADC counts of given sensor forces: noise, offset, rounding, clamped to `0..=2^bits-1`.
    pub fn counts<R: Rng + ?Sized>(&self, forces: &[f64; SENSORS], rng: &mut R) -> [u16; SENSORS] {
        let m = &self.module;
        let max = f64::from(m.max_count());
        let mut counts = [0u16; SENSORS];
        for (i, c) in counts.iter_mut().enumerate() {
            let noisy = forces[i] + self.noise_std * gaussian(rng, self.noise_std);
            let raw = m.offsets()[i] + noisy / m.gains()[i];
            // NaN cannot occur (inputs checked finite); clamp keeps the cast in range.
            *c = raw.round().clamp(0.0, max) as u16;
        }
        counts
    }

    /// One reading of the module under `load` at `orientation`, with rolling counter `counter`.
    pub fn synthesize<R: Rng + ?Sized>(
        &self,
        load: &Load,
        orientation: &Rotation3<f64>,
        counter: u8,
        rng: &mut R,
    ) -> Result<Reading, WrenchError> {
        let forces = self.sensor_forces(load, orientation)?.forces;
        Ok(Reading {
            counts: self.counts(&forces, rng),
            counter,
        })
    }
}

/// A standard normal sample (Box-Muller); no draw at all when `std` is 0, so a noise-free
/// model leaves the generator untouched.
fn gaussian<R: Rng + ?Sized>(rng: &mut R, std: f64) -> f64 {
    if std == 0.0 {
        return 0.0;
    }
    // u1 in (0, 1]: ln(u1) is finite.
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
